"""The simulation one FMU instance runs: :class:`Simulation`, the state both slaves hold.

Like the Reference-FMUs' ``ModelInstance`` with ``model.h``: :meth:`Simulation.begin` takes
the initial sample, :meth:`~Simulation.step` advances one communication step, the outputs,
the Model Exchange derivatives and the next time event are asked of it, and its fields
(:meth:`~Simulation.state`) are the FMU state besides the variables. It knows no FMI: the
slaves (FMI 2.0 and FMI 3.0) translate between FMI and it. What it reads of the FMU's
parameters besides the parameter tuple is :class:`Settings`, taken at :meth:`begin` (the
parameters are fixed from then on); the external road's inputs are handed to each call
that needs them.

Profile roads (``road`` 2 and 3) need a table: it is built from the road parameters by
:meth:`Simulation.table`, memoized per process (see there), so the state stays small and
serializable and a campaign on one road generates or reads it once per worker.
"""
from __future__ import annotations

import array
import dataclasses
import functools
import math
import operator
import os
import sys
from dataclasses import dataclass
from typing import NamedTuple, Optional

from . import iso8608, kernel, model
from .road import (ROAD_BUMP, ROAD_DISTANCE_MAX, ROAD_EXTERNAL, ROAD_FILE, ROAD_ISO8608,
                   RoadFileError, bump_kinks, read_road_file)


#: The roads read from a table along the distance driven.
_PROFILE_ROADS = (ROAD_ISO8608, ROAD_FILE)


class SetupError(ValueError):
    """The road parameters cannot be used (bad file, wheel off the file); a one-line reason."""


# fmi2Reset re-creates the slave object (pythonfmu), so a table kept on the slave would be
# rebuilt for every evaluation of a campaign: these memos live in the process instead. They
# are pure functions of their (immutable) arguments, the tables are never written, and a
# road file is keyed by its modification time and size, so an edited file is read again.
@functools.lru_cache(maxsize=16)  # 2 MB each: every class of a study, a few seeds
def _iso8608_table(road_class: int, seed: int) -> array.array:
    return iso8608.table(road_class, seed)


@functools.lru_cache(maxsize=4)
def _file_table(path: str, mtime_ns: int, size: int) -> tuple[array.array, float, float, float]:
    """``(tab, mean spacing, first distance, last distance)`` of a road file."""
    f = read_road_file(path)
    tab = array.array("d", [v for pair in zip(f.distance, f.height) for v in pair])
    first, last = f.distance[0], f.distance[-1]
    return tab, (last - first) / (len(f.distance) - 1), first, last


def _file(path: str) -> tuple[array.array, float, float, float]:
    """:func:`_file_table` of the road file ``path``; :class:`SetupError` if unusable."""
    try:
        if not path:
            read_road_file(path)  # raises the "road_file is empty" error
        try:
            st = os.stat(path)
        except OSError as e:
            raise RoadFileError(f"road_file {path!r}: cannot be read ({e.strerror or e})") from None
        return _file_table(os.path.abspath(path), st.st_mtime_ns, st.st_size)
    except RoadFileError as e:
        raise SetupError(str(e)) from None


class Settings(NamedTuple):
    """The parameters the simulation reads besides the parameter tuple (its road and its
    internal step), by their FMU variable names."""
    road: int
    V: float
    h: float
    wavelength: float
    road_class: int
    road_seed: int
    road_x0: float
    road_file: str
    dt: float

    @classmethod
    def of(cls, values) -> "Settings":
        """The settings among ``values`` (a mapping of variable names to values)."""
        return cls._make(_PICK_SETTINGS(values))


_PICK_SETTINGS = operator.itemgetter(*Settings._fields)
#: A bump higher than this (m) is almost surely a height in mm (the paper's is 0.05 m).
BUMP_HEIGHT_WARN = 1.0
_NO_ACCELERATIONS = (0.0,) * len(model.ACCELERATION_NAMES)


