"""pythonfmu3 slave: the half-car model as an FMI 3.0 Model Exchange + Co-Simulation FMU.

A thin FMI 3.0 layer over :class:`slave.SlaveBase` (entry guard, state machine, checks, FMU
state, shared with the FMI 2.0 FMU): this module maps pythonfmu3's method names, status enum
and output flags, adds the Model Exchange calls, and registers the variables for the
modelDescription, which :mod:`model_description` completes.
Same model core, same variable table (:mod:`variables`, same value references) as the
FMI 2.0 co-simulation FMU (:mod:`HalfCarSeat`); the module is named apart so that both
FMUs can be loaded into one Python interpreter. Inside the FMU the core is the package
``halfcar_core`` (the same copy of ``fmu_src``'s model modules as in the FMI 2.0 FMU: if
both FMUs run in one process they share that module, which is harmless because they
ship identical code).

Co-Simulation: ``doStep`` advances the core's RK4 with internal steps of ``dt`` and
updates the running peaks, exactly as the FMI 2.0 FMU does.

Model Exchange: the continuous states are the ten of the mechanics, ``x_p x_wf x_wr x_v
theta v_p v_wf v_wr v_v v_theta`` (derivatives ``v_*`` and ``a_p a_wf a_wr a_v a_theta``,
:func:`model.derivative`), then the eighteen ride states of :data:`model.RIDE_STATE_NAMES`
(local variables after ``time``, each with a ``der(...)`` variable, :func:`model.ride_rates`):
the ISO 2631-1 Wk filter and the integrals behind the ride measures. So ``a_p_w``,
``a_p_w_rms``, ``a_p_vdv``, ``a_p_rms``, ``DLC_f``/``DLC_r`` and the lift-off and
beyond-travel times are outputs in Model Exchange too, integrated by the host's integrator
(r.m.s. values over time rather than over the internal steps). Maxima and minima (the peaks,
MTVV, the crest factor, the minimum tire forces) are no integrals: in Model Exchange they are
running extrema over the points of the solution the host accepted, the initial sample, every
``fmi3CompletedIntegratorStep`` (``needsCompletedIntegratorStep = true``; the binary passes
the call on, :data:`ACCEPTED_POINT_VR`) and every event (``fmi3UpdateDiscreteStates``). A
host's output points are such points (fmpy and OMSimulator complete a step there); the
trial states of its integrator's stages are not. The bump's kinks (road rate jumps at
``t = T``, ``xi``, ``xi + T``) are announced as time events.

pythonfmu3 does not pass ``fmi3EnterInitializationMode``'s ``startTime`` to Python; the
FMU's binary (``native/fmi3_shim.c``) hands it over as ``fmi3SetTime`` in Initialization
Mode, so the initial sample, the time events and the ride integrals start there in both
interfaces. Without the shim (the slave class driven directly) the start time is 0 until the
first ``fmi3DoStep``, whose communication point then becomes the start.
"""
import math

from pythonfmu3 import (CoSimulation, DefaultExperiment, Enumeration, Fmi3Causality, Fmi3Initial,
                        Fmi3SlaveBase, Fmi3Status, Fmi3Variability, Float64, Int32, String,
                        ModelExchange, Unit)
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.variable_types import EnumerationType

if __package__:  # imported as fmu_src.HalfCarSeat_fmi3 (development)
    from . import model, model_description, pythonfmu_fixes, slave, variables
    from .slave import SETTABLE, Mode, Refused, SlaveBase, entry
else:  # loaded by the FMU's binary from resources/
    from halfcar_core import model, model_description, pythonfmu_fixes, slave, variables
    from halfcar_core.slave import SETTABLE, Mode, Refused, SlaveBase, entry

_CAUSALITY = {"parameter": Fmi3Causality.parameter, "input": Fmi3Causality.input,
              "output": Fmi3Causality.output}
_VARIABILITY = {"parameter": Fmi3Variability.fixed, "input": Fmi3Variability.continuous,
                "output": Fmi3Variability.continuous}

#: The mechanical states (outputs of the table, settable before initialization) and, for
#: each, the variable that is its derivative.
STATES = model.STATE_NAMES
DERIVATIVE_OF = dict(zip(model.STATE_NAMES[5:] + model.ACCELERATION_NAMES, model.STATE_NAMES))
#: Model Exchange's continuous states: the mechanics, then the ride states.
ME_STATES = STATES + model.RIDE_STATE_NAMES
#: What the running metrics' descriptions add in FMI 3.0 (see model.me_metric_values).
ME_NOTE = (" (Model Exchange: over the points the host accepted: the initial sample, every "
           "completed integrator step and event)")
