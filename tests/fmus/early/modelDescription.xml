<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Early" guid="{5d1f6a0e-early-0001}"
  description="Damped oscillator that reads its parameters only at fmi2EnterInitializationMode (test FMU)"
  generationTool="halfcar-pso tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="early" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m2.s"><BaseUnit m="2" s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.01"/>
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
    <ScalarVariable name="flip" valueReference="6" causality="parameter" variability="fixed" description="Start at x = -x0">
      <Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="substeps" valueReference="7" causality="parameter" variability="fixed" description="RK4 steps per millisecond">
      <Integer start="1" min="1" max="100"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="8" causality="parameter" variability="fixed" description="A label; label_len is its length">
      <String start=""/></ScalarVariable>
    <ScalarVariable name="label_len" valueReference="9" causality="output" variability="discrete" initial="calculated" description="Length of label">
      <Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="5"/><Unknown index="6"/><Unknown index="10"/></Outputs>
    <InitialUnknowns><Unknown index="5"/><Unknown index="6"/><Unknown index="10"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
