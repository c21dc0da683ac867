"""The slave both FMUs share: FMI entry guard, state machine, checks, FMU state.

:mod:`HalfCarSeat` (FMI 2.0 CS, pythonfmu) and :mod:`HalfCarSeat_fmi3` (FMI 3.0 ME + CS,
pythonfmu3) are thin classes over :class:`SlaveBase`, as the Modelica Reference-FMUs'
``fmi2Functions.c`` / ``fmi3Functions.c`` are over one ``model.c``: they map FMI's names,
status enums and flags, register their variables for the XML (:mod:`model_description`
completes it), and add the Model Exchange calls. The slave holds one
:class:`cosim.Simulation` (the Reference-FMUs' ``ModelInstance``) and translates between FMI
and it. What the FMU does lives here once:

* **One entry guard** (:func:`entry`): every method that pythonfmu's or pythonfmu3's C++
  wrapper calls on the slave is decorated with it. It checks the mode (:class:`Mode`),
  turns a refusal (:class:`Refused`) into the error status the wrapper can express, and on
  *every* exception that leaves for the wrapper applies the reference-count workaround of
  :func:`pythonfmu_fixes.balance_fatal_release` first (the wrapper over-releases the slave on that
  path; without the balance the host crashes later in ``fmi2FreeInstance``).
* **Arguments**: value references, types, settability, the fixed-parameter rule, the
  range checks of :mod:`variables`, and ``doStep``'s communication point and step size.
* **FMU state** (get/set/serialize): the variables, the simulation's fields and the mode;
  the **metadata** of both FMUs.

Status mapping (what each wrapper lets the Python side say; the guard uses the most
honest one):

======================  ==========================  ==========================
Python side             pythonfmu 0.7 (FMI 2.0)     pythonfmu3 0.3.4 (FMI 3.0)
======================  ==========================  ==========================
exception               fmi2Fatal                   fmi3Fatal
``do_step`` -> False    fmi2Discard                 fmi3Discard
``do_step`` -> .status  (not read)                  that status (fmi3Error)
======================  ==========================  ==========================

So a refused ``doStep`` returns fmi3Error in FMI 3.0 and fmi2Discard in FMI 2.0 (pythonfmu
cannot return fmi2Error; Discard keeps the instance usable, which is true, where Fatal
would claim it is corrupted); every other refused call can only raise, i.e. Fatal.
"""
from __future__ import annotations

import enum
import functools
import json
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable, Optional

from . import cosim, model, pythonfmu_fixes, variables
from .variables import in_real_range
from .road import ROAD_EXTERNAL

#: Metadata of both FMUs (each version adds what its interfaces do to DESCRIPTION).
AUTHOR = "halfcar-pso contributors"
LICENSE = "MIT"
VERSION = "0.1.0"  # also the distribution's version (pyproject.toml reads it)
DESCRIPTION = "5-DOF half vehicle with a nonlinear (cubic) seat spring, Yildiz 2019"
#: DefaultExperiment: the paper's 3 s horizon, a 1 ms communication step.
DEFAULT_STEP = 0.001


class Mode(enum.IntEnum):
    """The slave's FMI state machine (FMI 3.0 ME's event/continuous-time modes are ``STEP``:
    pythonfmu3 does not tell the Python side about them). An IntEnum: the guard tests
    membership on every call, and an IntEnum hashes in C (a plain Enum in Python)."""
    INSTANTIATED = 0
    INITIALIZATION = 1
    STEP = 2
    TERMINATED = 3
    ERROR = 4

    @property
    def label(self) -> str:
        """How messages name the mode."""
        return _MODE_LABELS[self]


_MODE_LABELS = {Mode.INSTANTIATED: "instantiated", Mode.INITIALIZATION: "initialization mode",
                Mode.STEP: "initialized (step / event / continuous-time mode)",
                Mode.TERMINATED: "terminated", Mode.ERROR: "error"}


ANY_MODE = frozenset(Mode)
#: Modes in which values may be set (parameters only before exitInitializationMode).
SETTABLE = frozenset((Mode.INSTANTIATED, Mode.INITIALIZATION, Mode.STEP))


class Refused(Exception):
    """An FMI call the slave refuses: its text is logged with error status."""


