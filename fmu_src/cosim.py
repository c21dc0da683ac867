"""The co-simulation step both slaves (FMI 2.0 and FMI 3.0) share.

A slave keeps its parameters and inputs as attributes named as in :mod:`variables`, and
its integration state in ``_p`` (parameter tuple), ``_r`` (road data), ``_y`` (state),
``_a`` (accelerations) and ``_m`` (metrics). These functions advance that state and
compute the output attributes; the slaves only translate between FMI and them.

Profile roads (``road`` 2 and 3) need a table: it is built from the road parameters by
:func:`road_table`, memoized per process (see there), so the slave state stays small and
serializable and a campaign on one road generates or reads it once per worker.
"""
from __future__ import annotations

import array
import functools
import math
import os
import sys

from . import iso8608, kernel, model
from .road import (ROAD_BUMP, ROAD_DISTANCE_MAX, ROAD_EXTERNAL, ROAD_FILE, ROAD_ISO8608,
                   RoadFileError, bump_kinks, read_road_file)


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


def _file(slave) -> tuple[array.array, float, float, float]:
    """:func:`_file_table` of the slave's ``road_file``; :class:`SetupError` if unusable."""
    path = slave.road_file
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


def road_table(slave) -> array.array:
    """The table of the slave's road (empty for the bump and the external road)."""
    if slave.road == ROAD_ISO8608:
        return _iso8608_table(int(slave.road_class), int(slave.road_seed))
    if slave.road == ROAD_FILE:
        return _file(slave)[0]
    return model.NO_TABLE


