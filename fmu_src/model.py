"""The 5-DOF half-car with a cubic seat spring: the one place for its equations.

Paper eqs. 2-6 as written in MODEL.md (deviations from static equilibrium, no gravity),
integrated with classical fixed-step RK4. Everything here is plain float code over
tuples, with no knowledge of FMI: the FMU slave, the tests and the compiled kernel
(:mod:`fmu_src.kernel`) all run this source.

Conventions
-----------
Every tuple the core passes is laid out by a table of names, and the code reads it by
name through a slot tuple derived from that table once (:func:`slots`): ``p[P.k_sf]``,
``y[Y.theta]``, ``m[M.a_p_max]``, groups as slices (``m[PEAKS]``). numba reads a module-level
tuple as a constant, so ``p[P.k_sf]`` compiles to a fixed offset, as a literal index would.

State ``y`` (:data:`STATE_NAMES`, slots :data:`Y`). Parameters ``p`` (:data:`PARAMETER_NAMES`,
slots :data:`P`: Table 1, the design, then gravity ``g``, ``tire_contact`` (0 bilateral,
1 unilateral), ``susp_travel`` and ``ride_measures`` (0: the co-simulation kernel skips the
ISO 2631-1 and road-holding measures, which then read 0, :data:`RIDE_MEASURE_NAMES`)).
Road ``(road, r, tab)``: ``road`` is :data:`~fmu_src.road.ROAD_BUMP` with
``r = (h, omega, T, xi, 0)``, :data:`~fmu_src.road.ROAD_EXTERNAL` with
``r = (t0, u_f0, du_f, u_r0, du_r)``, or a profile road (ISO 8608, file) with
``r = (x0, V, wheelbase, 1/dx, n)`` and its table ``tab`` (see :mod:`fmu_src.road`; an empty
array for the first two). The integrator (:func:`integrate`) reads the road only from its
samples at the RK4 stage times (:func:`road_samples`), whatever the road.
Metrics ``m`` (:data:`METRIC_SLOT_NAMES`, slots :data:`M`), updated at every internal step:
the paper's peaks and the ``a_p**2`` sum and sample count (:data:`PEAKS`), the eight
ISO 2631-1 Wk filter states (:data:`FILTER`, :mod:`fmu_src.iso2631`), its six running
measures (:data:`COMFORT`), and eight road-holding and working-space accumulators
(:data:`HOLDING`).

Gravity enters only through the static tire loads (:func:`static_loads`): the equations
stay deviations from static equilibrium, as in the paper. With ``tire_contact = 1`` the
dynamic tire force is bounded below by minus the static load, so the total never pulls.
"""
from __future__ import annotations

import array
import collections
import math
from dataclasses import dataclass

from . import iso2631
from ._jit import inlined, jitable
from .road import ROAD_BUMP, ROAD_EXTERNAL, bump, bump_constants, linear, profile

STATE_NAMES = ("x_p", "x_wf", "x_wr", "x_v", "theta", "v_p", "v_wf", "v_wr", "v_v", "v_theta")
ACCELERATION_NAMES = ("a_p", "a_wf", "a_wr", "a_v", "a_theta")

#: Order of the parameter tuple ``p``: Table 1, then the design vector of eq. 13.
PARAMETER_NAMES = (
    "m_wf", "m_wr", "m_v", "m_p", "I_v", "k_wf", "k_wr", "c_wf", "c_wr", "L_f", "L_r", "L_p",
    "k_sf", "k_sr", "k_p", "k_pn", "c_sf", "c_sr", "c_p",
    "g", "tire_contact", "susp_travel", "ride_measures",
)
#: The design vector of paper eq. 13.
DESIGN_NAMES = ("k_sf", "k_sr", "k_p", "k_pn", "c_sf", "c_sr", "c_p")

#: Instantaneous deflections, in the order :func:`deflections` returns them.
DEFLECTION_NAMES = ("tire_defl_f", "tire_defl_r", "susp_defl_f", "susp_defl_r", "seat_defl")

#: Running metrics, the values :func:`metric_values` forms from the metric tuple ``m``.
METRIC_NAMES = (
    "a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax", "tire_defl_r_absmax",
    "susp_defl_f_absmax", "susp_defl_r_absmax", "a_p_rms",
    # ISO 2631-1 (MODEL.md (ride) 3): the Wk-weighted seat acceleration and its measures
    "a_p_w", "a_p_w_rms", "a_p_vdv", "a_p_mtvv", "a_p_w_crest",
    # road holding and working space (MODEL.md (ride) 4)
    "DLC_f", "DLC_r", "F_tire_f_min", "F_tire_r_min", "lift_off_time_f", "lift_off_time_r",
    "susp_over_time_f", "susp_over_time_r",
)
#: The ISO 2631-1 and road-holding measures: co-simulation with ``ride_measures = 0`` skips
#: them, and they read 0 there (the parameter ``ride_measures`` says they are not computed).
RIDE_MEASURE_NAMES = METRIC_NAMES[METRIC_NAMES.index("a_p_w"):]
#: Instantaneous dynamic tire forces (compression positive), as :func:`tire_forces` returns.
TIRE_FORCE_NAMES = ("F_tire_f", "F_tire_r")
#: The Wk filter's states (modal coordinates, :mod:`fmu_src.iso2631`).
FILTER_NAMES = ("wk_1", "wk_2", "wk_3", "wk_4", "wk_5", "wk_6", "wk_7", "wk_8")