def entry(*modes: Mode, refused: Optional[str] = None) -> Callable:
    """Decorate an FMI entry point of the slave: the one guard every wrapper call goes through.

    ``modes``: where the call is allowed (default: any mode). ``refused``: name of a method
    returning the call's "refused" result (``do_step`` has a status to return); without it a
    refusal can only raise (the wrapper then reports Fatal) and the slave enters ``ERROR``.
    Any other exception is a bug of ours: logged, the slave enters ``ERROR``, and it raises
    after the reference balance. An exception that an inner entry already balanced (pythonfmu3's
    ``to_xml`` calls the getters) is marked, so the balance happens once per exception.
    """
    allowed = frozenset(modes) if modes else ANY_MODE

    def decorate(fn: Callable) -> Callable:
        name = fn.__name__

        @functools.wraps(fn)
        def guarded(self, *args):
            try:
                if self._mode not in allowed:
                    raise Refused(f"{self._fmi_name(name)} is not allowed in mode "
                                  f"'{self._mode.label}'")
                return fn(self, *args)
            except Refused as e:
                self._log_error(str(e))
                if refused is not None:
                    return getattr(self, refused)()
                self._mode = Mode.ERROR
                pythonfmu_fixes.balance_fatal_release(self)
                # no local name for the new exception: its traceback holds this frame, and
                # a cycle would keep the slave alive past the wrapper's last release
                raise _balanced(ValueError(str(e))) from None
            except Exception as e:
                if getattr(e, "balanced", False):
                    raise
                self._mode = Mode.ERROR
                self._log_error(f"{self._fmi_name(name)} failed: {type(e).__name__}: {e}")
                pythonfmu_fixes.balance_fatal_release(self)
                e.balanced = True
                raise

        guarded.fmi_entry = allowed
        return guarded

    return decorate


def _balanced(error: Exception) -> Exception:
    """Mark ``error`` as balanced already (an outer entry must not balance it again)."""
    error.balanced = True
    return error


def _start_values() -> dict[str, Any]:
    return {v.name: (v.start if v.start is not None else 0.0) for v in variables.VARIABLES}


_OUTPUT_NAMES = tuple(v.name for v in variables.VARIABLES if v.kind == "output")
_OUTPUT_SET = frozenset(_OUTPUT_NAMES)
_METRIC_SET = frozenset(model.METRIC_NAMES)
#: Start values of the parameters and inputs (the outputs are kept apart, in ``_out``).
_START = {k: v for k, v in _start_values().items() if k not in _OUTPUT_SET}
_START_OUTPUTS = dict.fromkeys(_OUTPUT_NAMES, 0.0)
#: Name of each Real variable by value reference (None for the other types).
_REAL_NAMES = tuple(None if v.integer or v.string else v.name for v in variables.VARIABLES)
#: Real parameters by value reference: (name, their range as :func:`variables.in_real_range`
#: takes it).
_REAL_PARAMETER_RANGES = {
    vr: (v.name, variables.real_range(v)) for vr, v in enumerate(variables.VARIABLES)
    if v.kind == "parameter" and not (v.integer or v.string)}
#: Integer parameters but the enumerations by value reference: (name, their range as
#: :func:`_in_integer_range` takes it).
_INTEGER_PARAMETER_RANGES = {
    vr: (v.name, (v.min, v.max)) for vr, v in enumerate(variables.VARIABLES)
    if v.kind == "parameter" and v.integer and v.enumeration is None
    and v.min is not None and v.max is not None}


def _in_integer_range(value: int, low: int, high: int) -> bool:
    """The range rule of an integer parameter given as an int (:func:`variables.check_value`)."""
    return low <= value <= high


def _picker(names: list) -> Callable:
    """``pick(mapping)``: the values of ``names`` in ``mapping``, as a tuple."""
    if len(names) == 1:
        name = names[0]
        return lambda mapping: (mapping[name],)
    return operator.itemgetter(*names) if names else (lambda mapping: ())


class _ReadPlan:
    """How a getReal of one list of value references is answered, formed once per list: the
    parameters and inputs from the slave's ``__dict__``, the outputs from its ``_out``
    (formed first where missing, as :meth:`SlaveBase.__getattr__` forms them), in the order
    asked."""
    __slots__ = ("held", "outputs", "pick_outputs", "order")

    def __init__(self, names: list):
        held = [n for n in names if n not in _OUTPUT_SET]
        outputs = [n for n in names if n in _OUTPUT_SET]
        self.held, self.pick_outputs = _picker(held), _picker(outputs)
        self.outputs = frozenset(outputs)
        asked = held + outputs
        #: where each value asked for is among (held + outputs); None: in that order already
        self.order = (None if asked == list(names) else
                      operator.itemgetter(*[asked.index(n) for n in names]))


