<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Clock" guid="{4dd97551-0bc0-5136-9553-1d01457e46b5}"
  description="time events at every multiple of 0.25 s after the start, inside communication steps: count +1, tick toggles, quarter = Q(count mod 4 + 1)"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Clock" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <TypeDefinitions>
    <SimpleType name="Quarter">
      <Enumeration>
        <Item name="Q1" value="1"/>
        <Item name="Q2" value="2"/>
        <Item name="Q3" value="3"/>
        <Item name="Q4" value="4"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0.5" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="tick" valueReference="0" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="count" valueReference="1" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="quarter" valueReference="2" causality="output" variability="discrete"><Enumeration declaredType="Quarter"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
