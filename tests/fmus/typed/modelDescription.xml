<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Typed" instantiationToken="{0b7e8c52-typed-0003}"
  description="First-order lag with an interface of every FMI 3.0 scalar type and an array (test FMU)"
  generationTool="halfcar-pso tests" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="typed" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="1"/>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Mode">
      <Item name="squared" value="1" description="err = (x - r)^2"/>
      <Item name="absolute" value="2" description="err = |x - r|"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="Simulation time" unit="s"/>
    <Float32 name="a" valueReference="1" causality="parameter" variability="fixed" start="1" min="0" max="100" unit="1/s" description="Relaxation rate"/>
    <Int32 name="n" valueReference="2" causality="parameter" variability="fixed" start="0" min="0" max="10" description="A count; dev = (n - 3)^2"/>
    <Boolean name="on" valueReference="3" causality="parameter" variability="fixed" start="false" description="x moves only when true"/>
    <Float64 name="r" valueReference="4" causality="parameter" variability="fixed" start="1" unit="1" description="Target of x"/>
    <Enumeration name="mode" valueReference="5" declaredType="Mode" causality="parameter" variability="fixed" start="1" description="How err measures x - r"/>
    <String name="tag" valueReference="6" causality="parameter" variability="fixed" description="A label; tag_len is its length"><Start value=""/></String>
    <Binary name="blob" valueReference="7" causality="parameter" variability="fixed" description="Bytes; blob_len is their number"><Start value="0102"/></Binary>
    <Int8 name="i8" valueReference="8" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <UInt8 name="u8" valueReference="9" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <Int16 name="i16" valueReference="10" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <UInt16 name="u16" valueReference="11" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <Int32 name="i32" valueReference="12" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <UInt32 name="u32" valueReference="13" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <Int64 name="i64" valueReference="14" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <UInt64 name="u64" valueReference="15" causality="parameter" variability="fixed" start="0" description="Summed into int_sum"/>
    <Float64 name="A" valueReference="16" causality="parameter" variability="fixed" start="1 2" unit="1" description="Output gains: xs = A x"><Dimension start="2"/></Float64>
    <Float32 name="u" valueReference="17" causality="input" variability="continuous" start="0" unit="1/s" description="Input rate"/>
    <Boolean name="hold" valueReference="18" causality="input" variability="discrete" start="false" description="x stays while true"/>
    <Float32 name="x" valueReference="19" causality="output" variability="continuous" initial="calculated" unit="1" description="State"/>
    <Float32 name="err" valueReference="20" causality="output" variability="continuous" initial="calculated" unit="1" description="Distance of x from r (mode)"/>
    <Int32 name="dev" valueReference="21" causality="output" variability="discrete" initial="calculated" description="(n - 3)^2"/>
    <Int64 name="int_sum" valueReference="22" causality="output" variability="discrete" initial="calculated" description="Sum of the integer parameters (modulo 2^64)"/>
    <UInt8 name="tag_len" valueReference="23" causality="output" variability="discrete" initial="calculated" description="Length of tag"/>
    <UInt32 name="blob_len" valueReference="24" causality="output" variability="discrete" initial="calculated" description="Number of bytes of blob"/>
    <Float64 name="xs" valueReference="25" causality="output" variability="continuous" initial="calculated" unit="1" description="A x"><Dimension start="2"/></Float64>
    <Float64 name="x64" valueReference="26" causality="output" variability="continuous" initial="calculated" unit="1" description="State x in double precision"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="19"/><Output valueReference="20"/><Output valueReference="21"/>
    <Output valueReference="22"/><Output valueReference="23"/><Output valueReference="24"/>
    <Output valueReference="25"/><Output valueReference="26"/>
    <InitialUnknown valueReference="19"/><InitialUnknown valueReference="20"/><InitialUnknown valueReference="21"/>
    <InitialUnknown valueReference="22"/><InitialUnknown valueReference="23"/><InitialUnknown valueReference="24"/>
    <InitialUnknown valueReference="25"/><InitialUnknown valueReference="26"/>
  </ModelStructure>
</fmiModelDescription>
