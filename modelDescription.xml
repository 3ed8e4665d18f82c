<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="EkfAllocator" guid="{9fad66ff-a669-6c23-4510-0e29f56b80f2}" description="Control allocator of Evain et al. (ACC 2016): an EKF inverting the second-order kinematics of a planar 3-joint arm" generationTool="ekf_allocator FMI layer" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="EkfAllocator" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="N.m.s/rad">
      <BaseUnit kg="1" m="2" s="-1" rad="-1"/>
    </Unit>
    <Unit name="kg/m">
      <BaseUnit kg="1" m="-1"/>
    </Unit>
    <Unit name="J">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Messages of calls that return fmi2Warning"/>
    <Category name="logStatusDiscard" description="Messages of calls that return fmi2Discard"/>
    <Category name="logStatusError" description="Messages of calls that return fmi2Error (on by default)"/>
    <Category name="logStatusFatal" description="Messages of calls that return fmi2Fatal (on by default)"/>
    <Category name="logCalls" description="A trace of every successful FMI call"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="62.0" stepSize="0.001"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="Ts" valueReference="0" description="Sampling period of the allocator (&gt; 0)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.001" unit="s" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="Kw" valueReference="1" description="Velocity-loop gain of u = Kw (dq/Ts - qd), every joint" causality="parameter" variability="fixed" initial="exact">
      <Real start="3.0" unit="N.m.s/rad" min="0.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="qd_sat" valueReference="2" description="Largest joint rate: |dq_i| &lt;= qd_sat Ts" causality="parameter" variability="fixed" initial="exact">
      <Real start="10.0" unit="rad/s" min="0.0"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="w_sat" valueReference="3" description="Bound on w = sat(y_ref - y) and w_max of eq. (23) (paper: 0.015 m; see docs/paper-notes.md)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.0075" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="l[1]" valueReference="4" description="Length of link 1" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="l[2]" valueReference="5" description="Length of link 2" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="l[3]" valueReference="6" description="Length of link 3" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="Q[1]" valueReference="7" description="EKF process noise, dq block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="Q[2]" valueReference="8" description="EKF process noise, dq^2 block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="Q[3]" valueReference="9" description="EKF process noise, dy block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="P0" valueReference="10" description="EKF initial covariance P0 = P0 I" causality="parameter" variability="fixed" initial="exact">
      <Real start="5e-5" min="0.0"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="R_model" valueReference="11" description="EKF measurement noise of the Taylor model, m1 of eq. (21)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e-5" min="0.0"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="R_square" valueReference="12" description="EKF measurement noise of dq^2 = dq*dq, m2 of eq. (21)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e-5" min="0.0"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="R_sat" valueReference="13" description="EKF measurement noise of the saturation term k, m3 of eq. (21) (paper: 1.23e-5)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.0003" min="0.0"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="F[1]" valueReference="14" description="Reference model F, dq block (eq. 20)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.6666666666666666" min="0.0" max="1.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="F[2]" valueReference="15" description="Reference model F, dq^2 block (eq. 20)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4444444444444444" min="0.0" max="1.0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="F[3]" valueReference="16" description="Reference model F, dy block (eq. 20)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5" min="0.0" max="1.0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="k_scale" valueReference="17" description="Factor on k1 of eq. (23)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.0" min="0.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="dls_lambda" valueReference="18" description="Damping of the fixed DLS" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.05" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="dls_lambda_max" valueReference="19" description="Largest damping of the adaptive DLS" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.1" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="dls_sigma_eps" valueReference="20" description="Adaptive DLS: damping starts below this singular value" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.1" unit="m" min="0.0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="gradient_gain" valueReference="21" description="Gain of the manipulability gradient (null-space method)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.001" min="0.0"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="method" valueReference="30" description="Allocator: 0 EKF 2nd order (paper), 1 EKF 1st order, 2 pseudo-inverse, 3 Jacobian transpose, 4 DLS, 5 adaptive DLS, 6 null-space gradient" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0" min="0" max="6"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="null_space" valueReference="31" description="k of eq. (22): 0 literal (null space of M), 1 projected on the null space of J, 2 none" causality="parameter" variability="fixed" initial="exact">
      <Integer start="1" min="0" max="2"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="w_saturation" valueReference="32" description="Saturation of w: 0 per component, 1 by norm" causality="parameter" variability="fixed" initial="exact">
      <Integer start="0" min="0" max="1"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="clamp_state" valueReference="33" description="Write the rate-saturated dq back into the EKF estimate" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="y_ref[1]" valueReference="100" description="Target end-effector position, u_r" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="y_ref[2]" valueReference="101" description="Target end-effector position, v_r" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="q[1]" valueReference="102" description="Measured joint angle 1 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="q[2]" valueReference="103" description="Measured joint angle 2 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="q[3]" valueReference="104" description="Measured joint angle 3 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="qd[1]" valueReference="105" description="Measured joint rate 1" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="qd[2]" valueReference="106" description="Measured joint rate 2" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="qd[3]" valueReference="107" description="Measured joint rate 3" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="tau[1]" valueReference="200" description="Joint torque 1 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="tau[2]" valueReference="201" description="Joint torque 2 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="tau[3]" valueReference="202" description="Joint torque 3 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="dq[1]" valueReference="203" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="dq[2]" valueReference="204" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="dq[3]" valueReference="205" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="w[1]" valueReference="206" description="Saturated reference increment at the last sample, u_r" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="w[2]" valueReference="207" description="Saturated reference increment at the last sample, v_r" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