@dataclass
class Simulation:
    """The integration state of one FMU instance. Every field but :attr:`settings` is part
    of the FMU state (:meth:`state`, :meth:`restore`)."""
    #: the parameter tuple, fixed at :meth:`begin`; None before
    p: Optional[tuple] = None
    #: road data (:mod:`model`'s ``r``)
    r: Optional[tuple] = None
    y: tuple = model.ZERO_STATE
    #: the state's start values (FMI 3.0 may set them before initialization)
    y_start: tuple = model.ZERO_STATE
    m: tuple = model.EMPTY_METRICS
    #: accelerations at :attr:`time`
    a: tuple = _NO_ACCELERATIONS
    #: Model Exchange's ride states and running extrema (None before its first point)
    z: tuple = model.ZERO_RIDE
    x: Optional[tuple] = None
    #: current time: the end of the last step
    time: float = 0.0
    #: time of the initial sample (peaks include it)
    t_init: float = 0.0
    #: stop time, when the host announced one (a road file's length)
    t_stop: Optional[float] = None
    #: a step has succeeded since initialization
    stepped: bool = False
    #: driven through Model Exchange (FMI 3.0)
    me: bool = False
    settings: Optional[Settings] = dataclasses.field(default=None, metadata={"state": False})

    # -- FMU state ---------------------------------------------------------------------------

    def state(self) -> dict:
        """The fields as JSON-ready values (tuples as lists), by name."""
        return {f.name: list(v) if isinstance(v, tuple) else v
                for f, v in ((f, getattr(self, f.name)) for f in _STATE_FIELDS)}

    def restore(self, state: dict, values) -> None:
        """The fields from :meth:`state`'s ``state``; the settings from the variables
        ``values`` (a mapping) if the simulation had begun."""
        for f in _STATE_FIELDS:
            value = state[f.name]
            setattr(self, f.name, tuple(value) if f.name in _TUPLES and value is not None
                    else value)
        self.settings = Settings.of(values) if self.p is not None else None

    # -- the road ----------------------------------------------------------------------------

    def table(self) -> array.array:
        """The table of the road (empty for the bump and the external road)."""
        s = self.settings
        if s.road == ROAD_ISO8608:
            return _iso8608_table(int(s.road_class), int(s.road_seed))
        if s.road == ROAD_FILE:
            return _file(s.road_file)[0]
        return model.NO_TABLE

    def _road_data(self, t: float, inputs: tuple) -> tuple:
        """Road data ``r`` at communication point ``t``: the bump, the inputs
        ``(u_f, du_f, u_r, du_r)`` held as lines, or a profile road's ``(x0, V, wheelbase,
        1/dx, n)``."""
        s = self.settings
        if s.road == ROAD_BUMP:
            return model.bump_road(self.p, V=s.V, h=s.h, wavelength=s.wavelength)
        if s.road == ROAD_EXTERNAL:
            return (t,) + tuple(inputs)
        wheelbase = self.p[model.P.L_f] + self.p[model.P.L_r]
        if s.road == ROAD_ISO8608:
            return (float(s.road_x0), float(s.V), wheelbase, 1.0 / iso8608.DX,
                    float(iso8608.GRID))
        tab, dx, _, _ = _file(s.road_file)
        return (float(s.road_x0), float(s.V), wheelbase, 1.0 / dx, float(len(tab) // 2))

    def road_now(self, t: float) -> tuple:
        """Road ``(u_f, du_f, u_r, du_r)`` at ``t`` from the road data."""
        return model.road_sample(self.settings.road, self.r, self.table(), t)

    def hold_inputs(self, inputs: tuple) -> tuple:
        """The road at the current time, the external road's ``inputs`` taken as they are."""
        if self.settings.road == ROAD_EXTERNAL:
            self.r = (self.time,) + tuple(inputs)
        return self.road_now(self.time)

    def _check_distance(self, t: float) -> str:
        """``""`` if the front wheel's distance along a profile road at ``t`` is within
        :data:`ROAD_DISTANCE_MAX` (where a double still resolves the road), else the reason."""
        s = self.settings
        if s.road not in _PROFILE_ROADS:
            return ""
        x0, V = float(s.road_x0), float(s.V)
        x = x0 + V * t
        if abs(x) <= ROAD_DISTANCE_MAX:
            return ""
        return (f"road = {int(s.road)}: the front wheel is at {x:g} m at t = {t:g} s "
                f"(road_x0 = {x0:g} m, V = {V:g} m/s); a profile road is resolved only within "
                f"+-{ROAD_DISTANCE_MAX:g} m (a double's spacing at {x:g} m is "
                f"{math.ulp(x):g} m)")

    def _check_file_range(self, t_from: float, t_to: float) -> str:
        """``""`` if both wheels stay on the road file over ``[t_from, t_to]``, else why."""
        path = self.settings.road_file
        _, _, first, last = _file(path)
        x0, V, wheelbase, _, _ = self.r
        if x0 + V * t_from - wheelbase < first:
            return (f"road_x0 = {x0:g} m puts the rear wheel at {x0 + V * t_from - wheelbase:g} m, "
                    f"before the start of road_file {path!r} ({first:g} m); road_x0 must "
                    f"be at least {first + wheelbase - V * t_from:g} m (the wheelbase behind it)")
        if x0 + V * t_to > last:
            return (f"road_file {path!r} ends at {last:g} m: the front wheel reaches "
                    f"{x0 + V * t_to:g} m at t = {t_to:g} s (road_x0 = {x0:g} m, V = {V:g} m/s); "
                    f"the run needs a longer file")
        return ""

    # -- life cycle --------------------------------------------------------------------------

    def begin(self, p: tuple, settings: Settings, t0: float, inputs: tuple) -> None:
        """Initial sample at ``t0``: road data, state, metrics, accelerations.

        The vehicle starts at rest on the road (:func:`model.rest_state` over the road heights
        at ``t0``; zero for the paper's bump) plus :attr:`y_start`. Raises :class:`SetupError`
        if the road cannot be used (also if a road file is too short for a known
        :attr:`t_stop`).
        """
        self.p, self.settings = p, settings
        self.time = self.t_init = t0
        self.z = model.ZERO_RIDE
        t_stop = self.t_stop
        if settings.road in _PROFILE_ROADS:  # (elsewhere _check_distance has nothing to say)
            problem = self._check_distance(t0) or (
                "" if t_stop is None else self._check_distance(t_stop))
            if problem:
                raise SetupError(problem)
        kernel.refresh()  # the compiled kernel, once another process has finished compiling it
        self.r = self._road_data(t0, inputs)
        tab = model.NO_TABLE if settings.road == ROAD_BUMP else self.table()
        if settings.road == ROAD_FILE:
            problem = self._check_file_range(t0, t0 if t_stop is None else t_stop)
            if problem:
                raise SetupError(problem)
        u = model.road_sample(settings.road, self.r, tab, t0)
        rest = model.rest_state(p, u[0], u[2])
        self.y = tuple(map(operator.add, self.y_start, rest))
        self.m, self.a = kernel.start_exact(p, settings.road, self.r, tab, t0, self.y)
        self.x = None  # Model Exchange takes the initial sample at its first call

    def warning(self) -> str:
        """``""``, or (in one line) why the run's road is almost surely not what was meant: an
        ISO 8608 road (periodic, :data:`iso8608.PERIOD`) that the front wheel drives past one
        period; a bump higher than :data:`BUMP_HEIGHT_WARN` (a height in mm); a ``road_file``
        that the road source does not read; a road file flat over the part the run drives."""
        s, t0, t_stop = self.settings, self.t_init, self.t_stop
        if s.road == ROAD_BUMP and not s.road_file and abs(float(s.h)) <= BUMP_HEIGHT_WARN:
            return ""  # the common case: none of the cases below
        found = []
        if s.road == ROAD_ISO8608 and t_stop is not None:
            distance = abs(float(s.V)) * (t_stop - t0)
            if distance > iso8608.PERIOD:
                found.append(
                    f"road = 2: the ISO 8608 profile repeats every {iso8608.PERIOD:g} m and this "
                    f"run drives {distance:g} m (V = {float(s.V):g} m/s for {t_stop - t0:g} s): "
                    f"its second period adds no new road; another road_seed gives another profile")
        if s.road == ROAD_BUMP and abs(float(s.h)) > BUMP_HEIGHT_WARN:
            found.append(f"h = {float(s.h):g} m: a bump higher than {BUMP_HEIGHT_WARN:g} m "
                         f"(h is in m: the paper's bump is 0.05 m)")
        if s.road_file and s.road != ROAD_FILE:
            found.append(f"road_file = {s.road_file!r} is not read: road = {int(s.road)}, "
                         f"not 3 (file)")
        if s.road == ROAD_FILE and t_stop is not None:
            found.append(self._flat_file(t0, t_stop))
        return "; ".join(f for f in found if f)

    def _flat_file(self, t0: float, t_stop: float) -> str:
        """``""``, or that the wheels drive only over a flat part of the road file (its events,
        where the height changes, lie elsewhere)."""
        path = self.settings.road_file
        tab = _file(path)[0]
        x0, V, wheelbase, _, _ = self.r
        lo, hi = x0 + V * t0 - wheelbase, x0 + V * t_stop   # the rear wheel's start, the front's end
        n = len(tab) // 2
        d, z = tab[0::2], tab[1::2]
        changes = [i for i in range(n - 1) if z[i + 1] != z[i]]
        if not changes:
            return ""  # a flat file is flat wherever it is driven: nothing was missed
        if any(d[i] < hi and d[i + 1] > lo for i in changes):
            return ""
        first, last = d[changes[0]], d[changes[-1] + 1]
        return (f"road_file {path!r}: the wheels drive over {lo:g} to {hi:g} m of it, "
                f"where it is flat; its height changes only between {first:g} and {last:g} m "
                f"(road_x0 = {x0:g} m, V = {V:g} m/s, {t_stop - t0:g} s)")

    def snapped(self, t: float, tolerance: float) -> float:
        """The communication point ``t`` as the FMU takes it: the point of its own time grid
        (``t_init + k dt``, the internal steps of one long doStep) or, on the bump, the kink
        (``T``, ``xi``, ``xi + T``) that lies within ``tolerance * max(1, |t|)`` of ``t``;
        else ``t`` itself.

        A host that accumulates time (``t += h``, as OMSimulator does) hands over points a
        few hundred ulps off its grid (0.49999999999998 for 0.5 after 500 steps of 1 ms); an
        RK4 step from there straddles the bump's kink and moves the peaks by 1e-6. Snapped,
        the run is the one a host that counts its steps (``t = k h``, as fmpy does) gives,
        bit for bit."""
        t0, dt = self.t_init, float(self.settings.dt)
        if t == t0 and 0.0 < dt < math.inf:  # the start (an optimizer's one doStep): k = 0
            return t0 + 0.0
        limit = tolerance * max(1.0, abs(t))
        grid = t0 + round((t - t0) / dt) * dt
        if abs(t - grid) <= limit:
            return grid
        if self.settings.road == ROAD_BUMP and self.r is not None:
            for kink in bump_kinks(self.r)[1:]:
                if abs(t - kink) <= limit:
                    return kink
        return t

    def next_event(self) -> Optional[float]:
        """The time of the next time event after :attr:`time`: on the bump its next kink
        (:func:`road.bump_kinks`), where the road's rates jump; else None."""
        if self.settings is None or self.settings.road != ROAD_BUMP or self.r is None:
            return None
        t = self.time
        later = [k for k in bump_kinks(self.r) if k > t * (1 + 1e-12) + 1e-12]
        return min(later) if later else None

    def step(self, current_time: float, step_size: float, inputs: tuple) -> str:
        """Advance over one communication step with internal steps of at most ``dt``.

        Returns ``""`` on success; otherwise the reason, and the state stays at
        ``current_time`` (a diverged state is never published).
        """
        s = self.settings
        n = max(1, math.ceil(step_size / s.dt - 1e-9))
        if s.road in _PROFILE_ROADS:  # (elsewhere _check_distance has nothing to say)
            problem = self._check_distance(current_time + step_size)
            if problem:
                return problem
        if s.road == ROAD_EXTERNAL:
            self.r = self._road_data(current_time, inputs)
        elif s.road == ROAD_FILE:
            problem = self._check_file_range(current_time, current_time + step_size)
            if problem:
                return problem
        road, h = s.road, step_size / n
        bump = road == ROAD_BUMP  # (no table, nothing besides r its values depend on)
        tab = model.NO_TABLE if bump else self.table()
        if road != ROAD_EXTERNAL and SAMPLED_MIN_STEPS <= n <= SAMPLED_MAX_STEPS:
            samples = _sampled_road(() if bump else self._road_key(), road, self.r, tab,
                                    current_time, h, n)
            y, m, a, ok = kernel.integrate_exact(self.y, self.m, self.p, samples, h, n)
        else:
            y, m, a, ok = kernel.advance(self.y, self.m, self.p, road, self.r, tab,
                                         current_time, h, n)
        if not ok:
            return (f"simulation diverged in [{current_time:g}, {current_time + step_size:g}] s: "
                    f"the state became non-finite (dt = {s.dt:g} s too large for the "
                    f"stiffness, or non-physical parameters); outputs keep t = {current_time:g} s")
        self.y, self.m, self.a = _flushed(y, m, a)
        self.time = current_time + step_size
        self.stepped = True
        return ""

    def _road_key(self) -> tuple:
        """What, besides the road data ``r``, the road's values depend on: its table's source."""
        s = self.settings
        if s.road == ROAD_ISO8608:
            return (int(s.road_class), int(s.road_seed))
        if s.road == ROAD_FILE:
            st = os.stat(s.road_file)  # _file has succeeded for this path at begin()
            return (os.path.abspath(s.road_file), st.st_mtime_ns, st.st_size)
        return ()

    # -- outputs and Model Exchange ----------------------------------------------------------

    def instant_outputs(self, t: float) -> dict[str, float]:
        """State, accelerations, deflections and tire forces at time ``t``."""
        y, p = self.y, self.p
        u = self.road_now(t)
        out = dict(zip(model.STATE_NAMES, y))
        out.update(zip(model.ACCELERATION_NAMES, self.a))
        out.update(zip(model.DEFLECTION_NAMES, model.deflections(y, p, u[0], u[2])))
        out.update(zip(model.TIRE_FORCE_NAMES, model.tire_forces(y, p, u)))
        return out

    def metric_outputs(self) -> dict[str, float]:
        """The running metrics by name (:meth:`metric_values`)."""
        return dict(zip(model.METRIC_NAMES, self.metric_values()))

    def metric_values(self) -> tuple:
        """The values of :data:`model.METRIC_NAMES`: co-simulation's (from :attr:`m`), or in
        Model Exchange those from the ride states over the time since the initial sample and
        the running extrema over the accepted points (:func:`model.me_record`)."""
        if self.me:
            return model.me_metric_values(self.z, self.p, self.time - self.t_init,
                                          self.x or model.EMPTY_ME_EXTREMA)
        # Without the ride measures the metrics are a square root and copies: fewer
        # operations than the compiled kernel's dispatch of the two tuples costs (1.5 µs).
        values = (model.metric_values if self.p[model.P.ride_measures] == 0.0
                  else kernel.metric_values)
        return values(self.m, self.p)

    def refresh(self, inputs: tuple) -> None:
        """The accelerations at the current time after an input changed."""
        u = self.hold_inputs(inputs)
        self.a = tuple(model.accelerations(self.y, self.p, u[0], u[1], u[2], u[3]))

    def me_start(self, inputs: tuple) -> None:
        """Before a Model Exchange call changes time or state: the initial sample (time,
        state and zero ride states of initialization) is the extrema's first point. Taken
        here, not at :meth:`begin`, so that a co-simulation evaluation does not pay for it."""
        if self.x is None and self.p is not None:
            self.x = model.me_record(model.EMPTY_ME_EXTREMA, self.y, self.z, self.p,
                                     self.hold_inputs(inputs))

    def accept_point(self, inputs: tuple) -> None:
        """Model Exchange: the current time and states are a point of the solution (a
        completed integrator step, an event): the running extrema take it. Co-simulation's
        peaks come from its internal steps."""
        self.me_start(inputs)
        self.x = model.me_record(self.x, self.y, self.z, self.p, self.hold_inputs(inputs))

    def derivatives(self, inputs: tuple) -> tuple:
        """Model Exchange: the derivatives of the mechanical states, then of the ride states."""
        u = self.hold_inputs(inputs)
        k = model.derivative(self.y, self.p, u)
        return k + model.ride_rates(self.z, self.y, self.p, u, k[model.Y.v_p])

    def ride_rates(self, inputs: tuple) -> tuple:
        """Derivatives of the ride states at the current time and states."""
        if self.p is None:
            return model.ZERO_RIDE
        return self.derivatives(inputs)[len(model.STATE_NAMES):]


_STATE_FIELDS = tuple(f for f in dataclasses.fields(Simulation) if f.metadata.get("state", True))
#: The fields that hold tuples (stored as lists; None where the type allows it).
_TUPLES = frozenset(f.name for f in _STATE_FIELDS if "tuple" in str(f.type))
#: The names of :meth:`Simulation.state`'s entries.
STATE_FIELD_NAMES = frozenset(f.name for f in _STATE_FIELDS)


def kernel_note() -> str:
    """One line for the FMU's log: which integration path runs now, on which Python, with
    the numpy it loaded (numba runs against it: it must be the build environment's)."""
    numpy = sys.modules.get("numpy")
    where = (f"; numpy {numpy.__version__} from {os.path.dirname(os.path.dirname(numpy.__file__))}"
             if numpy is not None and getattr(numpy, "__file__", None) else "")
    return f"kernel: {kernel.INFO}; Python {sys.version.split()[0]} ({sys.base_prefix}){where}"


#: Decaying values below this are set to zero at the end of a doStep: a vehicle left at rest
#: decays into subnormal numbers (after about 1300 s on the bump), on which every
#: floating-point operation is about 100 times slower. 1e-280 m is no physics.
TINY = 1e-280
#: The decaying entries of the metrics: the Wk filter states and the running mean square.
_DECAYING = tuple(range(model.FILTER.start, model.FILTER.stop)) + (model.M.ms_a_p_w,)
_PICK_DECAYING = operator.itemgetter(*_DECAYING)
_ZERO = frozenset((0.0,))


def _flushed(y, m, a) -> tuple:
    """``(y, m, a)`` as tuples, with the state, the accelerations and the decaying metrics
    below :data:`TINY` in magnitude set to zero."""
    y, m, a = tuple(y), tuple(m), tuple(a)
    decaying = _PICK_DECAYING(m)
    # their smallest nonzero magnitude (all zero: ride_measures = 0), in C
    if any(decaying) and min(set(map(abs, decaying)) - _ZERO, default=math.inf) < TINY:
        m = tuple(0.0 if i in _DECAYING and -TINY < v < TINY else v for i, v in enumerate(m))
    if min(map(abs, y)) >= TINY and min(map(abs, a)) >= TINY:  # the common case
        return y, m, a
    return _flush(y), m, _flush(a)


def _flush(values) -> tuple:
    """``values`` as a tuple, those below :data:`TINY` in magnitude set to zero (-0.0 too);
    the common case, none of them, decided by one pass in C."""
    values = tuple(values)
    if min(map(abs, values)) >= TINY:
        return values
    return tuple(0.0 if -TINY < v < TINY else v for v in values)


#: doSteps of this many internal steps take the road from a table of its values at the RK4
#: stage times (:func:`model.road_samples`) kept per process for each road, start time,
#: step and length: an optimizer's evaluations are one such doStep each, so the bump's sines
#: or the profile's cubic lookups are evaluated once per process. Other doSteps sample their
#: road afresh (:func:`model.advance`: a short table would not be reused); the upper bound
#: keeps a table at 4 MB (65 s at dt = 1 ms).
SAMPLED_MIN_STEPS, SAMPLED_MAX_STEPS = 64, 2 ** 16
_SAMPLED: dict = {}
#: Bytes of sampled roads kept per process, least recently used dropped first: a robust
#: study cycles through every (road, speed) of its scenarios (12 of 10 s: 7.7 MB), and a
#: table dropped there would be made again at every evaluation.
_SAMPLED_BYTES = 64 * 2 ** 20


def _sampled_road(key, road, r, tab, t0: float, h: float, n: int) -> array.array:
    """The road at ``t0`` and at the midpoint and end of ``n`` steps of ``h`` (memoized per
    process like the road tables; never written after it is filled)."""
    full = (road, r, key, t0, h, n)
    out = _SAMPLED.pop(full, None)
    if out is None:
        out = model.sample_table(n)
        kernel.road_samples(out, road, r, tab, t0, h, 0, n)
        kept = sum(len(a) for a in _SAMPLED.values()) * 8
        while _SAMPLED and kept + 8 * len(out) > _SAMPLED_BYTES:
            kept -= 8 * len(_SAMPLED.pop(next(iter(_SAMPLED))))  # the least recently used
    _SAMPLED[full] = out  # (re)inserted last: the most recently used
    return out


def road_table(slave) -> array.array:
    """The road table of a slave's simulation (for tests and tools)."""
    return slave._sim.table()


def road_now(slave, t: float) -> tuple:
    """The road ``(u_f, du_f, u_r, du_r)`` of a slave's simulation at ``t`` (for tests and tools)."""
    return slave._sim.road_now(t)
