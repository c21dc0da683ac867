"""The modelDescription of both FMUs: ranges, units, capability flags and the ModelStructure.

pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0) write a skeleton from the variables the slave
registers (``to_xml``); :func:`complete_fmi2` and :func:`complete_fmi3` complete it from
:mod:`variables`, the one table of the interface, in the same steps: the capability flags,
the units, each variable's unit and range, then each output's dependencies. Those are
derived from the model functions themselves (:func:`output_dependencies`), so the
ModelStructure cannot drift from the equations.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from xml.etree.ElementTree import Element, SubElement

from . import model, variables

#: The smallest positive normal double: the declared ``min`` of a variable that must be > 0.
#: FMI's min is inclusive, so ``min="0"`` would tell a host (an optimizer checking a design
#: box, a GUI) that 0 is allowed where the FMU refuses it (a mass, a speed, a stiffness).
POSITIVE_MIN = 2.2250738585072014e-308

#: Co-simulation capabilities of the FMI 2.0 FMU.
FMI2_CAPABILITIES = {
    "needsExecutionTool": "true",  # a Python 3 interpreter (libpython) on the host
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",  # inputs are extrapolated with du_f/du_r, not set derivatives
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}
#: Capability flags of the FMI 3.0 FMU, written over pythonfmu3's (whose loop copies the value
#: of canSerializeFMUState into canHandleVariableCommunicationStepSize and
#: needsCompletedIntegratorStep, and which defaults state handling to false).
_FMI3_COMMON = {
    "needsExecutionTool": "true",  # a Python 3 interpreter (libpython) on the host
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
}
FMI3_ME_CAPABILITIES = {
    **_FMI3_COMMON,
    # the running extrema take the accepted points (the shim forwards the call: pythonfmu3's
    # library does not)
    "needsCompletedIntegratorStep": "true",
    "providesEvaluateDiscreteStates": "false"}
FMI3_CS_CAPABILITIES = {
    **_FMI3_COMMON,
    "canHandleVariableCommunicationStepSize": "true",
    "maxOutputDerivativeOrder": "0",  # fmi3GetOutputDerivatives is not implemented
    "providesIntermediateUpdate": "false",
    "mightReturnEarlyFromDoStep": "false",
    "canReturnEarlyAfterIntermediateUpdate": "false",
    "hasEventMode": "false",
    "providesEvaluateDiscreteStates": "false"}

_OUTPUTS = tuple(v.name for v in variables.VARIABLES if v.kind == "output")


def _xml_real(x: float) -> str:
    """The shortest text that reads back as ``x`` (``8``, not ``8.0``)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def range_attributes(v: variables.Variable) -> dict[str, str]:
    """The modelDescription's ``min``/``max`` of ``v`` (its valid range), as XML text."""
    fmt = (lambda x: str(int(x))) if v.integer else _xml_real
    low = POSITIVE_MIN if v.positive and v.min == 0.0 and not v.integer else v.min
    return {k: fmt(x) for k, x in (("min", low), ("max", v.max)) if x is not None}


def complete_fmi2(root: Element) -> Element:
    """pythonfmu's description completed: capabilities, UnitDefinitions and the road's
    enumeration type, units and ranges, the ModelStructure (FMI 2.0 names a variable by its
    1-based position in ModelVariables; the knowns of co-simulation are the inputs)."""
    root.find("CoSimulation").attrib.update(FMI2_CAPABILITIES)
    _add_fmi2_unit_definitions(root)
    ref = {}
    for i, sv in enumerate(root.find("ModelVariables"), start=1):
        v = variables.BY_NAME[sv.get("name")]
        ref[v.name] = i
        typed = sv[0]
        if v.enumeration is not None:
            # pythonfmu has no Enumeration variables: an Integer element renamed (FMI 2.0
            # accesses enumerations through fmi2Get/SetInteger, so nothing else changes).
            typed.tag = "Enumeration"
            typed.set("declaredType", v.enumeration.name)
        elif not (v.integer or v.string):
            typed.set("unit", v.unit)
        typed.attrib.update(range_attributes(v))
    deps = output_dependencies()
    structure = root.find("ModelStructure")
    structure.clear()
    out_node = SubElement(structure, "Outputs")
    init_node = SubElement(structure, "InitialUnknowns")
    for name in _OUTPUTS:
        SubElement(out_node, "Unknown", index=str(ref[name]),
                   dependencies=" ".join(str(ref[k]) for k in deps.inputs[name]))
    for name in _OUTPUTS:
        SubElement(init_node, "Unknown", index=str(ref[name]))
    return root


def complete_fmi3(root: Element, time_vr: int) -> Element:
    """pythonfmu3's description completed: capability flags, units, ranges, the outputs'
    dependencies (FMI 3.0 names a variable by its valueReference; the knowns of Model
    Exchange are the inputs, the continuous states, time ``time_vr`` and the ride states)."""
    root.find("ModelExchange").attrib.update(FMI3_ME_CAPABILITIES)
    root.find("CoSimulation").attrib.update(FMI3_CS_CAPABILITIES)
    for unit in root.iter("Unit"):  # no BaseUnit for a unit without integer exponents
        if variables.UNITS.get(unit.get("name"), {}) is None:
            for base in unit.findall("BaseUnit"):
                unit.remove(base)
    ref = {}
    for sv in root.find("ModelVariables"):
        ref[sv.get("name")] = int(sv.get("valueReference"))
        v = variables.BY_NAME.get(sv.get("name"))
        if v is not None:
            sv.attrib.update(range_attributes(v))
    deps = output_dependencies()
    names = {ref[name]: name for name in _OUTPUTS}
    for node in root.find("ModelStructure").findall("Output"):
        name = names[int(node.get("valueReference"))]
        knowns = list(deps.inputs[name]) + list(deps.states[name])
        timed = name in deps.time or name in deps.ride_time
        refs = (sorted(ref[k] for k in knowns) + ([time_vr] if timed else [])
                + [ref[k] for k in deps.ride.get(name, ())])
        node.set("dependencies", " ".join(map(str, refs)))
    return root


