<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Gain" guid="{423e94e1-6f72-50b5-a1ed-0eba12b06e89}"
  description="y = k*u + b, direct feedthrough (declared)"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Gain" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies="3"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4" dependencies="1 2 3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
