"""pythonfmu slave: the half-car model as an FMI 2.0 co-simulation FMU.

The slave only translates between FMI and the model core: its variables are the rows of
:mod:`variables` (value reference = row), values are checked as they are set, and
:mod:`cosim` advances the core's RK4 with internal steps of ``dt`` inside each ``doStep``. Parameters are read at
``exitInitializationMode`` (pythonfmu also instantiates this class at build time, so
``__init__`` derives nothing from them).

Inside the FMU the core is the package ``halfcar_core`` (a copy of ``fmu_src``'s model
modules, named apart so that it never clashes with an installed ``fmu_src``).
"""

from pythonfmu import (DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real,
                       String)
from pythonfmu.enums import Fmi2Status
from xml.etree.ElementTree import Element, SubElement

if __package__:  # imported as fmu_src.HalfCarSeat (development)
    from . import binary, cosim, model, variables
else:  # loaded by the FMU's binary from resources/
    from halfcar_core import binary, cosim, model, variables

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


_START = {v.name: (v.start if v.start is not None else 0.0) for v in variables.VARIABLES}


class HalfCarSeat(Fmi2Slave):
    """5-DOF half-car with a cubic seat spring on the paper's road bump or an external road."""

    author = "halfcar-pso contributors"
    description = ("5-DOF half vehicle with a nonlinear (cubic) seat spring, Yildiz 2019, "
                   "RK4 with internal step dt; running ride-comfort peaks as outputs")
    license = "MIT"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=model.T_END, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        binary.release_at_exit(kwargs.get("resources"))
        # fmi2Reset re-creates this object, once per evaluation in an optimizer: start values
        # are copied in one go, and the pythonfmu variable objects are made only for to_xml.
        self.__dict__.update(_START)
        self._y = model.ZERO_STATE
        self._m = model.EMPTY_METRICS
        self._a = (0.0,) * 5
        self._p = None              # set at exitInitializationMode: parameters are fixed
        self._r = None
        self._t0 = 0.0
        self._t_stop = None

    # -- variables: value reference = row index in variables.VARIABLES -----------------------

    def get_real(self, vrs):
        return [float(getattr(self, self._variable(vr, False).name)) for vr in vrs]

    def set_real(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._set_checked(self._variable(vr, False, settable=True), value)

    def get_integer(self, vrs):
        return [int(getattr(self, self._variable(vr, True).name)) for vr in vrs]

    def set_integer(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._set_checked(self._variable(vr, True, settable=True), value)

    def get_string(self, vrs):
        return [str(getattr(self, self._variable(vr, False, string=True).name)) for vr in vrs]

    def set_string(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._set_checked(self._variable(vr, False, settable=True, string=True), value)

    def _variable(self, vr, integer, settable=False, string=False):
        """The row of value reference ``vr``, refusing a wrong type or setting an output."""
        v = variables.VARIABLES[vr] if 0 <= vr < len(variables.VARIABLES) else None
        if v is None:
            self._fail(f"no variable has valueReference {vr}")
        if v.integer != integer or v.string != string:
            self._fail(f"variable {v.name} (valueReference {vr}) is not of type "
                       f"{'Integer' if integer else 'String' if string else 'Real'}")
        if settable and v.kind == "output":
            self._fail(f"variable {v.name} is an output and cannot be set")
        if settable and v.kind == "parameter" and self._p is not None:
            self._fail(f"parameter {v.name} is fixed: set it before fmi2ExitInitializationMode "
                       f"(or after fmi2Reset)")
        return v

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

    def _set_checked(self, v, value):
        problem = variables.check_value(v, value)
        if problem is not None and problem.fatal:
            self._fail(problem.message)
        if problem is not None:
            self.log(problem.message, Fmi2Status.warning)
        setattr(self, v.name, variables.convert(v, value))

    def _fail(self, message):
        """Refuse the current FMI call: pythonfmu turns the exception into fmi2Fatal; the
        log carries the reason (the exception text itself is lost by pythonfmu)."""
        self.log(message, Fmi2Status.error)
        binary.balance_fatal_release(self)
        raise ValueError(message)

    # -- FMI life cycle ----------------------------------------------------------------------

    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        self._t0 = start_time
        self._t_stop = stop_time

    def exit_initialization_mode(self):
        self._p = tuple(float(getattr(self, name)) for name in model.PARAMETER_NAMES)
        t0 = self._t0
        try:
            cosim.begin(self, t0, t_stop=self._t_stop)
        except cosim.SetupError as e:
            self._p = None
            self._fail(str(e))
        self.__dict__.update(cosim.outputs(self, t0))

    def do_step(self, current_time, step_size):
        problem = cosim.step(self, current_time, step_size)
        if problem:
            self.log(problem, Fmi2Status.error)
            return False  # pythonfmu reports fmi2Discard; the outputs keep current_time
        self.__dict__.update(cosim.outputs(self, current_time + step_size))
        return True

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) ------------------------------

    def _get_fmu_state(self):
        state = {v.name: getattr(self, v.name) for v in variables.VARIABLES}
        state.update(_y=list(self._y), _m=list(self._m), _a=list(self._a),
                     _p=None if self._p is None else list(self._p),
                     _r=None if self._r is None else list(self._r),
                     _t0=getattr(self, "_t0", 0.0))
        return state

    def _set_fmu_state(self, state):
        for name, value in state.items():
            if name in ("_y", "_m", "_a", "_p", "_r"):
                value = None if value is None else tuple(value)
            setattr(self, name, value)

    # -- modelDescription ------------------------------------------------------------------

    def to_xml(self, model_options=dict()):
        """pythonfmu's description, completed: units, ranges, capabilities, ModelStructure."""
        self._register_all()
        root = super().to_xml(model_options)
        root.find("CoSimulation").attrib.update(_CAPABILITIES)
        _add_unit_definitions(root)
        rows = {v.name: v for v in variables.VARIABLES}
        outputs = []
        for index, sv in enumerate(root.find("ModelVariables"), start=1):
            v = rows[sv.get("name")]
            typed = sv[0]
            if not (v.integer or v.string):
                typed.set("unit", v.unit)
            if v.min is not None:
                typed.set("min", _fmt(v.min, v.integer))
            if v.max is not None:
                typed.set("max", _fmt(v.max, v.integer))
            if v.kind == "output":
                outputs.append(index)
        structure = root.find("ModelStructure")
        structure.clear()
        # Outputs are computed inside doStep only: no direct feedthrough from the inputs.
        out_node = SubElement(structure, "Outputs")
        init_node = SubElement(structure, "InitialUnknowns")
        for index in outputs:
            SubElement(out_node, "Unknown", index=str(index), dependencies="")
            SubElement(init_node, "Unknown", index=str(index))
        return root


def _fmt(value, integer):
    return str(int(value)) if integer else f"{value:.16g}"


def _add_unit_definitions(root):
    used = sorted({v.unit for v in variables.VARIABLES if not (v.integer or v.string)})
    node = Element("UnitDefinitions")
    for unit in used:
        u = SubElement(node, "Unit", name=unit)
        if variables.UNITS[unit] is not None:  # None: no integer exponents (VDV's m/s^1.75)
            SubElement(u, "BaseUnit", {k: str(e) for k, e in variables.UNITS[unit].items()})
    # FMI 2.0 order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
    position = list(root).index(root.find("CoSimulation")) + 1
    root.insert(position, node)