#: Slots of the metric tuple ``m``, in four groups: the paper's peaks with the a_p r.m.s.
#: accumulators (:func:`record`), the Wk filter states, the ISO 2631-1 measures
#: (:func:`iso2631.record`), road holding (:func:`record_holding`: sums of F_t^2, minimum total
#: tire forces, lift-off time, time beyond the travel, front and rear).
PEAK_SLOT_NAMES = METRIC_NAMES[:METRIC_NAMES.index("a_p_rms")] + ("sum_a_p2", "n_samples")
COMFORT_SLOT_NAMES = ("sum_a_p_w2", "n_a_p_w", "int_a_p_w4", "ms_a_p_w", "ms_a_p_w_max",
                      "a_p_w_absmax")
HOLDING_SLOT_NAMES = ("sum_F_tire_f2", "sum_F_tire_r2", "F_tire_f_min", "F_tire_r_min",
                      "lift_off_time_f", "lift_off_time_r", "susp_over_time_f", "susp_over_time_r")
METRIC_SLOT_NAMES = PEAK_SLOT_NAMES + FILTER_NAMES + COMFORT_SLOT_NAMES + HOLDING_SLOT_NAMES


def slots(name: str, names: tuple[str, ...]):
    """A named tuple of the positions of ``names`` (``slots("P", ("a", "b")).b == 1``)."""
    return collections.namedtuple(name, names)(*range(len(names)))


def _span(first: str, last: str, of) -> slice:
    """The slice of slots ``first`` to ``last`` (inclusive) of slot tuple ``of``."""
    return slice(getattr(of, first), getattr(of, last) + 1)


P = slots("ParameterSlots", PARAMETER_NAMES)
Y = slots("StateSlots", STATE_NAMES)
A = slots("AccelerationSlots", ACCELERATION_NAMES)
M = slots("MetricSlots", METRIC_SLOT_NAMES)
#: The groups of ``m``.
PEAKS = _span(PEAK_SLOT_NAMES[0], PEAK_SLOT_NAMES[-1], M)
FILTER = _span(FILTER_NAMES[0], FILTER_NAMES[-1], M)
COMFORT = _span(COMFORT_SLOT_NAMES[0], COMFORT_SLOT_NAMES[-1], M)
HOLDING = _span(HOLDING_SLOT_NAMES[0], HOLDING_SLOT_NAMES[-1], M)
#: The displacements and the velocities of ``y``; in a derivative of ``y`` (:func:`rates`)
#: the slots of the velocities hold the accelerations.
POSITIONS = _span("x_p", "theta", Y)
VELOCITIES = _span("v_p", "v_theta", Y)
#: Runs of ``p`` that the per-step functions read at once (a slice and an unpacking cost the
#: pure-Python path less than a slot lookup per value).
_TIRES = _span("k_wf", "c_wr", P)
_LENGTHS = _span("L_f", "L_p", P)
_CONTACT = _span("tire_contact", "susp_travel", P)
assert PARAMETER_NAMES[_TIRES] == ("k_wf", "k_wr", "c_wf", "c_wr")
assert PARAMETER_NAMES[_LENGTHS] == ("L_f", "L_r", "L_p")
assert PARAMETER_NAMES[_CONTACT] == ("tire_contact", "susp_travel")

#: Paper Table 1 (SI units) with the un-optimized design as the design values.
TABLE1 = {
    "m_wf": 60.0, "m_wr": 50.0, "m_v": 700.0, "m_p": 95.0, "I_v": 1400.0,
    "k_wf": 190e3, "k_wr": 190e3, "c_wf": 10.0, "c_wr": 10.0,
    "L_f": 1.2, "L_r": 1.7, "L_p": 0.4,
}
UNOPTIMIZED = {"k_sf": 35e3, "k_sr": 35e3, "k_p": 55e3, "k_pn": 5.5e6,
               "c_sf": 750.0, "c_sr": 750.0, "c_p": 750.0}
#: The paper's road (eqs. 7-8) and the default integration settings.
ROAD = {"V": 22.2, "h": 0.05, "wavelength": 11.1}
#: Beyond the paper (MODEL.md (ride) 4): gravity, the paper's bilateral tire, and an available
#: suspension travel (not in the paper; 0.1 m, a usual rattle space for a passenger car).
RIDE = {"g": 9.81, "tire_contact": 0, "susp_travel": 0.1, "ride_measures": 1}
DT = 1e-3
T_END = 3.0