def road_data(slave, t: float) -> tuple:
    """Road data ``r`` at communication point ``t``: the bump, the inputs held as lines, or
    a profile road's ``(x0, V, wheelbase, 1/dx, n)``."""
    if slave.road == ROAD_BUMP:
        return model.bump_road(slave._p, V=slave.V, h=slave.h, wavelength=slave.wavelength)
    if slave.road == ROAD_EXTERNAL:
        return (t, slave.u_f, slave.du_f, slave.u_r, slave.du_r)
    wheelbase = slave._p[model.P.L_f] + slave._p[model.P.L_r]
    if slave.road == ROAD_ISO8608:
        return (float(slave.road_x0), float(slave.V), wheelbase, 1.0 / iso8608.DX,
                float(iso8608.GRID))
    tab, dx, _, _ = _file(slave)
    return (float(slave.road_x0), float(slave.V), wheelbase, 1.0 / dx, float(len(tab) // 2))


def _check_distance(slave, t: float) -> str:
    """``""`` if the front wheel's distance along a profile road at ``t`` is within
    :data:`ROAD_DISTANCE_MAX` (where a double still resolves the road), else the reason."""
    if slave.road not in (ROAD_ISO8608, ROAD_FILE):
        return ""
    x0, V = float(slave.road_x0), float(slave.V)
    x = x0 + V * t
    if abs(x) <= ROAD_DISTANCE_MAX:
        return ""
    return (f"road = {int(slave.road)}: the front wheel is at {x:g} m at t = {t:g} s "
            f"(road_x0 = {x0:g} m, V = {V:g} m/s); a profile road is resolved only within "
            f"+-{ROAD_DISTANCE_MAX:g} m (a double's spacing at {x:g} m is "
            f"{math.ulp(x):g} m)")


def _check_file_range(slave, t_from: float, t_to: float) -> str:
    """``""`` if both wheels stay on the road file over ``[t_from, t_to]``, else the reason."""
    _, _, first, last = _file(slave)
    x0, V, wheelbase, _, _ = slave._r
    if x0 + V * t_from - wheelbase < first:
        return (f"road_x0 = {x0:g} m puts the rear wheel at {x0 + V * t_from - wheelbase:g} m, "
                f"before the start of road_file {slave.road_file!r} ({first:g} m); road_x0 must "
                f"be at least {first + wheelbase - V * t_from:g} m (the wheelbase behind it)")
    if x0 + V * t_to > last:
        return (f"road_file {slave.road_file!r} ends at {last:g} m: the front wheel reaches "
                f"{x0 + V * t_to:g} m at t = {t_to:g} s (road_x0 = {x0:g} m, V = {V:g} m/s); "
                f"the run needs a longer file")
    return ""


def begin(slave, t0: float, y_start: tuple = model.ZERO_STATE,
          t_stop: float | None = None) -> None:
    """Initial sample at ``t0``: road data, state, metrics, accelerations.

    The vehicle starts at rest on the road (:func:`model.rest_state` over the road heights
    at ``t0``; zero for the paper's bump) plus ``y_start``. Raises :class:`SetupError` if
    the road cannot be used (also if a road file is too short for a known ``t_stop``).
    """
    problem = _check_distance(slave, t0) or (
        "" if t_stop is None else _check_distance(slave, t_stop))
    if problem:
        raise SetupError(problem)
    kernel.refresh()  # the compiled kernel, once another process has finished compiling it
    slave._r = road_data(slave, t0)
    tab = road_table(slave)
    if slave.road == ROAD_FILE:
        problem = _check_file_range(slave, t0, t0 if t_stop is None else t_stop)
        if problem:
            raise SetupError(problem)
    u = model.road_sample(slave.road, slave._r, tab, t0)
    rest = model.rest_state(slave._p, u[0], u[2])
    slave._y = tuple(a + b for a, b in zip(y_start, rest))
    slave._m, slave._a = kernel.start(slave._p, slave.road, slave._r, tab, t0, slave._y)


#: A bump higher than this (m) is almost surely a height in mm (the paper's is 0.05 m).
BUMP_HEIGHT_WARN = 1.0


def road_warning(slave, t0: float, t_stop: float | None) -> str:
    """``""``, or (in one line) why the run's road is almost surely not what was meant: an ISO
    8608 road (periodic, :data:`iso8608.PERIOD`) that the front wheel drives past one
    period; a bump higher than :data:`BUMP_HEIGHT_WARN` (a height in mm); a ``road_file``
    that the road source does not read; a road file flat over the part the run drives."""
    found = []
    if slave.road == ROAD_ISO8608 and t_stop is not None:
        distance = abs(float(slave.V)) * (t_stop - t0)
        if distance > iso8608.PERIOD:
            found.append(
                f"road = 2: the ISO 8608 profile repeats every {iso8608.PERIOD:g} m and this "
                f"run drives {distance:g} m (V = {float(slave.V):g} m/s for {t_stop - t0:g} s): "
                f"its second period adds no new road; another road_seed gives another profile")
    if slave.road == ROAD_BUMP and abs(float(slave.h)) > BUMP_HEIGHT_WARN:
        found.append(f"h = {float(slave.h):g} m: a bump higher than {BUMP_HEIGHT_WARN:g} m "
                     f"(h is in m: the paper's bump is 0.05 m)")
    if slave.road_file and slave.road != ROAD_FILE:
        found.append(f"road_file = {slave.road_file!r} is not read: road = {int(slave.road)}, "
                     f"not 3 (file)")
    if slave.road == ROAD_FILE and t_stop is not None:
        found.append(_flat_file(slave, t0, t_stop))
    return "; ".join(f for f in found if f)


def _flat_file(slave, t0: float, t_stop: float) -> str:
    """``""``, or that the wheels drive only over a flat part of the road file (its events,
    where the height changes, lie elsewhere)."""
    tab = _file(slave)[0]
    x0, V, wheelbase, _, _ = slave._r
    lo, hi = x0 + V * t0 - wheelbase, x0 + V * t_stop   # the rear wheel's start, the front's end
    n = len(tab) // 2
    d, z = tab[0::2], tab[1::2]
    changes = [i for i in range(n - 1) if z[i + 1] != z[i]]
    if not changes:
        return ""  # a flat file is flat wherever it is driven: nothing was missed
    if any(d[i] < hi and d[i + 1] > lo for i in changes):
        return ""
    first, last = d[changes[0]], d[changes[-1] + 1]
    return (f"road_file {slave.road_file!r}: the wheels drive over {lo:g} to {hi:g} m of it, "
            f"where it is flat; its height changes only between {first:g} and {last:g} m "
            f"(road_x0 = {x0:g} m, V = {V:g} m/s, {t_stop - t0:g} s)")


def kernel_note() -> str:
    """One line for the FMU's log: which integration path runs now, on which Python, with
    the numpy it loaded (numba runs against it: it must be the build environment's)."""
    numpy = sys.modules.get("numpy")
    where = (f"; numpy {numpy.__version__} from {os.path.dirname(os.path.dirname(numpy.__file__))}"
             if numpy is not None and getattr(numpy, "__file__", None) else "")
    return f"kernel: {kernel.INFO}; Python {sys.version.split()[0]} ({sys.base_prefix}){where}"


def snapped(slave, t: float, tolerance: float) -> float:
    """The communication point ``t`` as the FMU takes it: the point of its own time grid
    (``t_init + k dt``, the internal steps of one long doStep) or, on the bump, the kink
    (``T``, ``xi``, ``xi + T``) that lies within ``tolerance * max(1, |t|)`` of ``t``;
    else ``t`` itself.

    A host that accumulates time (``t += h``, as OMSimulator does) hands over points a
    few hundred ulps off its grid (0.49999999999998 for 0.5 after 500 steps of 1 ms); an
    RK4 step from there straddles the bump's kink and moves the peaks by 1e-6. Snapped,
    the run is the one a host that counts its steps (``t = k h``, as fmpy does) gives,
    bit for bit."""
    limit = tolerance * max(1.0, abs(t))
    t0, dt = slave._t_init, float(slave.dt)
    grid = t0 + round((t - t0) / dt) * dt
    if abs(t - grid) <= limit:
        return grid
    if slave.road == ROAD_BUMP and slave._r is not None:
        for kink in bump_kinks(slave._r)[1:]:
            if abs(t - kink) <= limit:
                return kink
    return t


def next_event(slave) -> float | None:
    """The time of the next time event after the slave's current time: on the bump its next
    kink (:func:`road.bump_kinks`), where the road's rates jump; else None."""
    if slave.road != ROAD_BUMP or slave._r is None:
        return None
    t = slave.time
    later = [k for k in bump_kinks(slave._r) if k > t * (1 + 1e-12) + 1e-12]
    return min(later) if later else None


def step(slave, current_time: float, step_size: float) -> str:
    """Advance ``slave`` over one communication step with internal steps of at most ``dt``.

    Returns ``""`` on success; otherwise the reason, and the slave keeps its state at
    ``current_time`` (a diverged state is never published).
    """
    n = max(1, math.ceil(step_size / slave.dt - 1e-9))
    problem = _check_distance(slave, current_time + step_size)
    if problem:
        return problem
    if slave.road == ROAD_EXTERNAL:
        slave._r = road_data(slave, current_time)
    elif slave.road == ROAD_FILE:
        problem = _check_file_range(slave, current_time, current_time + step_size)
        if problem:
            return problem
    road, tab, h = slave.road, road_table(slave), step_size / n
    if road != ROAD_EXTERNAL and SAMPLED_MIN_STEPS <= n <= SAMPLED_MAX_STEPS:
        samples = _sampled_road(_road_key(slave), road, slave._r, tab, current_time, h, n)
        y, m, a, ok = kernel.integrate(slave._y, slave._m, slave._p, samples, h, n)
    else:
        y, m, a, ok = kernel.advance(slave._y, slave._m, slave._p, road, slave._r, tab,
                                     current_time, h, n)
    if not ok:
        return (f"simulation diverged in [{current_time:g}, {current_time + step_size:g}] s: "
                f"the state became non-finite (dt = {slave.dt:g} s too large for the "
                f"stiffness, or non-physical parameters); outputs keep t = {current_time:g} s")
    slave._y, slave._m, slave._a = _flushed(y, m, a)
    return ""


#: Decaying values below this are set to zero at the end of a doStep: a vehicle left at rest
#: decays into subnormal numbers (after about 1300 s on the bump), on which every
#: floating-point operation is about 100 times slower. 1e-280 m is no physics.
TINY = 1e-280
#: The decaying entries of the metrics: the Wk filter states and the running mean square.
_DECAYING = tuple(range(model.FILTER.start, model.FILTER.stop)) + (model.M.ms_a_p_w,)


def _flushed(y, m, a) -> tuple:
    """``(y, m, a)`` as tuples, with the state, the accelerations and the decaying metrics
    below :data:`TINY` in magnitude set to zero."""
    y = tuple(0.0 if -TINY < v < TINY else v for v in y)
    a = tuple(0.0 if -TINY < v < TINY else v for v in a)
    m = tuple(m)
    if any(-TINY < m[i] < TINY and m[i] != 0.0 for i in _DECAYING):
        m = tuple(0.0 if i in _DECAYING and -TINY < v < TINY else v for i, v in enumerate(m))
    return y, m, a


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


def _road_key(slave) -> tuple:
    """What, besides the road data ``r``, the road's values depend on: its table's source."""
    if slave.road == ROAD_ISO8608:
        return (int(slave.road_class), int(slave.road_seed))
    if slave.road == ROAD_FILE:
        path = slave.road_file
        st = os.stat(path)  # _file has succeeded for this path at begin()
        return (os.path.abspath(path), st.st_mtime_ns, st.st_size)
    return ()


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


def road_now(slave, t: float) -> tuple:
    """Road ``(u_f, du_f, u_r, du_r)`` at ``t`` for the slave's road data."""
    return model.road_sample(slave.road, slave._r, road_table(slave), t)


def instant_outputs(slave, t: float) -> dict[str, float]:
    """State, accelerations, deflections and tire forces at time ``t``."""
    y = slave._y
    u = road_now(slave, t)
    out = dict(zip(model.STATE_NAMES, y))
    out.update(zip(model.ACCELERATION_NAMES, slave._a))
    out.update(zip(model.DEFLECTION_NAMES, model.deflections(y, slave._p, u[0], u[2])))
    out.update(zip(model.TIRE_FORCE_NAMES, model.tire_forces(y, slave._p, u)))
    return out


def metric_outputs(slave, me: bool = False) -> dict[str, float]:
    """The running metrics: co-simulation's (from ``_m``), or with ``me`` Model Exchange's,
    from the ride states ``_z`` over the time since the initial sample and the running
    extrema ``_x`` over the accepted points (:func:`model.me_record`)."""
    if me:
        return dict(zip(model.METRIC_NAMES,
                        model.me_metric_values(slave._z, slave._p, slave.time - slave._t_init,
                                               slave._x or model.EMPTY_ME_EXTREMA)))
    return dict(zip(model.METRIC_NAMES, kernel.metric_values(slave._m, slave._p)))
