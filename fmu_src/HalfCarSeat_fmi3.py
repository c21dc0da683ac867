"""pythonfmu3 slave: the half-car model as an FMI 3.0 Model Exchange + Co-Simulation FMU.

Same model core, same variable table (:mod:`variables`, same value references) as the
FMI 2.0 co-simulation FMU (:mod:`HalfCarSeat`); the module is named apart so that both
FMUs can be loaded into one Python interpreter. Inside the FMU the core is the package
``halfcar_core`` (the same copy of ``fmu_src``'s model modules as in the FMI 2.0 FMU: if
both FMUs run in one process they share that module, which is harmless because they
ship identical code).

Co-Simulation: ``doStep`` advances the core's RK4 with internal steps of ``dt`` and
updates the running peaks, exactly as the FMI 2.0 FMU does.

Model Exchange: the ten states ``x_p x_wf x_wr x_v theta v_p v_wf v_wr v_v v_theta`` are
the continuous states; their derivatives are ``v_*`` and ``a_p a_wf a_wr a_v a_theta``,
computed by :func:`model.derivative`. The host's integrator owns time and state, so the
running peaks (``a_p_max`` ... ``a_p_rms``) are a Co-Simulation convenience: once the
instance is driven through Model Exchange (``fmi3UpdateDiscreteStates``,
``fmi3SetTime`` or ``fmi3SetContinuousStates``) they read NaN; sample ``a_p``/``a_v``
and take the peaks in the host. The bump's kinks (road rate jumps at ``t = T``, ``xi``,
``xi + T``) are announced as time events.

pythonfmu3 does not pass ``fmi3EnterInitializationMode``'s ``startTime`` to Python: the
start time is taken as 0 until the first ``fmi3DoStep`` (CS) or ``fmi3SetTime`` (ME).
"""
import math

from pythonfmu3 import (CoSimulation, DefaultExperiment, Fmi3Causality, Fmi3Initial,
                        Fmi3SlaveBase, Fmi3Status, Fmi3Variability, Float64, Int32,
                        ModelExchange, String, Unit)
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult

if __package__:  # imported as fmu_src.HalfCarSeat_fmi3 (development)
    from . import binary, cosim, model, variables
    from .road import ROAD_BUMP, ROAD_EXTERNAL
else:  # loaded by the FMU's binary from resources/
    from halfcar_core import binary, cosim, model, variables
    from halfcar_core.road import ROAD_BUMP, ROAD_EXTERNAL

_CAUSALITY = {"parameter": Fmi3Causality.parameter, "input": Fmi3Causality.input,
              "output": Fmi3Causality.output}
_VARIABILITY = {"parameter": Fmi3Variability.fixed, "input": Fmi3Variability.continuous,
                "output": Fmi3Variability.continuous}

#: Capability flags, written over pythonfmu3's (whose loop copies the value of
#: canSerializeFMUState into canHandleVariableCommunicationStepSize and
#: needsCompletedIntegratorStep, and which defaults state handling to false).
_COMMON = {
    "needsExecutionTool": "true",  # a Python 3 interpreter (libpython) on the host
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
}
_ME = {**_COMMON,
       "needsCompletedIntegratorStep": "false",  # pythonfmu3's binary never forwards it anyway
       "providesEvaluateDiscreteStates": "false"}
_CS = {**_COMMON,
       "canHandleVariableCommunicationStepSize": "true",
       "maxOutputDerivativeOrder": "0",  # fmi3GetOutputDerivatives is not implemented
       "providesIntermediateUpdate": "false",
       "mightReturnEarlyFromDoStep": "false",
       "canReturnEarlyAfterIntermediateUpdate": "false",
       "hasEventMode": "false",
       "providesEvaluateDiscreteStates": "false"}

#: The continuous states and, for each, the variable that is its derivative.
STATES = model.STATE_NAMES
DERIVATIVE_OF = dict(zip(model.STATE_NAMES[5:] + model.ACCELERATION_NAMES, model.STATE_NAMES))
ME_NOTE = " (Co-Simulation only: NaN once the FMU runs as Model Exchange)"