@jitable
def derivative(y, p, u):
    """Time derivative of the state ``y`` under road ``u = (u_f, du_f, u_r, du_r)``:
    the velocities, then the accelerations ``a_p, a_wf, a_wr, a_v, a_theta`` (eqs. 1-6)."""
    return rates(y, prepare(p), u)


@jitable
def prepare(p):
    """The parameters as :func:`rates` takes them: ``p`` (:data:`PARAMETER_NAMES`) with the
    masses and the inertia replaced by their reciprocals, and the lower bounds of the dynamic
    tire forces (``-inf``: the paper's bilateral tire; minus the static load: unilateral)
    in place of the rest (``g, tire_contact, susp_travel, ride_measures``).

    Formed once per :func:`integrate` call: inside the RK4 loop the stage derivatives are a
    chain of dependent operations, where a division costs 3-4 multiplications' latency and
    a branch calling :func:`static_loads` kept LLVM from inlining the derivative (measured:
    0.21 -> 0.145 ms per 3 s of the bare RK4). The results differ from dividing by the
    masses in the last bit only."""
    lo_f, lo_r = -math.inf, -math.inf
    if p[P.tire_contact] != 0.0:  # unilateral: the total tire force F_static + F_t cannot pull
        F_sf, F_sr = static_loads(p)
        lo_f, lo_r = -F_sf, -F_sr
    return (1.0 / p[P.m_wf], 1.0 / p[P.m_wr], 1.0 / p[P.m_v], 1.0 / p[P.m_p], 1.0 / p[P.I_v],
            p[P.k_wf], p[P.k_wr], p[P.c_wf], p[P.c_wr], p[P.L_f], p[P.L_r], p[P.L_p],
            p[P.k_sf], p[P.k_sr], p[P.k_p], p[P.k_pn], p[P.c_sf], p[P.c_sr], p[P.c_p], lo_f, lo_r)


@jitable
def tire_spring_dampers(k_wf, c_wf, k_wr, c_wr, u, x_wf, v_wf, x_wr, v_wr):
    """Dynamic forces of the tires' springs and dampers (compression positive), before the
    unilateral tire's bound: ``k_w (u - x_w) + c_w (du - v_w)``, front and rear, on road
    ``u = (u_f, du_f, u_r, du_r)``."""
    u_f, du_f, u_r, du_r = u
    return k_wf * (u_f - x_wf) + c_wf * (du_f - v_wf), k_wr * (u_r - x_wr) + c_wr * (du_r - v_wr)


@jitable
def rates(y, q, u):
    """:func:`derivative` with the parameters :func:`prepare` forms (paper eqs. 1-6)."""
    x_p, x_wf, x_wr, x_v, theta, v_p, v_wf, v_wr, v_v, v_theta = y
    (r_wf, r_wr, r_v, r_p, r_I, k_wf, k_wr, c_wf, c_wr, L_f, L_r, L_p,
     k_sf, k_sr, k_p, k_pn, c_sf, c_sr, c_p, lo_f, lo_r) = q
    # The spring arguments are summed in the paper's order (eqs. 2-6), which rounds
    # differently from the deflection outputs' (deflections): both are kept as they are.
    d = x_v - x_p - L_p * theta                      # seat spring deflection
    dd = v_v - v_p - L_p * v_theta
    F_p = k_p * d + k_pn * d * d * d + c_p * dd      # cubic seat spring (eq. 1) and damper
    F_f = k_sf * (x_wf - x_v + L_f * theta) + c_sf * (v_wf - v_v + L_f * v_theta)
    F_r = k_sr * (x_wr - x_v - L_r * theta) + c_sr * (v_wr - v_v - L_r * v_theta)
    F_tf, F_tr = tire_spring_dampers(k_wf, c_wf, k_wr, c_wr, u, x_wf, v_wf, x_wr, v_wr)
    if F_tf < lo_f:  # never with the bilateral tire (lo = -inf); no call, no parameter test
        F_tf = lo_f
    if F_tr < lo_r:
        F_tr = lo_r
    return (v_p, v_wf, v_wr, v_v, v_theta,
            F_p * r_p,                                                      # a_p
            (F_tf - F_f) * r_wf,                                            # a_wf
            (F_tr - F_r) * r_wr,                                            # a_wr
            (-F_p + F_f + F_r) * r_v,                                       # a_v
            (-F_f * L_f + F_p * L_p + F_r * L_r) * r_I)                     # a_theta


