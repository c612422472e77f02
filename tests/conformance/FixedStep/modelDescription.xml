<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="FixedStep" guid="{c64940be-240f-58a4-8607-6b812f9349d6}"
  description="cannot handle a variable communication step: refuses a step that differs from its first one; y = u (direct feedthrough, no dependencies attribute: depends on every input)"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="FixedStep" canHandleVariableCommunicationStepSize="false" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="2" description="number of steps taken" causality="output" variability="discrete"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
