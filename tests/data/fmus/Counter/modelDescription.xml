<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Counter"
  guid="{5e0c2b6a-3f1d-4c89-9a57-c0a7e4f1d201}"
  description="Counts communication steps: an Integer, a Boolean, a Real and a String output, no inputs (test fixture of pathfollow-fmu)"
  generationTool="hand-written C (tests/data/fmus)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="Counter"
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
    <ScalarVariable name="start_count" valueReference="0" causality="parameter" variability="fixed" initial="exact"
                    description="value of counter at the start time">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="slope" valueReference="1" causality="parameter" variability="fixed" initial="exact"
                    description="ramp per count">
      <Real start="0.5"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="counter" valueReference="2" causality="output" variability="discrete" initial="calculated"
                    description="start_count plus the communication steps taken">
      <Integer/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="even" valueReference="3" causality="output" variability="discrete" initial="calculated"
                    description="counter is even">
      <Boolean/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="ramp" valueReference="4" causality="output" variability="discrete" initial="calculated"
                    description="slope * counter">
      <Real/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="parity" valueReference="5" causality="output" variability="discrete" initial="calculated"
                    description="'even' or 'odd'">
      <String/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="end_time" valueReference="6" causality="parameter" variability="fixed" initial="exact"
                    description="the FMU ends the simulation at this time (fmi2Discard, then fmi2Terminated)">
      <Real start="1e300"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