@jitable
def static_loads(p):
    """Static tire loads ``(F_f, F_r)`` from gravity ``g`` (MODEL.md (ride) 4; the seat is ``L_p``
    ahead of the centre of gravity)."""
    m_wf, m_wr, m_v, m_p = p[P.m_wf], p[P.m_wr], p[P.m_v], p[P.m_p]
    L_f, L_r, L_p, g = p[P.L_f], p[P.L_r], p[P.L_p], p[P.g]
    L = L_f + L_r
    return (g * (m_wf + (m_v * L_r + m_p * (L_r + L_p)) / L),
            g * (m_wr + (m_v * L_f + m_p * (L_f - L_p)) / L))


@jitable
def raw_tire_forces(y, p, u):
    """The spring-damper forces of both tires (:func:`tire_spring_dampers`) of state ``y`` on
    road ``u``."""
    _, x_wf, x_wr, _, _, _, v_wf, v_wr, _, _ = y
    k_wf, k_wr, c_wf, c_wr = p[_TIRES]
    return tire_spring_dampers(k_wf, c_wf, k_wr, c_wr, u, x_wf, v_wf, x_wr, v_wr)


@jitable
def tire_forces(y, p, u):
    """Dynamic tire forces ``(F_tf, F_tr)`` (compression positive) the model applies: the
    spring-damper force, bounded below by minus the static load if ``tire_contact = 1``."""
    F_tf, F_tr = raw_tire_forces(y, p, u)
    if p[P.tire_contact] != 0.0:
        F_sf, F_sr = static_loads(p)
        if F_tf < -F_sf:
            F_tf = -F_sf
        if F_tr < -F_sr:
            F_tr = -F_sr
    return F_tf, F_tr


@jitable
def accelerations(y, p, u_f, du_f, u_r, du_r):
    """Accelerations ``(a_p, a_wf, a_wr, a_v, a_theta)`` of state ``y`` under road ``u``."""
    return derivative(y, p, (u_f, du_f, u_r, du_r))[VELOCITIES]


@jitable
def deflections(y, p, u_f, u_r):
    """Tire, suspension (``x_w - (x_v -+ L theta)``) and seat deflections of state ``y``
    over road heights ``u_f, u_r``, in :data:`DEFLECTION_NAMES`' order (the suspension's
    do not depend on the road)."""
    x_p, x_wf, x_wr, x_v, theta = y[POSITIONS]
    L_f, L_r, L_p = p[_LENGTHS]
    return (x_wf - u_f,                                   # tire_defl_f
            x_wr - u_r,                                   # tire_defl_r
            x_wf - (x_v - L_f * theta),                   # susp_defl_f
            x_wr - (x_v + L_r * theta),                   # susp_defl_r
            x_v - L_p * theta - x_p)                      # seat_defl


@jitable
def road_at(road, r, t):
    """Road ``(u_f, du_f, u_r, du_r)`` at time ``t`` for the bump or the external road."""
    if road == ROAD_BUMP:
        h, omega, T, xi, _ = r
        return bump(t, h, omega, T, xi)
    t0, u_f0, du_f, u_r0, du_r = r
    return linear(t, t0, u_f0, du_f, u_r0, du_r)


@jitable
def road_sample(road, r, tab, t):
    """Road ``(u_f, du_f, u_r, du_r)`` at time ``t`` for any road code (profiles read ``tab``)."""
    if road == ROAD_BUMP or road == ROAD_EXTERNAL:
        return road_at(road, r, t)
    return profile(road, r, tab, t)


@jitable
def record(m, y, a, p, u_f, u_r):
    """Peaks ``m`` (:data:`PEAK_SLOT_NAMES`) updated with one sample: state ``y``,
    accelerations ``a``, road heights."""
    a_p_max, a_p_absmax, a_v_absmax, tf, tr, sf, sr, sumsq, count = m
    a_p, _, _, a_v, _ = a
    e_tf, e_tr, e_sf, e_sr, _ = deflections(y, p, u_f, u_r)
    # Comparisons rather than max()/abs() calls: this runs at every internal step.
    if a_p > a_p_max:
        a_p_max = a_p
    e = a_p if a_p >= 0.0 else -a_p
    if e > a_p_absmax:
        a_p_absmax = e
    e = a_v if a_v >= 0.0 else -a_v
    if e > a_v_absmax:
        a_v_absmax = e
    e = e_tf if e_tf >= 0.0 else -e_tf
    if e > tf:
        tf = e
    e = e_tr if e_tr >= 0.0 else -e_tr
    if e > tr:
        tr = e
    e = e_sf if e_sf >= 0.0 else -e_sf
    if e > sf:
        sf = e
    e = e_sr if e_sr >= 0.0 else -e_sr
    if e > sr:
        sr = e
    return a_p_max, a_p_absmax, a_v_absmax, tf, tr, sf, sr, sumsq + a_p * a_p, count + 1.0


