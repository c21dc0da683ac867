"""pythonfmu slave: the half-car model as an FMI 2.0 co-simulation FMU.

A thin FMI 2.0 layer over :class:`slave.SlaveBase`, which holds the entry guard, the state
machine, the checks, the FMU state and the ModelStructure for both FMUs. This module maps
pythonfmu's method names and status enum, and writes FMI 2.0's XML (units, ranges, the
road's enumeration type, ModelStructure by index). Its variables are the rows of
:mod:`variables` (value reference = row); :mod:`cosim` advances the core's RK4 with internal
steps of ``dt`` inside each ``doStep``. Parameters are read at ``exitInitializationMode``
(pythonfmu also instantiates this class at build time, so ``__init__`` derives nothing from
them).

Inside the FMU the core is the package ``halfcar_core`` (a copy of ``fmu_src``'s model
modules, named apart so that it never clashes with an installed ``fmu_src``).
"""

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu import Fmi2Slave as _PythonFmuSlave
from pythonfmu.enums import Fmi2Status
from xml.etree.ElementTree import Element, SubElement

if __package__:  # imported as fmu_src.HalfCarSeat (development)
    from . import binary, model, slave, variables
    from .slave import SETTABLE, SlaveBase, entry
else:  # loaded by the FMU's binary from resources/
    from halfcar_core import binary, model, slave, variables
    from halfcar_core.slave import SETTABLE, SlaveBase, entry

_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"parameter": Fmi2Variability.fixed, "input": Fmi2Variability.continuous,
                "output": Fmi2Variability.continuous}
_CAPABILITIES = {
    "needsExecutionTool": "true",  # a Python 3 interpreter (libpython) on the host
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",  # inputs are extrapolated with du_f/du_r, not set derivatives
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}


class Fmi2Slave(SlaveBase, _PythonFmuSlave):
    """pythonfmu's Fmi2Slave under the shared slave base.

    Named ``Fmi2Slave`` because pythonfmu's binary finds the slave class by matching the line
    ``class <Name>(Fmi2Slave):`` in this file.
    """


class HalfCarSeat(Fmi2Slave):
    """5-DOF half-car with a cubic seat spring on the paper's road bump or an external road."""

    author = slave.AUTHOR
    description = (slave.DESCRIPTION
                   + ", RK4 with internal step dt; running ride-comfort peaks as outputs")
    license = slave.LICENSE
    version = slave.VERSION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=model.T_END,
                                           step_size=slave.DEFAULT_STEP)

    STATUS_ERROR = Fmi2Status.error
    STATUS_WARNING = Fmi2Status.warning
    # do_step: True is fmi2OK; False is fmi2Discard, for a refused step too (pythonfmu 0.7's
    # DoStep returns a bool: it cannot say fmi2Error). State and outputs keep current_time.
    STEP_OK, STEP_DISCARD, STEP_ERROR = True, False, False
    FMI_PREFIX = "fmi2"
    START_TIME_KNOWN = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        binary.release_at_exit(kwargs.get("resources"))
        # fmi2Reset re-creates this object, once per evaluation in an optimizer: start values
        # are copied in one go, and the pythonfmu variable objects are made only for to_xml.
        self._init_core()

    # -- variables: value reference = row index in variables.VARIABLES -----------------------

    @entry()
    def get_real(self, vrs):
        return self._get_values(vrs, False)

    @entry(*SETTABLE)
    def set_real(self, vrs, values):
        self._set_values(vrs, values, False)

    @entry()
    def get_integer(self, vrs):
        return self._get_values(vrs, True)

    @entry(*SETTABLE)
    def set_integer(self, vrs, values):
        self._set_values(vrs, values, True)

    # -- modelDescription ------------------------------------------------------------------

    def _register_all(self):
        """pythonfmu's variable objects, in value-reference order (for the modelDescription)."""
        if self.vars:
            return
        for v in variables.VARIABLES:
            cls = Integer if v.integer else String if v.string else Real
            kwargs = dict(causality=_CAUSALITY[v.kind], variability=_VARIABILITY[v.kind],
                          description=v.description)
            if v.kind == "output":
                kwargs["getter"] = lambda name=v.name: getattr(self, name)
                kwargs["setter"] = None
            else:
                kwargs["setter"] = lambda value, var=v: self._set_checked(var, value)
            self.register_variable(cls(v.name, **kwargs))
        assert [sv.name for sv in self.vars.values()] == [v.name for v in variables.VARIABLES]

    def to_xml(self, model_options=dict()):
        """pythonfmu's description, completed: units, ranges, capabilities, ModelStructure."""
        self._register_all()
        root = super().to_xml(model_options)
        root.find("CoSimulation").attrib.update(_CAPABILITIES)
        _add_unit_definitions(root)
        rows = {v.name: v for v in variables.VARIABLES}
        index = {}
        for i, sv in enumerate(root.find("ModelVariables"), start=1):
            v = rows[sv.get("name")]
            index[v.name] = i
            typed = sv[0]
            if v.enumeration is not None:
                # pythonfmu has no Enumeration variables: an Integer element renamed (FMI 2.0
                # accesses enumerations through fmi2Get/SetInteger, so nothing else changes).
                typed.tag = "Enumeration"
                typed.set("declaredType", v.enumeration.name)
            elif not (v.integer or v.string):
                typed.set("unit", v.unit)
            typed.attrib.update(slave.range_attributes(v))
        structure = root.find("ModelStructure")
        structure.clear()
        # FMI 2.0 CS: the knowns at a communication point are the inputs (slave.py derives
        # the same dependencies for the FMI 3.0 FMU, which adds its ME knowns).
        deps = slave.output_dependencies()
        out_node = SubElement(structure, "Outputs")
        init_node = SubElement(structure, "InitialUnknowns")
        outputs = [v.name for v in variables.VARIABLES if v.kind == "output"]
        for name in outputs:
            SubElement(out_node, "Unknown", index=str(index[name]),
                       dependencies=" ".join(str(index[k]) for k in deps.inputs[name]))
        for name in outputs:
            SubElement(init_node, "Unknown", index=str(index[name]))
        return root


def _add_unit_definitions(root):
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
