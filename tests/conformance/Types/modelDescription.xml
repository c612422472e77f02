<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Types" guid="{727fee26-4812-515e-8611-c56f8cad6ef0}"
  description="A parameter, an input and two outputs of every FMI 2.0 type: y_T = u_T (direct feedthrough), q_T = p_T"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Types" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <TypeDefinitions>
    <SimpleType name="Mode">
      <Enumeration>
        <Item name="Off" value="1"/>
        <Item name="Slow" value="2"/>
        <Item name="Fast" value="3"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <ModelVariables>
    <ScalarVariable name="p_real" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="1.5"/></ScalarVariable>
    <ScalarVariable name="p_int" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Integer start="3"/></ScalarVariable>
    <ScalarVariable name="p_bool" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="p_string" valueReference="3" causality="parameter" variability="fixed" initial="exact"><String start="hello"/></ScalarVariable>
    <ScalarVariable name="p_enum" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Enumeration declaredType="Mode" start="2"/></ScalarVariable>
    <ScalarVariable name="u_real" valueReference="5" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u_int" valueReference="6" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="u_bool" valueReference="7" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="u_string" valueReference="8" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <ScalarVariable name="u_enum" valueReference="9" causality="input" variability="discrete"><Enumeration declaredType="Mode" start="1"/></ScalarVariable>
    <ScalarVariable name="y_real" valueReference="10" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="y_int" valueReference="11" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="y_bool" valueReference="12" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="y_string" valueReference="13" causality="output" variability="discrete"><String/></ScalarVariable>
    <ScalarVariable name="y_enum" valueReference="14" causality="output" variability="discrete"><Enumeration declaredType="Mode"/></ScalarVariable>
    <ScalarVariable name="q_real" valueReference="15" causality="output" variability="discrete"><Real/></ScalarVariable>
    <ScalarVariable name="q_int" valueReference="16" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="q_bool" valueReference="17" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="q_string" valueReference="18" causality="output" variability="discrete"><String/></ScalarVariable>
    <ScalarVariable name="q_enum" valueReference="19" causality="output" variability="discrete"><Enumeration declaredType="Mode"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies="6"/>
      <Unknown index="12" dependencies="7"/>
      <Unknown index="13" dependencies="8"/>
      <Unknown index="14" dependencies="9"/>
      <Unknown index="15" dependencies="10"/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11" dependencies="6"/>
      <Unknown index="12" dependencies="7"/>
      <Unknown index="13" dependencies="8"/>
      <Unknown index="14" dependencies="9"/>
      <Unknown index="15" dependencies="10"/>
      <Unknown index="16" dependencies="1"/>
      <Unknown index="17" dependencies="2"/>
      <Unknown index="18" dependencies="3"/>
      <Unknown index="19" dependencies="4"/>
      <Unknown index="20" dependencies="5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
