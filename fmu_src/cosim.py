"""The co-simulation step both slaves (FMI 2.0 and FMI 3.0) share.

A slave keeps its parameters and inputs as attributes named as in :mod:`variables`, and
its integration state in ``_p`` (parameter tuple), ``_r`` (road data), ``_y`` (state),
``_a`` (accelerations) and ``_m`` (metrics). These functions advance that state and
compute the output attributes; the slaves only translate between FMI and them.
"""
from __future__ import annotations

import math
import sys

from . import kernel, model
from .road import ROAD_BUMP, ROAD_EXTERNAL


def road_data(slave, t: float) -> tuple:
    """Road data ``r`` at communication point ``t``: the bump, or the inputs held as lines."""
    if slave.road == ROAD_BUMP:
        return model.bump_road(slave._p, V=slave.V, h=slave.h, wavelength=slave.wavelength)
    return (t, slave.u_f, slave.du_f, slave.u_r, slave.du_r)


def kernel_note() -> str:
    """One line for the FMU's log: which integration path runs, on which Python."""
    return f"kernel: {kernel.INFO}; Python {sys.version.split()[0]} ({sys.base_prefix})"


def step(slave, current_time: float, step_size: float) -> str:
    """Advance ``slave`` over one communication step with internal steps of at most ``dt``.

    Returns ``""`` on success; otherwise the reason, and the slave keeps its state at
    ``current_time`` (a diverged state is never published).
    """
    n = max(1, math.ceil(step_size / slave.dt - 1e-9))
    if slave.road == ROAD_EXTERNAL:
        slave._r = road_data(slave, current_time)
    y, m, a, ok = kernel.advance(slave._y, slave._m, slave._p, slave.road, slave._r,
                                 current_time, step_size / n, n)
    if not ok:
        return (f"simulation diverged in [{current_time:g}, {current_time + step_size:g}] s: "
                f"the state became non-finite (dt = {slave.dt:g} s too large for the "
                f"stiffness, or non-physical parameters); outputs keep t = {current_time:g} s")
    slave._y, slave._m, slave._a = tuple(y), tuple(m), tuple(a)
    return ""


def outputs(slave, t: float, metrics: bool = True) -> dict[str, float]:
    """Output values at time ``t``: state, accelerations, deflections, running metrics."""
    y = slave._y
    u_f, _, u_r, _ = model.road_at(slave.road, slave._r, t)
    out = dict(zip(model.STATE_NAMES, y))
    out.update(zip(model.ACCELERATION_NAMES, slave._a))
    out.update(zip(model.DEFLECTION_NAMES, model.deflections(y, slave._p, u_f, u_r)))
    if metrics:
        out.update(model.metrics_dict(slave._m))
    else:
        out.update((name, math.nan) for name in model.METRIC_NAMES)
    return out
