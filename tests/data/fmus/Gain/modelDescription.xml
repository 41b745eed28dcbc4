<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Gain"
  guid="{9b3f6d2e-81c4-4e0a-b6d5-2f7a9c3e1d02}"
  description="Direct feedthrough of a Real, an Integer, a Boolean and a String input (test fixture of pathfollow-fmu)"
  generationTool="hand-written C (tests/data/fmus)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="Gain"
    canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"/>

  <LogCategories>
    <Category name="logEvents" description="life-cycle events"/>
    <Category name="logStatusError" description="calls that return fmi2Error"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>

  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"
                    description="Real input">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="int_in" valueReference="1" causality="input" variability="discrete"
                    description="Integer input">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="bool_in" valueReference="2" causality="input" variability="discrete"
                    description="Boolean input">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="str_in" valueReference="3" causality="input" variability="discrete"
                    description="String input">
      <String start=""/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="k" valueReference="4" causality="parameter" variability="fixed" initial="exact"
                    description="gain of y = k * u">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="prefix" valueReference="5" causality="parameter" variability="fixed" initial="exact"
                    description="put before str_in">
      <String start="gain:"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="y" valueReference="6" causality="output" variability="continuous" initial="calculated"
                    description="k * u">
      <Real/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="int_out" valueReference="7" causality="output" variability="discrete" initial="calculated"
                    description="int_in + 1">
      <Integer/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="bool_out" valueReference="8" causality="output" variability="discrete" initial="calculated"
                    description="not bool_in">
      <Boolean/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="str_out" valueReference="9" causality="output" variability="discrete" initial="calculated"
                    description="prefix followed by str_in">
      <String/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies="1"/>
      <Unknown index="8" dependencies="2"/>
      <Unknown index="9" dependencies="3"/>
      <Unknown index="10" dependencies="4"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
