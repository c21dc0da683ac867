<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Adaptive" guid="{9c3a7d41-adaptive-0002}"
  description="Damped oscillator integrated with a variable step to the tolerance given at set-up (test FMU)"
  generationTool="halfcar-pso tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="adaptive" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m2.s"><BaseUnit m="2" s="1"/></Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="40" tolerance="1e-9" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="m" valueReference="0" causality="parameter" variability="fixed" description="Mass">
      <Real start="1" unit="kg" min="1e-6"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed" description="Spring stiffness">
      <Real start="1" unit="N/m" min="0"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="2" causality="parameter" variability="fixed" description="Damping coefficient">
      <Real start="0.5" unit="N.s/m" min="0"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed" description="Initial displacement">
      <Real start="1" unit="m"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="4" causality="output" variability="continuous" initial="calculated" description="Displacement">
      <Real unit="m"/></ScalarVariable>
    <ScalarVariable name="ise" valueReference="5" causality="output" variability="continuous" initial="calculated" description="Integral of x^2 since t = 0">
      <Real unit="m2.s"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="6" causality="output" variability="discrete" initial="calculated" description="Accepted internal steps since t = 0">
      <Integer/></ScalarVariable>
    <ScalarVariable name="rtol" valueReference="7" causality="calculatedParameter" variability="fixed" initial="calculated" description="Relative tolerance of the solver (from fmi2SetupExperiment, else 1e-2)">
      <Real unit="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="5"/><Unknown index="6"/><Unknown index="7"/></Outputs>
    <InitialUnknowns><Unknown index="5"/><Unknown index="6"/><Unknown index="7"/><Unknown index="8"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
