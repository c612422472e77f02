<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Warn" guid="{a5e77e27-7f9c-5d03-b0fa-04873af3fba6}"
  description="der(x) = u, y = x, u held over the step (as Integrator); steps, reads and writes that answer fmi2Warning or fmi2Discard, a requested stop or a pythonfmu-style refusal at stop_at"
  generationTool="tests/conformance/build.py" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Warn" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0"
    providesDirectionalDerivative="false"/>
  <LogCategories>
    <Category name="logEvents"/>
    <Category name="logStatusWarning"/>
    <Category name="logStatusDiscard"/>
    <Category name="logStatusError"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"><Real/></ScalarVariable>
    <ScalarVariable name="warn_step" valueReference="2" description="every fmi2DoStep answers fmi2Warning (and logs it)" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="warn_read" valueReference="3" description="every get call answers fmi2Warning (and logs it)" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="stop_at" valueReference="4" description="the step reaching this time stops there and asks to terminate" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="refuse" valueReference="5" description="at stop_at: log an error and refuse the step (fmi2Discard, fmi2Terminated true) instead of asking to terminate" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="warn_write" valueReference="6" description="every set call of an input answers fmi2Warning (and logs it)" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="no_set_prior" valueReference="7" description="the last fmi2DoStep's noSetFMUStatePriorToCurrentPoint" causality="output" variability="discrete" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="discard_read" valueReference="8" description="every get call answers fmi2Discard (and logs it)" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="discard_write" valueReference="9" description="every set call of an input answers fmi2Discard (and logs it)" causality="parameter" variability="fixed" initial="exact"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="8" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
