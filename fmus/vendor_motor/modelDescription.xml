<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="VendorMotor" guid="{robocosim-vendor-motor-1}"
  description="Two PM DC motors (eq. 1), vendor names and units: mA, rpm"
  author="ACME Drives (robocosim test vendor)" generationTool="robocosim fmus/cfmu.py"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="VendorMotor" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="false" canBeInstantiatedOnlyOncePerProcess="false"
    canInterpolateInputs="true" needsExecutionTool="false"/>
  <UnitDefinitions>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="mA"><BaseUnit A="1" factor="0.001"/></Unit>
    <Unit name="rpm"><BaseUnit rad="1" s="-1" factor="0.10471975511965977"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="H"><BaseUnit kg="1" m="2" s="-2" A="-2"/></Unit>
    <Unit name="Ohm"><BaseUnit kg="1" m="2" s="-3" A="-2"/></Unit>
    <Unit name="V.s/rad"><BaseUnit kg="1" m="2" s="-2" A="-1" rad="-1"/></Unit>
    <Unit name="N.m/A"><BaseUnit kg="1" m="2" s="-2" A="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="1e-4"/>
  <ModelVariables>
    <ScalarVariable name="V_a1" valueReference="0" causality="input" variability="continuous" description="armature voltage, motor 1"><Real unit="V" start="0"/></ScalarVariable>
    <ScalarVariable name="V_a2" valueReference="1" causality="input" variability="continuous" description="armature voltage, motor 2"><Real unit="V" start="0"/></ScalarVariable>
    <ScalarVariable name="n_1" valueReference="2" causality="input" variability="continuous" description="shaft speed, motor 1"><Real unit="rpm" start="0"/></ScalarVariable>
    <ScalarVariable name="n_2" valueReference="3" causality="input" variability="continuous" description="shaft speed, motor 2"><Real unit="rpm" start="0"/></ScalarVariable>
    <ScalarVariable name="I_a1" valueReference="4" causality="output" variability="continuous" initial="exact" description="armature current, motor 1"><Real unit="mA" start="0"/></ScalarVariable>
    <ScalarVariable name="I_a2" valueReference="5" causality="output" variability="continuous" initial="exact" description="armature current, motor 2"><Real unit="mA" start="0"/></ScalarVariable>
    <ScalarVariable name="T_m1" valueReference="6" causality="output" variability="continuous" initial="calculated" description="torque, motor 1"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="T_m2" valueReference="7" causality="output" variability="continuous" initial="calculated" description="torque, motor 2"><Real unit="N.m"/></ScalarVariable>
    <ScalarVariable name="L_a1" valueReference="8" causality="parameter" variability="fixed" description="armature inductance, motor 1"><Real unit="H" start="0.025"/></ScalarVariable>
    <ScalarVariable name="L_a2" valueReference="9" causality="parameter" variability="fixed" description="armature inductance, motor 2"><Real unit="H" start="0.025"/></ScalarVariable>
    <ScalarVariable name="R_a1" valueReference="10" causality="parameter" variability="fixed" description="armature resistance, motor 1"><Real unit="Ohm" start="1"/></ScalarVariable>
    <ScalarVariable name="R_a2" valueReference="11" causality="parameter" variability="fixed" description="armature resistance, motor 2"><Real unit="Ohm" start="1"/></ScalarVariable>
    <ScalarVariable name="k_e1" valueReference="12" causality="parameter" variability="fixed" description="back-emf constant, motor 1"><Real unit="V.s/rad" start="1"/></ScalarVariable>
    <ScalarVariable name="k_e2" valueReference="13" causality="parameter" variability="fixed" description="back-emf constant, motor 2"><Real unit="V.s/rad" start="1"/></ScalarVariable>
    <ScalarVariable name="k_t1" valueReference="14" causality="parameter" variability="fixed" description="torque constant, motor 1"><Real unit="N.m/A" start="10"/></ScalarVariable>
    <ScalarVariable name="k_t2" valueReference="15" causality="parameter" variability="fixed" description="torque constant, motor 2"><Real unit="N.m/A" start="10"/></ScalarVariable>
    <ScalarVariable name="fault_time" valueReference="16" causality="parameter" variability="fixed" description="time of a simulated sensor fault (doStep error)"><Real unit="s" start="1e300"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="5"/><Unknown index="6"/><Unknown index="7"/><Unknown index="8"/></Outputs>
    <InitialUnknowns><Unknown index="7"/><Unknown index="8"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
