<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="EkfAllocator" guid="{98deaca7-226d-fcf8-cd5f-9262bf791448}" description="Control allocator of Evain et al. (ACC 2016): an EKF inverting the second-order kinematics of a planar 3-joint arm" generationTool="ekf_allocator FMI layer" variableNamingConvention="structured" numberOfEventIndicators="0">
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
  <TypeDefinitions>
    <SimpleType name="Method" description="Allocator">
      <Enumeration>
        <Item name="ekf2" value="0" description="EKF 2nd order (paper)"/>
        <Item name="ekf1" value="1" description="EKF 1st order"/>
        <Item name="pinv" value="2" description="pseudo-inverse"/>
        <Item name="transpose" value="3" description="Jacobian transpose"/>
        <Item name="dls" value="4" description="DLS"/>
        <Item name="dls-adaptive" value="5" description="adaptive DLS"/>
        <Item name="nullspace-gradient" value="6" description="null-space gradient"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="NullSpaceMode" description="k of eq. (22)">
      <Enumeration>
        <Item name="literal" value="0" description="literal (null space of M)"/>
        <Item name="project-j" value="1" description="projected on the null space of J"/>
        <Item name="none" value="2" description="none"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="WSaturation" description="Saturation of w">
      <Enumeration>
        <Item name="componentwise" value="0" description="per component"/>
        <Item name="norm" value="1" description="by norm"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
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
    <ScalarVariable name="Ts" valueReference="0" description="Sampling period of the allocator" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.001" unit="s" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="Kw" valueReference="1" description="Velocity-loop gain of u = Kw (dq/Ts - qd), every joint" causality="parameter" variability="fixed" initial="exact">
      <Real start="3.0" unit="N.m.s/rad" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="qd_sat" valueReference="2" description="Largest joint rate: |dq_i| &lt;= qd_sat Ts" causality="parameter" variability="fixed" initial="exact">
      <Real start="10.0" unit="rad/s" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="w_sat" valueReference="3" description="Bound on w = sat(y_ref - y) and w_max of eq. (23) (paper: 0.015 m; see docs/paper-notes.md)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.0075" unit="m" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="Q[1]" valueReference="4" description="EKF process noise, dq block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="Q[2]" valueReference="5" description="EKF process noise, dq^2 block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="Q[3]" valueReference="6" description="EKF process noise, dy block" causality="parameter" variability="fixed" initial="exact">
      <Real start="4e-6" min="0.0"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="P0" valueReference="7" description="EKF initial covariance P0 = P0 I" causality="parameter" variability="fixed" initial="exact">
      <Real start="5e-5" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="R_model" valueReference="8" description="EKF measurement noise of the Taylor model, m1 of eq. (21)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e-5" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="R_square" valueReference="9" description="EKF measurement noise of dq^2 = dq*dq, m2 of eq. (21)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1e-5" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="R_sat" valueReference="10" description="EKF measurement noise of the saturation term k, m3 of eq. (21) (paper: 1.23e-5)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.0003" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="F[1]" valueReference="11" description="Reference model F (eq. 20), dq block" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.6666666666666666" min="2.2250738585072014e-308" max="1.0"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="F[2]" valueReference="12" description="Reference model F (eq. 20), dq^2 block" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4444444444444444" min="2.2250738585072014e-308" max="1.0"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="F[3]" valueReference="13" description="Reference model F (eq. 20), dy block" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.5" min="2.2250738585072014e-308" max="1.0"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="k_scale" valueReference="14" description="Factor on k1 of eq. (23)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.0" min="0.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="dls_lambda" valueReference="15" description="Damping of the fixed DLS" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.05" unit="m" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="dls_lambda_max" valueReference="16" description="Largest damping of the adaptive DLS" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.1" unit="m" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="dls_sigma_eps" valueReference="17" description="Adaptive DLS: damping starts below this singular value" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.1" unit="m" min="2.2250738585072014e-308"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="gradient_gain" valueReference="18" description="Gain of the manipulability gradient (null-space method)" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.001" min="0.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="l[1]" valueReference="19" description="Length of link 1" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="2.2250738585072014e-308" max="1000.0"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="l[2]" valueReference="20" description="Length of link 2" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="2.2250738585072014e-308" max="1000.0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="l[3]" valueReference="21" description="Length of link 3" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.4" unit="m" min="2.2250738585072014e-308" max="1000.0"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="y_ref[1]" valueReference="22" description="Target end-effector position, u_r" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="y_ref[2]" valueReference="23" description="Target end-effector position, v_r" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="q[1]" valueReference="24" description="Measured joint angle 1 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="q[2]" valueReference="25" description="Measured joint angle 2 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="q[3]" valueReference="26" description="Measured joint angle 3 (relative)" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="qd[1]" valueReference="27" description="Measured joint rate 1" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="qd[2]" valueReference="28" description="Measured joint rate 2" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="qd[3]" valueReference="29" description="Measured joint rate 3" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="tau[1]" valueReference="30" description="Joint torque 1 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="tau[2]" valueReference="31" description="Joint torque 2 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="tau[3]" valueReference="32" description="Joint torque 3 to hold over the step" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="dq[1]" valueReference="33" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="dq[2]" valueReference="34" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="dq[3]" valueReference="35" description="Joint increment allocated at the last sample" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="w[1]" valueReference="36" description="Saturated reference increment at the last sample, u_r" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="w[2]" valueReference="37" description="Saturated reference increment at the last sample, v_r" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="method" valueReference="38" description="Allocator" causality="parameter" variability="fixed" initial="exact">
      <Enumeration declaredType="Method" start="0"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="null_space" valueReference="39" description="k of eq. (22)" causality="parameter" variability="fixed" initial="exact">
      <Enumeration declaredType="NullSpaceMode" start="1"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="w_saturation" valueReference="40" description="Saturation of w" causality="parameter" variability="fixed" initial="exact">
      <Enumeration declaredType="WSaturation" start="0"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="clamp_state" valueReference="41" description="Write the rate-saturated dq back into the EKF estimate" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="31" dependencies=""/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="31"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