#: :class:`_ReadPlan` by tuple of value references (of Real variables; a host reads a few).
_READ_PLANS: dict = {}
_READ_PLANS_KEPT = 256


def _read_plan(vrs) -> Optional[_ReadPlan]:
    """The plan of a getReal of ``vrs``, or None where one is not a Real variable's value
    reference (the checks' path then names it)."""
    try:
        key = tuple(vrs)
        plan = _READ_PLANS.get(key)
    except TypeError:  # an unhashable value reference
        return None
    if plan is None:
        names = [_REAL_NAMES[vr] if type(vr) is int and 0 <= vr < len(_REAL_NAMES) else None
                 for vr in key]
        if None in names or not names:
            return None
        if len(_READ_PLANS) >= _READ_PLANS_KEPT:
            _READ_PLANS.clear()
        plan = _READ_PLANS[key] = _ReadPlan(names)
    return plan


#: The parameter tuple's values among the variables (by name).
_PICK_PARAMETERS = operator.itemgetter(*model.PARAMETER_NAMES)
#: FMI instances (name, resources) that have logged their first initialization.
_INITIALIZED: set = set()
#: The FMU state: the variables, the simulation's fields (under this key) and the slave's own.
_SIMULATION = "simulation"
_STATE_KEYS = frozenset(_START) | _OUTPUT_SET | {_SIMULATION, "_mode", "_t_last", "_dirty"}
_INVALID = "__invalid_fmu_state__"
#: doStep accepts a communication point this close to the end of the previous step: a
#: host's k*h and our (k-1)*h + h differ in the last bits (Reference-FMUs: an epsilon too).
TIME_TOLERANCE = 1e-12