ME_INTEGRAL_NOTE = " (Model Exchange: over time, from the ride states)"
#: Value reference of the independent variable, registered after the table's rows; the ride
#: states and their derivatives follow it, in pairs.
TIME_VR = len(variables.VARIABLES)
RIDE_VR = {row.name: TIME_VR + 1 + 2 * i for i, (row, _) in enumerate(variables.ME_STATES)}
RIDE_DER_VR = {row.name: TIME_VR + 2 + 2 * i for i, (row, _) in enumerate(variables.ME_STATES)}
_RIDE_INDEX = {vr: i for i, vr in enumerate(RIDE_VR.values())}
_RIDE_DER_INDEX = {vr: i for i, vr in enumerate(RIDE_DER_VR.values())}
ACCEPTED_POINT_VR = variables.ACCEPTED_POINT_VR


def description(v) -> str:
    """A variable's description in the FMI 3.0 FMU: the table's, with what Model Exchange gives."""
    if v.name in model.EXTREMUM_NAMES:
        return v.description + ME_NOTE
    if v.name in model.METRIC_NAMES:
        return v.description + ME_INTEGRAL_NOTE
    return v.description

#: fmi3DoStep results. pythonfmu3 reads ``status`` and ``terminateSimulation`` from the
#: object; it never writes eventHandlingNeeded and earlyReturn (nor lastSuccessfulTime on
#: anything but OK), so setting them here documents the intent for a fixed wrapper.
RESULT_OK = Fmi3StepResult(status=Fmi3Status.ok, eventHandlingNeeded=False,
                           terminateSimulation=False, earlyReturn=False)
RESULT_DISCARD = RESULT_OK._replace(status=Fmi3Status.discard)
RESULT_ERROR = RESULT_OK._replace(status=Fmi3Status.error)


class DiscreteStatesResult:
    """fmi3UpdateDiscreteStates' output flags, every one set on every call.

    pythonfmu3 0.3.4's wrapper copies a flag only when the result has an attribute of
    exactly the FMI name, and its own ``Fmi3UpdateDiscreteStatesResult`` misspells two of
    them (``discreteStateNeedsUpdate``, ``nominalsOfContinuousStatesChanged``): a host that
    pre-sets ``discreteStatesNeedUpdate = true`` then iterates forever. This class carries
    the six FMI names only.
    """
    __slots__ = ("discreteStatesNeedUpdate", "terminateSimulation",
                 "nominalContinuousStatesChanged", "valuesOfContinuousStatesChanged",
                 "nextEventTimeDefined", "nextEventTime")

    def __init__(self, nextEventTimeDefined: bool = False, nextEventTime: float = 0.0):
        self.discreteStatesNeedUpdate = False
        self.terminateSimulation = False
        self.nominalContinuousStatesChanged = False
        self.valuesOfContinuousStatesChanged = False
        self.nextEventTimeDefined = nextEventTimeDefined
        self.nextEventTime = nextEventTime