def _add_fmi2_unit_definitions(root: Element) -> None:
    """UnitDefinitions and TypeDefinitions (the road's enumeration), in FMI 2.0's order:
    CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ..."""
    used = sorted({v.unit for v in variables.VARIABLES if not (v.integer or v.string)})
    units = Element("UnitDefinitions")
    for unit in used:
        u = SubElement(units, "Unit", name=unit)
        if variables.UNITS[unit] is not None:  # None: no integer exponents (VDV's m/s1.75)
            SubElement(u, "BaseUnit", {k: str(e) for k, e in variables.UNITS[unit].items()})
    types = Element("TypeDefinitions")
    for etype in {v.enumeration.name: v.enumeration for v in variables.VARIABLES
                  if v.enumeration is not None}.values():
        simple = SubElement(types, "SimpleType", name=etype.name)
        node = SubElement(simple, "Enumeration")
        for item in etype.items:
            SubElement(node, "Item", name=item.name, value=str(item.value),
                       description=item.description)
    position = list(root).index(root.find("CoSimulation")) + 1
    root.insert(position, units)
    root.insert(position + 1, types)


# -- ModelStructure --------------------------------------------------------------------------

@dataclass(frozen=True)
class Dependencies:
    """Which knowns each output depends on at the same instant (FMI's ``dependencies``)."""
    #: output name -> names of the inputs it depends on (the knowns of FMI 2.0 CS)
    inputs: dict
    #: output name -> names of the continuous states it depends on (FMI 3.0 ME knowns)
    states: dict
    #: outputs that depend on time (through the bump road), FMI 3.0's independent variable
    time: frozenset
    #: FMI 3.0 Model Exchange: output name -> the ride states (model.RIDE_STATE_NAMES) it is
    #: formed from, and the outputs that also depend on time there (r.m.s. over the elapsed time)
    ride: dict = None
    ride_time: frozenset = frozenset()


def output_dependencies() -> Dependencies:
    """Derive the dependencies from the model functions themselves, by perturbing each known
    at a generic point (default parameters, non-zero state and road): an output depends on a
    known iff its value changes. The running metrics depend on the history, not on any known
    at the same instant. Called when the modelDescription is written (plain Python: the
    model functions are not compiled when called from Python)."""
    p = model.parameter_tuple({})
    y0 = (0.011, -0.007, 0.013, 0.005, 0.0031, 0.07, -0.05, 0.09, 0.02, -0.013)
    u0 = (0.01, 0.2, -0.02, 0.3)  # u_f, du_f, u_r, du_r
    road_inputs = ("u_f", "du_f", "u_r", "du_r")

    def instant(y, u):
        out = dict(zip(model.STATE_NAMES, y))
        out.update(zip(model.ACCELERATION_NAMES, model.accelerations(y, p, *u)))
        out.update(zip(model.DEFLECTION_NAMES, model.deflections(y, p, u[0], u[2])))
        out.update(zip(model.TIRE_FORCE_NAMES, model.tire_forces(y, p, u)))
        return out

    base = instant(y0, u0)
    instant_names = variables.INSTANT_NAMES + model.TIRE_FORCE_NAMES
    on_states = {name: [] for name in instant_names}
    on_inputs = {name: [] for name in instant_names}
    for i, known in enumerate(model.STATE_NAMES):
        y = list(y0)
        y[i] += 1e-3
        for name, value in instant(tuple(y), u0).items():
            if value != base[name]:
                on_states[name].append(known)
    for i, known in enumerate(road_inputs):
        u = list(u0)
        u[i] += 1e-3
        for name, value in instant(y0, tuple(u)).items():
            if value != base[name]:
                on_inputs[name].append(known)
    for name in model.METRIC_NAMES:
        on_states[name], on_inputs[name] = [], []
    # FMI order: knowns in value-reference order
    order = {v.name: i for i, v in enumerate(variables.VARIABLES)}
    inputs = {k: tuple(sorted(v, key=order.get)) for k, v in on_inputs.items()}
    states = {k: tuple(sorted(v, key=order.get)) for k, v in on_states.items()}
    # Model Exchange's metrics from the ride states, derived the same way
    z0 = tuple(0.3 + 0.01 * i for i in range(len(model.RIDE_STATE_NAMES)))
    x0 = tuple(0.2 + 0.01 * i for i in range(len(model.EMPTY_ME_EXTREMA)))  # running extrema
    base_me = model.me_metric_values(z0, p, 1.5, x0)
    ride = {name: [] for name in model.METRIC_NAMES}
    for i, known in enumerate(model.RIDE_STATE_NAMES):
        z = list(z0)
        z[i] += 1e-3
        for name, a, b in zip(model.METRIC_NAMES, model.me_metric_values(tuple(z), p, 1.5, x0),
                              base_me):
            if a != b and not (math.isnan(a) and math.isnan(b)):
                ride[name].append(known)
    ride_time = frozenset(
        name for name, a, b in zip(model.METRIC_NAMES, model.me_metric_values(z0, p, 1.6, x0),
                                   base_me)
        if a != b and not (math.isnan(a) and math.isnan(b)))
    return Dependencies(inputs=inputs, states=states,
                        time=frozenset(k for k, v in inputs.items() if v),
                        ride={k: tuple(v) for k, v in ride.items()}, ride_time=ride_time)
