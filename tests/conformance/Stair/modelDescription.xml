<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stair" guid="{3911c658-308a-5763-b0e5-a4546cdcb0d9}"
  description="counter = 1 at the start, +1 at every whole second (time events); at counter = 10 (t = 9 s from t0 = 0) it asks to terminate"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Stair" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.2"/>
  <ModelVariables>
    <ScalarVariable name="counter" valueReference="0" description="counts the seconds" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" description="counter as a Real" causality="output" variability="discrete"><Real/></ScalarVariable>
    <ScalarVariable name="terminates" valueReference="2" description="at counter = 10: ask to terminate (true) or only discard the step (false)" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
