<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Example" guid="{ac4b52fd-4d3b-a44d-72b9-bc5aeb82b24e}" description="First-order lag: the FMI layer&apos;s reference model" generationTool="ekf_allocator FMI layer" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Example" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Messages of calls that return fmi2Warning"/>
    <Category name="logStatusDiscard" description="Messages of calls that return fmi2Discard"/>
    <Category name="logStatusError" description="Messages of calls that return fmi2Error (on by default)"/>
    <Category name="logStatusFatal" description="Messages of calls that return fmi2Fatal (on by default)"/>
    <Category name="logCalls" description="A trace of every successful FMI call"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="5.0" stepSize="0.01"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="T" valueReference="0" description="Time constant" causality="parameter" variability="fixed" initial="exact">
      <Real start="1.0" unit="s" min="1e-6"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="K" valueReference="1" description="Gain" causality="parameter" variability="tunable" initial="exact">
      <Real start="1.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="y_start" valueReference="2" description="Initial output" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.0"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="n_sub" valueReference="3" description="Sub-steps per communication step" causality="parameter" variability="fixed" initial="exact">
      <Integer start="1" min="1" max="1000"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="clamp" valueReference="4" description="Clamp y to [-1, 1]" causality="parameter" variability="tunable" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="u" valueReference="5" description="Input" causality="input" variability="continuous">
      <Real start="0.0"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="y" valueReference="6" description="Output" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="steps" valueReference="7" description="Number of steps taken" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7"/>
      <Unknown index="8"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
      <Unknown index="8"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