@jitable
def record_holding(c, y, p, u, h, F_sf, F_sr):
    """Road-holding accumulators ``c`` (:data:`HOLDING_SLOT_NAMES`) updated with the sample
    ending a step of size ``h`` (``h = 0`` for the initial sample); ``F_sf, F_sr`` are the
    static loads."""
    sum_f, sum_r, min_f, min_r, lift_f, lift_r, over_f, over_r = c
    raw_f, raw_r = raw_tire_forces(y, p, u)
    unilateral, travel = p[_CONTACT]
    # The wheel is off the ground where the spring-damper total would pull; the bilateral
    # tire (tire_contact = 0) pulls there, the unilateral one applies zero.
    F_f, F_r = raw_f, raw_r
    if raw_f + F_sf < 0.0:
        lift_f += h
        if unilateral != 0.0:
            F_f = -F_sf
    if raw_r + F_sr < 0.0:
        lift_r += h
        if unilateral != 0.0:
            F_r = -F_sr
    if F_f + F_sf < min_f:
        min_f = F_f + F_sf
    if F_r + F_sr < min_r:
        min_r = F_r + F_sr
    _, _, e_f, e_r, _ = deflections(y, p, 0.0, 0.0)
    if e_f >= travel or -e_f >= travel:
        over_f += h
    if e_r >= travel or -e_r >= travel:
        over_r += h
    return sum_f + F_f * F_f, sum_r + F_r * F_r, min_f, min_r, lift_f, lift_r, over_f, over_r


@jitable
def _axpy(y, h, k):
    """``y + h*k`` for two 10-tuples."""
    return (y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3],
            y[4] + h * k[4], y[5] + h * k[5], y[6] + h * k[6], y[7] + h * k[7],
            y[8] + h * k[8], y[9] + h * k[9])