class SlaveBase:
    """The FMI-facing half-car slave, independent of the FMI version.

    The version class sets the class attributes below, calls :meth:`_init_core` from its
    ``__init__`` and decorates its wrapper-facing methods with :func:`entry`.
    """

    #: Log status of a refusal, and of a warning, in the version's enum (``Fmi2Status.error``, ...).
    STATUS_ERROR: Any = None
    STATUS_WARNING: Any = None
    #: What do_step returns: done, diverged (Discard), refused (the most honest status the
    #: wrapper can carry; see the module docstring).
    STEP_OK: Any = True
    STEP_DISCARD: Any = False
    STEP_ERROR: Any = False
    #: FMI function names used in messages (``fmi2`` / ``fmi3``).
    FMI_PREFIX = ""
    #: pythonfmu passes setupExperiment's start time; pythonfmu3 drops it, so the FMI 3.0
    #: slave takes the first doStep's communication point as the start.
    START_TIME_KNOWN = True
    _mode = Mode.INSTANTIATED

    @property
    def time(self) -> float:
        """The current time: the end of the last step (FMI 3.0's independent variable)."""
        return self._sim.time

    @time.setter
    def time(self, value: float) -> None:
        self._sim.time = value

    @property
    def _r(self) -> Optional[tuple]:
        """The simulation's road data (read by tests and tools)."""
        return self._sim.r

    def _inputs(self) -> tuple:
        """The external road's inputs ``(u_f, du_f, u_r, du_r)``."""
        d = self.__dict__
        return d["u_f"], d["du_f"], d["u_r"], d["du_r"]

    def _init_core(self) -> None:
        """The freshly instantiated state (pythonfmu's reset re-creates the object)."""
        self.__dict__.update(_START)
        self._out = dict(_START_OUTPUTS)  # output values (see _publish)
        self._out_time = 0.0
        self._sim = cosim.Simulation()  # the integration state, begun at initialization
        self._dirty = False     # an input changed since the outputs were computed
        self._mode = Mode.INSTANTIATED

    # -- messages ----------------------------------------------------------------------------

    def _fmi_name(self, method: str) -> str:
        """``do_step`` -> ``fmi2DoStep``: the FMI function a wrapper method stands for."""
        if method.endswith("_fmu_state"):  # _get_fmu_state -> fmi2GetFMUstate / fmi3GetFMUState
            state = "FMUstate" if self.FMI_PREFIX == "fmi2" else "FMUState"
            return self.FMI_PREFIX + method[1:4].capitalize() + state
        return self.FMI_PREFIX + "".join(part.capitalize() for part in method.split("_"))

    @entry()
    def _get_log_queue(self):
        """The wrapper fetches the message list once per instance and drains it after calls."""
        return self.log_queue

    def _log_error(self, message: str) -> None:
        self.log(message, self.STATUS_ERROR)

    def _first_initialization(self) -> bool:
        """True once per FMI instance. pythonfmu re-creates the slave object at every
        fmiReset (an optimizer resets once per evaluation), so the instance is remembered by
        its name and resources in the process, not on the object."""
        key = (self.instance_name, str(getattr(self, "resources", "")))
        if key in _INITIALIZED:
            return False
        _INITIALIZED.add(key)
        return True

    def _log_note(self, message: str) -> None:
        """An informational message (pythonfmu forwards it always)."""
        self.log(message)

    # -- variables ---------------------------------------------------------------------------

    def _variable(self, vr: int, integer: bool, settable: bool = False,
                  string: bool = False) -> variables.Variable:
        """The row of value reference ``vr``, refusing a wrong type or setting an output."""
        v = variables.VARIABLES[vr] if 0 <= vr < len(variables.VARIABLES) else None
        if v is None:
            raise Refused(f"no variable has valueReference {vr}")
        if v.integer != integer or v.string != string:
            raise Refused(f"variable {v.name} (valueReference {vr}) is not of type "
                          f"{'String' if string else self._type_name(integer)}")
        if settable and v.kind == "output":
            raise Refused(f"variable {v.name} is an output and cannot be set")
        return v

    def _type_name(self, integer: bool) -> str:
        return "Integer" if integer else "Real"

    def _set_checked(self, v: variables.Variable, value) -> None:
        """Set ``v``: the fixed-parameter rule, then the range check of :mod:`variables`."""
        if v.kind == "parameter" and self._sim.p is not None:
            raise Refused(f"parameter {v.name} is fixed: set it before "
                          f"{self.FMI_PREFIX}ExitInitializationMode (or after {self.FMI_PREFIX}Reset)")
        problem = variables.check_value(v, value)
        if problem is not None:
            raise Refused(problem)
        setattr(self, v.name, variables.convert(v, value))
        if v.kind == "input":
            self._dirty = True

    def _get_values(self, vrs, integer: bool) -> list:
        """Values of ``vrs``: outputs that depend on an input just set are recomputed first."""
        if self._dirty and self._sim.p is not None:
            self._refresh()
        plan = None if integer else _read_plan(vrs)
        if plan is not None:  # the common case, without the checks' calls: Real variables
            d, out = self.__dict__, self._out
            if not plan.outputs <= out.keys():
                missing = plan.outputs - out.keys()
                if not missing.isdisjoint(_METRIC_SET):
                    out.update(zip(model.METRIC_NAMES, self._sim.metric_values()))
                if not missing <= _METRIC_SET:
                    out.update(self._sim.instant_outputs(self._out_time))
            try:
                values = [*map(float, plan.held(d)), *map(float, plan.pick_outputs(out))]
            except KeyError:  # not held where expected: the full path below
                pass
            else:
                return values if plan.order is None else list(plan.order(values))
        cast = int if integer else float
        return [cast(getattr(self, self._variable(vr, integer).name)) for vr in vrs]

    def _set_values(self, vrs, values, integer: bool) -> None:
        if len(vrs) != len(values):
            raise Refused(f"{len(vrs)} value references but {len(values)} values")
        if self._sim.p is None:
            # Real and integer parameters before initialization: an admissible value of the
            # stored type is stored at once; anything else takes the full path, which refuses
            # it with its reason.
            fast = _INTEGER_PARAMETER_RANGES if integer else _REAL_PARAMETER_RANGES
            kind, admissible = (int, _in_integer_range) if integer else (float, in_real_range)
            d = self.__dict__
            for vr, value in zip(vrs, values):
                row = fast.get(vr) if type(vr) is int else None
                if row is not None and type(value) is kind and admissible(value, *row[1]):
                    d[row[0]] = value
                else:
                    self._set_checked(self._variable(vr, integer, settable=True), value)
            return
        for vr, value in zip(vrs, values):
            self._set_checked(self._variable(vr, integer, settable=True), value)

    def _no_variables_of(self, type_name: str, vrs) -> list:
        if len(vrs):
            raise Refused(f"this FMU has no {type_name} variables (valueReference {vrs[0]})")
        return []

    # Both wrappers call these names; neither FMU has Boolean variables.

    @entry()
    def get_boolean(self, vrs):
        return self._no_variables_of("Boolean", vrs)

    @entry()
    def set_boolean(self, vrs, values):
        self._no_variables_of("Boolean", vrs)

    @entry()
    def get_string(self, vrs):
        return [str(getattr(self, self._variable(vr, False, string=True).name)) for vr in vrs]

    @entry(*SETTABLE)
    def set_string(self, vrs, values):
        if len(vrs) != len(values):
            raise Refused(f"{len(vrs)} value references but {len(values)} values")
        for vr, value in zip(vrs, values):
            self._set_checked(self._variable(vr, False, settable=True, string=True), value)

    # -- life cycle (the wrappers' method names are the same in both versions) ----------------

    @entry(Mode.INSTANTIATED)
    def setup_experiment(self, start_time=0.0, stop_time=None, tolerance=None):
        # pythonfmu calls this with the start time; pythonfmu3 never does (it drops it)
        self.time = float(start_time)
        self._sim.t_stop = None if stop_time is None else float(stop_time)

    @entry(Mode.INSTANTIATED)
    def enter_initialization_mode(self):
        self._mode = Mode.INITIALIZATION

    @entry(Mode.INITIALIZATION)
    def exit_initialization_mode(self):
        self._exit_initialization()

    @entry(Mode.STEP, refused="_step_refused")
    def do_step(self, current_time, step_size):
        return self.STEP_OK if self._step(current_time, step_size) is None else self.STEP_DISCARD

    def _step_refused(self):
        return self.STEP_ERROR

    @entry(Mode.STEP, Mode.ERROR, Mode.TERMINATED)
    def terminate(self):
        self._mode = Mode.TERMINATED

    @entry()
    def _get_fmu_state(self):
        return self._state()

    @entry()
    def _set_fmu_state(self, state):
        self._restore(state)


    def _exit_initialization(self) -> None:
        if self._first_initialization():  # which integration path and Python run this instance
            self._log_note(cosim.kernel_note())
        self._begin(self.time)
        self._mode = Mode.STEP

    def _begin(self, t0: float) -> None:
        """Initial sample at ``t0``: the state (at rest on the road, plus the start state),
        metrics and outputs; the parameters are fixed from here on. Refuses a road that cannot
        be used (file, wheel off the file)."""
        d = self.__dict__
        p = tuple(map(float, _PICK_PARAMETERS(d)))
        try:
            self._sim.begin(p, cosim.Settings.of(d), t0, self._inputs())
        except cosim.SetupError as e:
            raise Refused(str(e)) from None
        warning = self._sim.warning()
        if warning:
            self.log(warning, self.STATUS_WARNING)
        self._publish(t0)

    def _step_problem(self, current_time: float, step_size: float) -> str:
        """Why ``doStep(current_time, step_size)`` is refused, or ``""``: the step-acceptance
        rule. A step of finite positive size from the end of the previous step (within
        :data:`TIME_TOLERANCE`), or from any finite point while the start time is unknown."""
        if not 0.0 < step_size < math.inf:
            return (f"{self.FMI_PREFIX}DoStep: communicationStepSize = {step_size!r} must be "
                    f"finite and > 0")
        if not -math.inf < current_time < math.inf:
            return (f"{self.FMI_PREFIX}DoStep: currentCommunicationPoint = {current_time!r} "
                    f"is not finite")
        sim = self._sim
        if (sim.stepped or self.START_TIME_KNOWN) and \
                abs(current_time - sim.time) > TIME_TOLERANCE * max(1.0, abs(sim.time)):
            kind = ("a gap" if current_time > sim.time else
                    "a repeated step" if current_time == self._t_last else "a step back")
            return (f"{self.FMI_PREFIX}DoStep: currentCommunicationPoint = {current_time!r} "
                    f"is not the end of the previous step, t = {sim.time!r} ({kind}; to go "
                    f"back, restore an FMU state first)")
        return ""

    _t_last = math.nan  # start of the last successful step (names a repeated step)

    def _step(self, current_time: float, step_size: float) -> Optional[str]:
        """Advance one communication step. ``None`` on success, else why it diverged
        (the state stays at ``current_time``). Raises :class:`Refused` for bad arguments."""
        problem = self._step_problem(current_time, step_size)
        if problem:
            raise Refused(problem)
        sim = self._sim
        if not self.START_TIME_KNOWN and not sim.stepped and current_time != sim.t_init:
            self._begin(current_time)  # FMI 3.0: pythonfmu3 drops the start time
        current_time = sim.snapped(current_time, TIME_TOLERANCE)
        problem = sim.step(current_time, step_size, self._inputs())
        if problem:
            self._log_error(problem)
            return problem
        self._t_last = current_time
        self._publish(sim.time)
        return None

    # -- outputs -----------------------------------------------------------------------------

    def _publish(self, t: float) -> None:
        """The outputs are those at time ``t`` from now on (in Model Exchange the running
        metrics come from the ride states, :meth:`cosim.Simulation.metric_outputs`). They are formed
        when first read (:meth:`__getattr__`), the instantaneous ones and the running
        metrics apart: an optimizer reads a few metrics once per evaluation, and forming
        every output at initialization and again after the step cost about 10 % of a 3 s
        evaluation. What they are formed from changes only with ``_out``: here (a step, an
        input or a state set) or in :meth:`_restore`, which restores every output."""
        self._out = {}
        self._out_time = t
        self._dirty = False

    def __getattr__(self, name: str):
        # Called only for a missing attribute: the outputs live in _out, never in __dict__.
        d = self.__dict__
        if name in _OUTPUT_SET and "_out" in d:
            out = d["_out"]
            if name not in out:
                if name in _METRIC_SET:
                    out.update(d["_sim"].metric_outputs())
                else:
                    out.update(d["_sim"].instant_outputs(d["_out_time"]))
            return out[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _accept_point(self) -> None:
        """Model Exchange: the current time and states are a point of the solution (a
        completed integrator step, an event): the running extrema take it."""
        self._sim.accept_point(self._inputs())
        self._dirty = True  # the metric outputs are formed again when read

    def _me_start(self) -> None:
        """Before a Model Exchange call changes time or state (:meth:`cosim.Simulation.me_start`)."""
        self._sim.me_start(self._inputs())

    def _set_output(self, name: str, value: float) -> None:
        """Set an output's value directly (FMI 3.0: a state's start value; a restored state)."""
        self._out[name] = value

    def _next_event(self) -> Optional[float]:
        """The time of the model's next time event after the current time, or None."""
        return self._sim.next_event()

    def _refresh(self) -> None:
        """Outputs at the current time after an input changed (the direct feedthrough that
        :func:`model_description.output_dependencies` declares: accelerations and tire
        deflections)."""
        self._sim.refresh(self._inputs())
        self._publish(self.time)

    # -- FMU state ---------------------------------------------------------------------------

    def _state(self) -> dict:
        state = {v.name: getattr(self, v.name) for v in variables.VARIABLES}
        state[_SIMULATION] = self._sim.state()
        state.update(_mode=self._mode.name, _t_last=self._t_last, _dirty=self._dirty)
        return state

    def _restore(self, state) -> None:
        if not isinstance(state, dict) or _INVALID in state or set(state) != _STATE_KEYS \
                or not isinstance(state[_SIMULATION], dict) \
                or set(state[_SIMULATION]) != cosim.STATE_FIELD_NAMES:
            reason = state.get(_INVALID) if isinstance(state, dict) else None
            raise Refused(f"not an FMU state of this FMU{': ' + reason if reason else ''}")
        self._out = {}
        for name, value in state.items():
            if name in _OUTPUT_SET:
                self._set_output(name, value)
            elif name != _SIMULATION:
                setattr(self, name, value)
        self._sim.restore(state[_SIMULATION], self.__dict__)
        self._mode = Mode[state["_mode"]]

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        # Called on the class, where no instance could balance the wrapper's over-release:
        # never raise here; _set_fmu_state (an instance entry) refuses an invalid state.
        try:
            state = json.loads(bytes(data).decode("utf-8"))
            return state if isinstance(state, dict) else {_INVALID: "not a JSON object"}
        except Exception as e:  # noqa: BLE001 - any malformed input
            return {_INVALID: f"{type(e).__name__}: {e}"}