class HalfCarSeat(Fmi3SlaveBase, ModelExchange, CoSimulation):
    """5-DOF half-car with a cubic seat spring on the paper's road bump or an external road."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        binary.release_at_exit(kwargs.get("resources"))
        # Fmi3SlaveBase.__init__ sets these to None on the instance, so they go here.
        self.author = "halfcar-pso contributors"
        self.description = ("5-DOF half vehicle with a nonlinear (cubic) seat spring, Yildiz 2019; "
                            "CS: RK4 with internal step dt and running ride-comfort peaks; "
                            "ME: the ten states and their derivatives")
        self.license = "MIT"
        self.version = "0.1.0"
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=model.T_END,
                                                    step_size=0.001)
        self.time = 0.0
        self.register_units([Unit(name, **(exps or {})) for name, exps in variables.UNITS.items()
                             if name in {v.unit for v in variables.VARIABLES
                                         if not (v.integer or v.string)}])
        index = {}
        for v in variables.VARIABLES:
            setattr(self, v.name, v.start if v.start is not None else 0.0)
            index[v.name] = len(self.vars)
            self._register(v, index)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       description="Simulation time", unit="s",
                                       getter=lambda: self.time, setter=None))
        self._y = model.ZERO_STATE
        self._m = model.EMPTY_METRICS
        self._a = (0.0,) * 5
        self._p = None
        self._r = None
        self._y_start = model.ZERO_STATE
        self._t_init = 0.0   # time of the initial sample (peaks include it)
        self._me = False     # driven through Model Exchange
        self._dirty = False  # ME: outputs not yet computed for the current time/state/inputs

    # -- registration and checks -------------------------------------------------------------

    def _register(self, v, index):
        kwargs = dict(causality=_CAUSALITY[v.kind], variability=_VARIABILITY[v.kind],
                      description=v.description + (ME_NOTE if v.name in model.METRIC_NAMES else ""))
        if v.kind == "output":
            kwargs["getter"] = lambda name=v.name: self._output(name)
            if v.name in STATES:  # a continuous state: its start value may be set before init
                kwargs["initial"] = Fmi3Initial.exact
                kwargs["setter"] = lambda value, var=v: self._set_start_state(var, value)
            else:
                kwargs["setter"] = None
        else:
            kwargs["getter"] = lambda name=v.name: getattr(self, name)
            kwargs["setter"] = lambda value, var=v: self._set_checked(var, value)
        if v.integer:
            var = Int32(v.name, **kwargs)
        elif v.string:
            var = String(v.name, **kwargs)
        else:
            derivative = DERIVATIVE_OF.get(v.name)
            var = Float64(v.name, unit=v.unit,
                          derivative=None if derivative is None else index[derivative], **kwargs)
        self.register_variable(var)

    def _fail(self, message):
        """Refuse the current FMI call: pythonfmu3 turns the exception into fmi3Fatal; the
        log carries the reason. Its wrapper over-releases on that path, as pythonfmu's does."""
        self.log(message, Fmi3Status.error)
        binary.balance_fatal_release(self)
        raise ValueError(message)

    def _set_checked(self, v, value):
        if v.kind == "parameter" and self._p is not None:
            self._fail(f"parameter {v.name} is fixed: set it before fmi3ExitInitializationMode "
                       f"(or after fmi3Reset)")
        problem = variables.check_value(v, value)
        if problem is not None and problem.fatal:
            self._fail(problem.message)
        if problem is not None:
            self.log(problem.message, Fmi3Status.warning)
        setattr(self, v.name, variables.convert(v, value))
        self._dirty = True

    def _set_start_state(self, v, value):
        if self._p is not None:
            self._fail(f"{v.name} is a continuous state: its start value can only be set "
                       f"before fmi3ExitInitializationMode (in Model Exchange use "
                       f"fmi3SetContinuousStates)")
        if not math.isfinite(value):
            self._fail(f"{v.name} = {value} is not finite")
        setattr(self, v.name, float(value))

    # -- FMI life cycle ----------------------------------------------------------------------

    def exit_initialization_mode(self):
        self._p = tuple(float(getattr(self, name)) for name in model.PARAMETER_NAMES)
        self._y_start = tuple(float(getattr(self, name)) for name in STATES)
        self._begin(self.time)

    def _begin(self, t0):
        """Initial sample at ``t0``: state (at rest on the road plus the start state),
        metrics and outputs."""
        self._t_init = t0
        try:
            cosim.begin(self, t0, self._y_start)
        except cosim.SetupError as e:
            self._fail(str(e))
        self._publish(t0)

    def do_step(self, current_time, step_size):
        if self._m is not None and current_time != self._t_init and self._m[8] == 1.0:
            self._begin(current_time)  # first step: pythonfmu3 drops fmi3EnterInitializationMode's startTime
        problem = cosim.step(self, current_time, step_size)
        if problem:
            self.log(problem, Fmi3Status.error)
            return False
        self.time = current_time + step_size
        self._publish(self.time)
        return True

    def _publish(self, t):
        """Set the output attributes at time ``t`` (no running metrics in Model Exchange)."""
        self.__dict__.update(cosim.outputs(self, t, metrics=not self._me))
        self._dirty = False

    def _output(self, name):
        if self._dirty and self._p is not None:
            self._refresh()
        return getattr(self, name)

    # -- Model Exchange ----------------------------------------------------------------------

    def _road_now(self):
        """Road ``(u_f, du_f, u_r, du_r)`` at the current time (ME: inputs used as they are)."""
        if self.road == ROAD_EXTERNAL:
            self._r = (self.time, self.u_f, self.du_f, self.u_r, self.du_r)
        return cosim.road_now(self, self.time)

    def _refresh(self):
        u = self._road_now()
        self._a = tuple(model.accelerations(self._y, self._p, u[0], u[1], u[2], u[3]))
        self._publish(self.time)

    def _enter_me(self):
        if not self._me:
            self._me = True
        self._dirty = True

    def set_time(self, time):
        self.time = float(time)
        self._enter_me()

    def get_number_of_continuous_states(self):
        return len(STATES)

    def get_continuous_states(self):
        return list(self._y)

    def set_continuous_states(self, values):
        self._y = tuple(float(v) for v in values)
        self._enter_me()

    def get_continuous_state_derivatives(self):
        return list(model.derivative(self._y, self._p, self._road_now()))

    def update_discrete_states(self):
        """No discrete states; the next kink of the bump is announced as a time event."""
        self._enter_me()
        result = Fmi3UpdateDiscreteStatesResult()
        if self.road == ROAD_BUMP and self._r is not None:
            T, xi = self._r[2], self._r[3]
            later = [t for t in (0.0, T, xi, xi + T) if t > self.time * (1 + 1e-12) + 1e-12]
            if later:
                result.nextEventTimeDefined = True
                result.nextEventTime = min(later)
        return result

    # -- FMU state (canGetAndSetFMUState, canSerializeFMUState) ------------------------------

    def _get_fmu_state(self):
        state = {v.name: getattr(self, v.name) for v in variables.VARIABLES}
        state.update(_y=list(self._y), _m=list(self._m), _a=list(self._a),
                     _p=None if self._p is None else list(self._p),
                     _r=None if self._r is None else list(self._r),
                     time=self.time, _t_init=self._t_init, _me=self._me, _dirty=self._dirty,
                     _y_start=list(self._y_start))
        return state

    def _set_fmu_state(self, state):
        for name, value in state.items():
            if name in ("_y", "_m", "_a", "_p", "_r", "_y_start"):
                value = None if value is None else tuple(value)
            setattr(self, name, value)

    # -- modelDescription ------------------------------------------------------------------

    def to_xml(self, model_options=dict()):
        """pythonfmu3's description, completed: capability flags, min/max of the variables."""
        root = super().to_xml(model_options)
        me, cs = root.find("ModelExchange"), root.find("CoSimulation")
        me.attrib.update(_ME)
        cs.attrib.update(_CS)
        for unit in root.iter("Unit"):  # no BaseUnit for a unit without integer exponents
            if variables.UNITS.get(unit.get("name"), {}) is None:
                for base in unit.findall("BaseUnit"):
                    unit.remove(base)
        rows = {v.name: v for v in variables.VARIABLES}
        for sv in root.find("ModelVariables"):
            v = rows.get(sv.get("name"))
            if v is None:
                continue
            if v.min is not None:
                sv.set("min", _fmt(v.min, v.integer))
            if v.max is not None:
                sv.set("max", _fmt(v.max, v.integer))
        return root


def _fmt(value, integer):
    return str(int(value)) if integer else f"{value:.16g}"