class HalfCarSeat(SlaveBase, Fmi3SlaveBase, ModelExchange, CoSimulation):
    """5-DOF half-car with a cubic seat spring on the paper's road bump or an external road."""

    STATUS_ERROR = Fmi3Status.error
    STATUS_WARNING = Fmi3Status.warning

    STEP_OK, STEP_DISCARD, STEP_ERROR = RESULT_OK, RESULT_DISCARD, RESULT_ERROR
    FMI_PREFIX = "fmi3"
    START_TIME_KNOWN = False  # pythonfmu3 drops fmi3EnterInitializationMode's startTime

    def _log_note(self, message: str) -> None:
        """An informational message, as pythonfmu3 debug: shown when the host turned logging on
        (fmpy prints every message it gets, and would print this once per instance)."""
        self.log(message, debug=True)

    def __init__(self, **kwargs):
        # fmi3Reset re-creates this object (see the end of this method)
        pythonfmu_fixes.init_base(self, Fmi3SlaveBase, kwargs)
        pythonfmu_fixes.release_at_exit(kwargs.get("resources"))
        # Fmi3SlaveBase.__init__ sets these to None on the instance, so they go here.
        self.author = slave.AUTHOR
        self.description = (slave.DESCRIPTION
                            + "; CS: RK4 with internal step dt and running ride-comfort peaks; "
                            "ME: the ten mechanical states and 18 ride states (Wk filter, ride integrals)")
        self.license = slave.LICENSE
        self.version = slave.VERSION
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=model.T_END,
                                                    step_size=slave.DEFAULT_STEP)
        # fmi3Reset re-creates this object, once per evaluation in an optimizer: pythonfmu3's
        # base attributes are set without its uuid, start values are copied in one go, and
        # the pythonfmu3 variable objects are made only for to_xml (every call the wrapper
        # makes on the variables is this class's own).
        self._init_core()

    # -- variables: value reference = row index in variables.VARIABLES, then time ----------

    def _type_name(self, integer):
        return "Int64 (Enumeration)" if integer else "Float64"

    @entry()
    def get_float64(self, vrs):
        if any(vr >= TIME_VR for vr in vrs):
            return [self._me_value(vr) if vr >= TIME_VR else self._get_values([vr], False)[0]
                    for vr in vrs]
        return self._get_values(vrs, False)

    def _me_value(self, vr: int) -> float:
        """``time``, a ride state or its derivative (the variables after the table's rows)."""
        if vr == TIME_VR:
            return self.time
        if vr in _RIDE_INDEX:
            return self._sim.z[_RIDE_INDEX[vr]]
        if vr in _RIDE_DER_INDEX:
            return self._ride_rates()[_RIDE_DER_INDEX[vr]]
        raise Refused(f"no variable has valueReference {vr}")

    def _ride_rates(self) -> tuple:
        """Derivatives of the ride states at the current time and states."""
        return self._sim.ride_rates(self._inputs())

    @entry(*SETTABLE)
    def set_float64(self, vrs, values):
        if len(vrs) != len(values):
            raise Refused(f"{len(vrs)} value references but {len(values)} values")
        for vr, value in zip(vrs, values):
            if vr == ACCEPTED_POINT_VR:
                if self._mode == Mode.STEP:
                    self._enter_me()
                    self._accept_point()
                continue
            if vr == TIME_VR:
                raise Refused("time is the independent variable: use fmi3SetTime")
            if vr in _RIDE_INDEX or vr in _RIDE_DER_INDEX:
                raise Refused(f"valueReference {vr} is a ride state of Model Exchange or its "
                              f"derivative: the ride states start at 0 (in Model Exchange use "
                              f"fmi3SetContinuousStates)")
            v = variables.VARIABLES[vr] if 0 <= vr < len(variables.VARIABLES) else None
            if v is not None and v.name in STATES:
                self._set_start_state(v, value)
            else:
                self._set_checked(self._variable(vr, False, settable=True), value)

    @entry()
    def get_int64(self, vrs):
        self._integers(vrs, True)
        return self._get_values(vrs, True)

    @entry(*SETTABLE)
    def set_int64(self, vrs, values):
        self._integers(vrs, True)
        self._set_values(vrs, values, True)

    # FMI 3.0 types the integers: the road code is an Enumeration (fmi3Get/SetInt64), the
    # other integers (road class, seed, tire contact) are Int32.

    def _integers(self, vrs, enumeration: bool) -> None:
        for vr in vrs:
            v = self._variable(vr, True)
            if (v.enumeration is not None) != enumeration:
                raise Refused(f"variable {v.name} (valueReference {vr}) is not of type "
                              f"{'Int64 (Enumeration)' if enumeration else 'Int32'}")

    @entry()
    def get_int32(self, vrs):
        self._integers(vrs, False)
        return self._get_values(vrs, True)

    @entry(*SETTABLE)
    def set_int32(self, vrs, values):
        self._integers(vrs, False)
        self._set_values(vrs, values, True)

    @entry()
    def get_uint64(self, vrs):
        return self._no_variables_of("UInt64", vrs)

    @entry()
    def set_uint64(self, vrs, values):
        self._no_variables_of("UInt64", vrs)

    def _set_start_state(self, v, value):
        if self._sim.p is not None:
            raise Refused(f"{v.name} is a continuous state: its start value can only be set "
                          f"before fmi3ExitInitializationMode (in Model Exchange use "
                          f"fmi3SetContinuousStates)")
        if not math.isfinite(value):
            raise Refused(f"{v.name} = {value} is not finite")
        self._set_output(v.name, float(value))
        self._sim.y_start = tuple(float(getattr(self, name)) for name in STATES)

    # -- Model Exchange ----------------------------------------------------------------------

    def _enter_me(self):
        self._sim.me = True
        self._dirty = True

    @entry(Mode.INITIALIZATION, Mode.STEP)
    def set_time(self, time):
        if not math.isfinite(time):
            raise Refused(f"fmi3SetTime: time = {time!r} is not finite")
        if self._mode == Mode.STEP:
            self._me_start()
        self.time = float(time)
        # In Initialization Mode this is the start time, which the binary's shim passes on
        # (pythonfmu3 drops fmi3EnterInitializationMode's startTime): CS uses it too.
        if self._mode == Mode.STEP:
            self._enter_me()

    @entry()
    def get_number_of_continuous_states(self):
        return len(ME_STATES)

    @entry()
    def get_number_of_event_indicators(self):
        return 0

    @entry()
    def get_event_indicators(self):
        return []

    @entry()
    def get_nominals_of_continuous_states(self, size):
        return [1.0] * size

    @entry(Mode.STEP)
    def get_continuous_states(self):
        return list(self._sim.y) + list(self._sim.z)

    @entry(Mode.STEP)
    def set_continuous_states(self, values):
        if len(values) != len(ME_STATES):
            raise Refused(f"fmi3SetContinuousStates: {len(values)} values for {len(ME_STATES)} "
                          f"states")
        x = tuple(float(v) for v in values)
        if not all(math.isfinite(v) for v in x):
            raise Refused(f"fmi3SetContinuousStates: a state is not finite: {list(x)}")
        self._me_start()
        self._sim.y, self._sim.z = x[:len(STATES)], x[len(STATES):]
        self._enter_me()

    @entry(Mode.STEP)
    def get_continuous_state_derivatives(self):
        return list(self._sim.derivatives(self._inputs()))

    @entry(Mode.STEP)
    def update_discrete_states(self):
        """No discrete states; the model's next time event (the bump's kinks) is announced.
        The point is one of the solution: the running extrema take it."""
        self._enter_me()
        self._accept_point()
        t = self._next_event()
        if t is not None:
            return DiscreteStatesResult(nextEventTimeDefined=True, nextEventTime=t)
        return DiscreteStatesResult()

    # -- modelDescription ------------------------------------------------------------------

    def _register_all(self):
        """pythonfmu3's units and variable objects, in value-reference order: the table's
        rows, ``time``, then each ride state and its derivative (for the modelDescription)."""
        if self.vars:
            return
        used = {v.unit for v in variables.VARIABLES if not (v.integer or v.string)} | {
            v.unit for pair in variables.ME_STATES for v in pair}
        self.register_units([Unit(name, **(exps or {})) for name, exps in variables.UNITS.items()
                             if name in used])
        index = {}
        for v in variables.VARIABLES:
            index[v.name] = len(self.vars)
            self._register(v, index)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="Simulation time", unit="s",
                                       getter=lambda: self.time, setter=None))
        for i, (state, der) in enumerate(variables.ME_STATES):
            self.register_variable(Float64(
                state.name, causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                initial=Fmi3Initial.exact, start=0.0, description=state.description,
                unit=state.unit, getter=lambda i=i: self._sim.z[i], setter=None))
            self.register_variable(Float64(
                der.name, causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                description=der.description, unit=der.unit, derivative=RIDE_VR[state.name],
                getter=lambda i=i: self._ride_rates()[i], setter=None))
        assert len(self.vars) == RIDE_DER_VR[variables.ME_STATES[-1][0].name] + 1

    def _register(self, v, index):
        kwargs = dict(causality=_CAUSALITY[v.kind], variability=_VARIABILITY[v.kind],
                      description=description(v))
        if v.kind == "output":
            kwargs["getter"] = lambda name=v.name: getattr(self, name)
            if v.name in STATES:  # a continuous state: its start value may be set before init
                kwargs["initial"] = Fmi3Initial.exact
            kwargs["setter"] = None
        else:
            kwargs["getter"] = lambda name=v.name: getattr(self, name)
            kwargs["setter"] = None
        if v.enumeration is not None:
            e = v.enumeration
            etype = EnumerationType(e.name, values=())
            for item in e.items:
                etype.add_value(item.name, item.value, item.description)
            self.register_variable(Enumeration(v.name, declared_type=e.name, **kwargs),
                                   var_type=etype)
            return
        if v.integer:
            var = Int32(v.name, **kwargs)
        elif v.string:
            var = String(v.name, **kwargs)
        else:
            derivative = DERIVATIVE_OF.get(v.name)
            var = Float64(v.name, unit=v.unit,
                          derivative=None if derivative is None else index[derivative], **kwargs)
        self.register_variable(var)

    def to_xml(self, model_options=dict()):
        """pythonfmu3's description, completed (:func:`model_description.complete_fmi3`)."""
        self._register_all()
        return model_description.complete_fmi3(super().to_xml(model_options), TIME_VR)