@jitable
def _rk4_combine(y, h6, k1, k2, k3, k4):
    """``y + h/6 (k1 + 2 k2 + 2 k3 + k4)`` for 10-tuples (``h6 = h/6``)."""
    return (y[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            y[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            y[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            y[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            y[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            y[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            y[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
            y[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
            y[8] + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
            y[9] + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]))


def integrate(y, m, p, u, h, n):
    """Take ``n`` RK4 steps of size ``h`` from ``y``; record metrics after each step.

    ``u`` is the road at the stage times (:func:`road_samples`: the road at the start, then
    at the midpoint and the end of each step). Returns ``(y, m, a, ok)``: the new state, the
    updated metrics, the accelerations at the final time, and ``False`` if the state became
    non-finite (the caller then keeps its previous state). The Wk filter states (in ``m``)
    take the same RK4 step, driven by the seat acceleration of the four stages.

    The road comes in as samples so that the loop is the same for every road: a road
    dispatch inside the loop cost 25 % of the bump evaluation (measured), and an evaluation
    reads its samples from a table made once per process (:mod:`fmu_src.cosim`).
    """
    if p[P.ride_measures] != 0.0:  # the ISO 2631-1 and road-holding measures
        return _steps(y, m, p, u, h, n, True)
    return _steps(y, m, p, u, h, n, False)


@inlined
def _steps(y, m, p, u, h, n, ride):
    """The loop of :func:`integrate`, inlined there once with ``ride`` true and once false:
    a ride switch tested inside the loop cost 3 % of the evaluation (measured)."""
    h2 = 0.5 * h
    h6 = h / 6.0
    decay = math.exp(-h / iso2631.TAU_MTVV)
    wc = iso2631.step_coefficients(h)
    F_sf, F_sr = static_loads(p)
    q = prepare(p)
    peaks, w, comfort, holding = m[PEAKS], m[FILTER], m[COMFORT], m[HOLDING]
    k1 = rates(y, q, (u[0], u[1], u[2], u[3]))
    for i in range(n):
        b = 8 * i  # the samples of step i: u[b + 4 : b + 8] at its midpoint, then at its end
        um = (u[b + 4], u[b + 5], u[b + 6], u[b + 7])
        ue = (u[b + 8], u[b + 9], u[b + 10], u[b + 11])
        k2 = rates(_axpy(y, h2, k1), q, um)
        k3 = rates(_axpy(y, h2, k2), q, um)
        k4 = rates(_axpy(y, h, k3), q, ue)
        y = _rk4_combine(y, h6, k1, k2, k3, k4)
        a_p1 = k1[_A_P]
        k1 = rates(y, q, ue)       # the next step's k1 gives this sample's accelerations
        peaks = record(peaks, y, k1[VELOCITIES], p, ue[0], ue[2])
        if ride:
            w = iso2631.rk4_step(w, wc, a_p1, k2[_A_P], k3[_A_P], k4[_A_P])
            comfort = iso2631.record(comfort, iso2631.output(w), h, decay)
            holding = record_holding(holding, y, p, ue, h, F_sf, F_sr)
    m = peaks + w + comfort + holding
    ok = True
    for v in y:
        if not math.isfinite(v):
            ok = False
    for v in m:  # a^4 (VDV) overflows before the state does
        if not math.isfinite(v):
            ok = False
    return y, m, k1[VELOCITIES], ok


@jitable
def road_samples(out, road, r, tab, t0, h, i0, n):
    """Write into ``out`` (``4 + 8 n`` floats) the road ``(u_f, du_f, u_r, du_r)`` at the
    start of step ``i0`` of a run of steps ``h`` from ``t0``, then for each of the ``n``
    steps ``i0 ... i0 + n - 1`` at its midpoint and its end: the table :func:`integrate`
    reads. Times are ``t0 + i h`` (not accumulated, so long runs do not drift)."""
    u = road_sample(road, r, tab, t0 if i0 == 0 else t0 + i0 * h)
    out[0], out[1], out[2], out[3] = u[0], u[1], u[2], u[3]
    h2 = 0.5 * h
    for i in range(i0, i0 + n):
        b = 8 * (i - i0)
        um = road_sample(road, r, tab, t0 + i * h + h2)
        u = road_sample(road, r, tab, t0 + (i + 1) * h)
        out[b + 4], out[b + 5], out[b + 6], out[b + 7] = um[0], um[1], um[2], um[3]
        out[b + 8], out[b + 9], out[b + 10], out[b + 11] = u[0], u[1], u[2], u[3]


def sample_table(n: int) -> array.array:
    """A zeroed table for :func:`road_samples` of ``n`` steps."""
    return array.array("d", bytes(8 * (4 + 8 * n)))


#: The seat acceleration's slot in a derivative of ``y`` (the Wk filter's input).
_A_P = Y.v_p
#: Steps per table when :func:`advance` samples the road itself (4 MB of samples).
CHUNK_STEPS = 2 ** 16


def advance(y, m, p, road, r, tab, t0, h, n, integrate_fn=integrate, samples_fn=road_samples):
    """:func:`integrate` over ``n`` steps of size ``h`` from ``(t0, y)`` on road
    ``(road, r, tab)``, its samples made here in tables of at most :data:`CHUNK_STEPS`
    steps (``integrate_fn``, ``samples_fn``: the compiled kernel's, :mod:`fmu_src.kernel`).
    Returns what :func:`integrate` returns, bit for bit that of one table of all steps."""
    i0, a, ok = 0, None, True
    while True:
        count = min(n - i0, CHUNK_STEPS)
        u = sample_table(count)
        samples_fn(u, road, r, tab, t0, h, i0, count)
        y, m, a, ok = integrate_fn(y, m, p, u, h, count)
        i0 += count
        if i0 >= n or not ok:
            return y, m, a, ok


ZERO_STATE = (0.0,) * 10
#: The table argument of the analytic roads (bump, external): an empty float array.
NO_TABLE = array.array("d")
#: The metric tuple before the first sample.
EMPTY_METRICS = ((-math.inf, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) + iso2631.ZERO_FILTER
                 + iso2631.EMPTY_MEASURES + (0.0, 0.0, math.inf, math.inf, 0.0, 0.0, 0.0, 0.0))
assert len(EMPTY_METRICS) == len(METRIC_SLOT_NAMES)


@jitable
def start(p, road, r, tab, t0, y=ZERO_STATE):
    """Metrics and accelerations of the initial sample at ``t0`` (peaks include t = 0).

    The Wk filter starts at rest (its output 0 at ``t0``)."""
    u = road_sample(road, r, tab, t0)
    a = accelerations(y, p, u[0], u[1], u[2], u[3])
    e = EMPTY_METRICS
    F_sf, F_sr = static_loads(p)
    m = (record(e[PEAKS], y, a, p, u[0], u[2]) + e[FILTER]
         + iso2631.record(e[COMFORT], 0.0, 0.0, 1.0)
         + record_holding(e[HOLDING], y, p, u, 0.0, F_sf, F_sr))
    return m, a


def rest_state(p, u_f: float, u_r: float) -> tuple:
    """The state at rest on road heights ``u_f, u_r``: wheels on the road, every spring
    unloaded (an equilibrium of the nonlinear model too), velocities zero."""
    L_f, L_r, L_p = p[P.L_f], p[P.L_r], p[P.L_p]
    theta = (u_r - u_f) / (L_f + L_r)
    x_v = u_f + L_f * theta
    return (x_v - L_p * theta, u_f, u_r, x_v, theta, 0.0, 0.0, 0.0, 0.0, 0.0)


def metrics_dict(m, p) -> dict[str, float]:
    """The metric tuple as ``{name: value}``, with RMS, VDV, MTVV, crest and DLC formed from
    their accumulators (``p`` gives the static loads behind DLC)."""
    return dict(zip(METRIC_NAMES, metric_values(m, p)))


@jitable
def metric_values(m, p):
    """The values of :data:`METRIC_NAMES` from the metric tuple ``m`` (see :func:`metrics_dict`)."""
    count = m[M.n_samples]
    rms = math.sqrt(m[M.sum_a_p2] / count) if count > 0 else 0.0
    peaks = m[_PEAK_VALUES] + (rms,)
    if p[P.ride_measures] == 0.0:  # the kernel did not form them; 0 = "not computed"
        return peaks + _NOT_COMPUTED
    w_rms, vdv, mtvv, crest = iso2631.measures(m[COMFORT])
    F_sf, F_sr = static_loads(p)
    dlc_f = math.sqrt(m[M.sum_F_tire_f2] / count) / F_sf if count > 0 else 0.0
    dlc_r = math.sqrt(m[M.sum_F_tire_r2] / count) / F_sr if count > 0 else 0.0
    return peaks + (iso2631.output(m[FILTER]), w_rms, vdv, mtvv, crest, dlc_f, dlc_r) + m[_HELD]


#: The metric slots that are metric values as they are: the peaks before a_p_rms, and the
#: road-holding slots from F_tire_f_min on.
_PEAK_VALUES = _span("a_p_max", "susp_defl_r_absmax", M)
_HELD = _span("F_tire_f_min", "susp_over_time_r", M)
assert METRIC_SLOT_NAMES[_PEAK_VALUES] + ("a_p_rms",) == METRIC_NAMES[:METRIC_NAMES.index("a_p_w")]
assert METRIC_SLOT_NAMES[_HELD] == METRIC_NAMES[METRIC_NAMES.index("F_tire_f_min"):]
_NOT_COMPUTED = (0.0,) * len(RIDE_MEASURE_NAMES)


def parameter_tuple(values: dict[str, float]) -> tuple:
    """Parameter tuple ``p`` from Table 1, the un-optimized design and :data:`RIDE`,
    overridden by ``values``."""
    merged = {**TABLE1, **UNOPTIMIZED, **RIDE, **values}
    return tuple(float(merged[name]) for name in PARAMETER_NAMES)


def bump_road(p, V: float = ROAD["V"], h: float = ROAD["h"],
              wavelength: float = ROAD["wavelength"]):
    """Road data ``r`` for the paper's bump with the wheelbase of ``p``."""
    omega, T, xi = bump_constants(V, wavelength, p[P.L_f], p[P.L_r])
    return (h, omega, T, xi, 0.0)


# -- Model Exchange (FMI 3.0): the ride measures as integrals of the continuous states ---------

#: Continuous states beyond the ten of the mechanics, integrated by the host in Model Exchange:
#: the Wk filter (modal coordinates, as in ``m``), then the integrals behind the ride measures
#: (MODEL.md (ride) 3, 4): of a_w^2 and a_w^4, the exponential running mean square of a_w
#: (1 s), of a_p^2, of the applied dynamic tire forces squared, and of the lift-off and
#: beyond-travel indicators. All start at zero.
RIDE_STATE_NAMES = FILTER_NAMES + (
    "int_a_p_w2", "int_a_p_w4", "ms_a_p_w", "int_a_p2", "int_F_tire_f2", "int_F_tire_r2",
    "int_lift_off_f", "int_lift_off_r", "int_susp_over_f", "int_susp_over_r",
)
Z = slots("RideStateSlots", RIDE_STATE_NAMES)
#: The Wk filter's states among the ride states.
WK = _span(FILTER_NAMES[0], FILTER_NAMES[-1], Z)
ZERO_RIDE = (0.0,) * len(RIDE_STATE_NAMES)
#: Metrics that are maxima or minima over the run: no integral gives them. In Model Exchange
#: they are running extrema over the points the host accepted (:func:`me_record`: the initial
#: sample, every completed integrator step, every event), not over internal steps.
EXTREMUM_NAMES = ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax",
                  "tire_defl_r_absmax", "susp_defl_f_absmax", "susp_defl_r_absmax",
                  "a_p_mtvv", "a_p_w_crest", "F_tire_f_min", "F_tire_r_min")
#: Model Exchange's running extrema ``x``: the peak slots of the metric tuple
#: (:func:`record`), then max |a_p_w|, the maximum of the running mean square ``ms_a_p_w``
#: and the minimum total tire force front and rear.
EXTREMA_SLOT_NAMES = PEAK_SLOT_NAMES + ("a_p_w_absmax", "ms_a_p_w_max", "F_tire_f_min",
                                        "F_tire_r_min")
X = slots("ExtremumSlots", EXTREMA_SLOT_NAMES)
EMPTY_ME_EXTREMA = EMPTY_METRICS[PEAKS] + (0.0, 0.0, math.inf, math.inf)
_X_PEAKS = _span(PEAK_SLOT_NAMES[0], PEAK_SLOT_NAMES[-1], X)


def me_record(x, y, z, p, u) -> tuple:
    """Model Exchange's extrema ``x`` (:data:`EMPTY_ME_EXTREMA`) updated with one accepted
    point: mechanical state ``y``, ride states ``z``, road ``u = (u_f, du_f, u_r, du_r)``."""
    a = accelerations(y, p, u[0], u[1], u[2], u[3])
    a_w = iso2631.output(z[WK])
    F_f, F_r = tire_forces(y, p, u)
    F_sf, F_sr = static_loads(p)
    return record(x[_X_PEAKS], y, a, p, u[0], u[2]) + (
        max(x[X.a_p_w_absmax], abs(a_w)), max(x[X.ms_a_p_w_max], z[Z.ms_a_p_w]),
        min(x[X.F_tire_f_min], F_f + F_sf), min(x[X.F_tire_r_min], F_r + F_sr))


def ride_rates(z, y, p, u, a_p: float) -> tuple:
    """Time derivatives of the ride states ``z`` (:data:`RIDE_STATE_NAMES`) at state ``y``,
    road ``u`` and seat acceleration ``a_p``: the Wk filter's ODE (:func:`iso2631.derivative`)
    and the integrands of the measures, as the co-simulation kernel samples them
    (:func:`iso2631.record`, :func:`record_holding`)."""
    w = z[WK]
    a_w = iso2631.output(w)
    a2 = a_w * a_w
    F_sf, F_sr = static_loads(p)
    raw_f, raw_r = raw_tire_forces(y, p, u)
    F_f, F_r = tire_forces(y, p, u)
    travel = p[P.susp_travel]
    _, _, e_f, e_r, _ = deflections(y, p, 0.0, 0.0)
    return iso2631.derivative(w, a_p) + (
        a2, a2 * a2, (a2 - z[Z.ms_a_p_w]) / iso2631.TAU_MTVV, a_p * a_p, F_f * F_f, F_r * F_r,
        1.0 if raw_f + F_sf < 0.0 else 0.0, 1.0 if raw_r + F_sr < 0.0 else 0.0,
        1.0 if abs(e_f) >= travel else 0.0, 1.0 if abs(e_r) >= travel else 0.0)


def me_metric_values(z, p, duration: float, x=EMPTY_ME_EXTREMA) -> tuple:
    """The values of :data:`METRIC_NAMES` from the ride states ``z`` after ``duration``
    seconds of Model Exchange: r.m.s. values over time (not over samples, as in co-simulation);
    :data:`EXTREMUM_NAMES` from the running extrema ``x`` (:func:`me_record`), the crest
    factor over the r.m.s. over time (0 while it is 0)."""
    F_sf, F_sr = static_loads(p)

    def rms(integral):
        return math.sqrt(max(integral, 0.0) / duration) if duration > 0.0 else 0.0
    w_rms = rms(z[Z.int_a_p_w2])
    values = {name: x[getattr(X, name)] for name in PEAK_SLOT_NAMES if name in METRIC_NAMES}
    values.update({
        "a_p_rms": rms(z[Z.int_a_p2]), "a_p_w": iso2631.output(z[WK]), "a_p_w_rms": w_rms,
        "a_p_vdv": max(z[Z.int_a_p_w4], 0.0) ** 0.25,
        "a_p_mtvv": math.sqrt(max(x[X.ms_a_p_w_max], 0.0)),
        "a_p_w_crest": x[X.a_p_w_absmax] / w_rms if w_rms > 0.0 else 0.0,
        "DLC_f": rms(z[Z.int_F_tire_f2]) / F_sf, "DLC_r": rms(z[Z.int_F_tire_r2]) / F_sr,
        "F_tire_f_min": x[X.F_tire_f_min], "F_tire_r_min": x[X.F_tire_r_min],
        "lift_off_time_f": z[Z.int_lift_off_f], "lift_off_time_r": z[Z.int_lift_off_r],
        "susp_over_time_f": z[Z.int_susp_over_f], "susp_over_time_r": z[Z.int_susp_over_r]})
    return tuple(values[name] for name in METRIC_NAMES)


@dataclass(frozen=True)
class Response:
    """Outcome of one simulation: final state, running metrics, and whether it stayed finite."""
    y: tuple
    metrics: dict
    ok: bool


def simulate(design: dict[str, float] | None = None, t_end: float = T_END, dt: float = DT,
             advance_fn=advance, **road) -> Response:
    """Simulate the paper's bump from rest for ``design`` (other parameters from Table 1).

    ``advance_fn`` lets a caller run the compiled kernel on the same problem.
    """
    p = parameter_tuple(design or {})
    r = bump_road(p, **road)
    m, _ = start(p, ROAD_BUMP, r, NO_TABLE, 0.0)
    n = int(round(t_end / dt))
    y, m, _, ok = advance_fn(ZERO_STATE, m, p, ROAD_BUMP, r, NO_TABLE, 0.0, t_end / n, n)
    return Response(y=tuple(y), metrics=metrics_dict(m, p), ok=bool(ok))
