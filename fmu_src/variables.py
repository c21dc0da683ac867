"""The FMU's variable table: names, units, descriptions, ranges and start values.

One row per FMU variable, in value-reference order. The slave registers these rows and
writes the modelDescription's units and ranges from them; the README's variable table
is generated from the same rows (``python -m fmu_src variables``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from . import model
from .road import ROAD_BUMP, ROAD_DISTANCE_MAX, ROAD_EXTERNAL, ROAD_FILE, ROAD_ISO8608

#: Units used by the model, as FMI BaseUnit exponents.
UNITS = {
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N/m": {"kg": 1, "s": -2},
    "N/m3": {"kg": 1, "m": -2, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "s": {"s": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    # The vibration dose value (ISO 2631-1) has the unit m/s^1.75: no integer exponents,
    # so the unit is declared without a BaseUnit.
    "m/s1.75": None,
    "1": {},
    # FMI 3.0 Model Exchange's ride states (ME_STATES) and their derivatives
    "m2/s3": {"m": 2, "s": -3},
    "m2/s4": {"m": 2, "s": -4},
    "m2/s5": {"m": 2, "s": -5},
    "m4/s7": {"m": 4, "s": -7},
    "m4/s8": {"m": 4, "s": -8},
    "N2": {"kg": 2, "m": 2, "s": -4},
    "N2.s": {"kg": 2, "m": 2, "s": -3},
}


@dataclass(frozen=True)
class Item:
    """One item of an enumeration type."""
    name: str
    value: int
    description: str


@dataclass(frozen=True)
class EnumerationType:
    """An FMI enumeration type: a code with named items instead of a unit."""
    name: str
    items: tuple[Item, ...]


@dataclass(frozen=True)
class Variable:
    """One FMU variable. ``kind`` is ``parameter``, ``input`` or ``output``.

    ``min``/``max`` say where the model is valid (physically), not where a study searches:
    a design box belongs to the study's config (``optimizer/paper.toml``, ``[design]``).
    """
    name: str
    kind: str
    unit: str
    description: str
    start: Optional[float] = None
    min: Optional[float] = None
    max: Optional[float] = None
    integer: bool = False
    #: A String variable (``road_file``): no unit, no range.
    string: bool = False
    #: Values must be strictly above ``min`` (FMI's min is inclusive, so this is checked in code).
    positive: bool = False
    #: For an integer code: its enumeration type (FMI has no unit for integers; the type's
    #: items say what each value means).
    enumeration: Optional[EnumerationType] = None


def _p(name, unit, description, start, min=None, max=None, positive=False):
    return Variable(name, "parameter", unit, description, start, min, max, positive=positive)


_TABLE1 = [
    _p("m_wf", "kg", "Front wheel (unsprung) mass", model.TABLE1["m_wf"], 0.0, positive=True),
    _p("m_wr", "kg", "Rear wheel (unsprung) mass", model.TABLE1["m_wr"], 0.0, positive=True),
    _p("m_v", "kg", "Vehicle body (sprung) mass", model.TABLE1["m_v"], 0.0, positive=True),
    _p("m_p", "kg", "Seat and passenger mass", model.TABLE1["m_p"], 0.0, positive=True),
    _p("I_v", "kg.m2", "Body pitch moment of inertia", model.TABLE1["I_v"], 0.0, positive=True),
    _p("k_wf", "N/m", "Front tire stiffness", model.TABLE1["k_wf"], 0.0, positive=True),
    _p("k_wr", "N/m", "Rear tire stiffness", model.TABLE1["k_wr"], 0.0, positive=True),
    _p("c_wf", "N.s/m", "Front tire damping", model.TABLE1["c_wf"], 0.0),
    _p("c_wr", "N.s/m", "Rear tire damping", model.TABLE1["c_wr"], 0.0),
    _p("L_f", "m", "Distance from the centre of gravity to the front axle", model.TABLE1["L_f"],
       0.0, positive=True),
    _p("L_r", "m", "Distance from the centre of gravity to the rear axle", model.TABLE1["L_r"],
       0.0, positive=True),
    _p("L_p", "m", "Distance from the centre of gravity forward to the seat", model.TABLE1["L_p"],
       0.0),
]

_DESIGN_TEXT = {
    "k_sf": ("N/m", "Front suspension stiffness (design variable)"),
    "k_sr": ("N/m", "Rear suspension stiffness (design variable)"),
    "k_p": ("N/m", "Seat linear spring stiffness (design variable)"),
    "k_pn": ("N/m3", "Seat cubic spring coefficient, F = k_p d + k_pn d^3 (design variable)"),
    "c_sf": ("N.s/m", "Front suspension damping (design variable)"),
    "c_sr": ("N.s/m", "Rear suspension damping (design variable)"),
    "c_p": ("N.s/m", "Seat damping (design variable)"),
}
# Physical validity: stiffnesses positive; damping and the cubic coefficient (a softening
# seat spring is outside this model) non-negative. The paper's design box is in paper.toml.
_DESIGN = [
    _p(name, _DESIGN_TEXT[name][0], _DESIGN_TEXT[name][1], model.UNOPTIMIZED[name], 0.0,
       positive=name in ("k_sf", "k_sr", "k_p"))
    for name in model.DESIGN_NAMES
]

#: The ``road`` parameter's codes (:mod:`road`).
ROAD_SOURCE = EnumerationType("RoadSource", (
    Item("external", ROAD_EXTERNAL, "external inputs"),
    Item("bump", ROAD_BUMP, "paper bump"),
    Item("iso8608", ROAD_ISO8608, "ISO 8608 random road"),
    Item("file", ROAD_FILE, "measured road file"),
))

_SETTINGS = [
    _p("V", "m/s", "Vehicle speed", model.ROAD["V"], 0.0, positive=True),
    _p("h", "m", "Bump height (road = 1)", model.ROAD["h"]),
    _p("wavelength", "m", "Bump length, one sine period (road = 1)", model.ROAD["wavelength"],
       0.0, positive=True),
    Variable("road", "parameter", "", "Road source: 1 = paper sine bump, 0 = external inputs, "
             "2 = ISO 8608 random road, 3 = measured road file", ROAD_BUMP, ROAD_EXTERNAL,
             ROAD_FILE, integer=True, enumeration=ROAD_SOURCE),
    _p("dt", "s", "Largest internal RK4 step: a doStep of size H takes ceil(H/dt) equal "
       "steps of H/ceil(H/dt); the Wk filter is stable at any dt, the mechanics while dt is "
       "below about 2.8/omega of their stiffest mode (0.045 s: wheel hop on Table 1's tires)",
       model.DT,
       0.0, 0.1, positive=True),
]

_INPUTS = [
    Variable("u_f", "input", "m", "Road height under the front tire (road = 0)", 0.0),
    Variable("u_r", "input", "m", "Road height under the rear tire (road = 0)", 0.0),
    Variable("du_f", "input", "m/s", "Rate of the road height under the front tire (road = 0)", 0.0),
    Variable("du_r", "input", "m/s", "Rate of the road height under the rear tire (road = 0)", 0.0),
]

_STATE_TEXT = {
    "x_p": ("m", "Seat vertical displacement"),
    "x_wf": ("m", "Front wheel vertical displacement"),
    "x_wr": ("m", "Rear wheel vertical displacement"),
    "x_v": ("m", "Body heave displacement at the centre of gravity"),
    "theta": ("rad", "Body pitch angle"),
    "v_p": ("m/s", "Seat vertical velocity"),
    "v_wf": ("m/s", "Front wheel vertical velocity"),
    "v_wr": ("m/s", "Rear wheel vertical velocity"),
    "v_v": ("m/s", "Body heave velocity"),
    "v_theta": ("rad/s", "Body pitch rate"),
    "a_p": ("m/s2", "Seat vertical acceleration"),
    "a_wf": ("m/s2", "Front wheel vertical acceleration"),
    "a_wr": ("m/s2", "Rear wheel vertical acceleration"),
    "a_v": ("m/s2", "Body heave acceleration"),
    "a_theta": ("rad/s2", "Body pitch acceleration"),
    "tire_defl_f": ("m", "Front tire deflection x_wf - u_f"),
    "tire_defl_r": ("m", "Rear tire deflection x_wr - u_r"),
    "susp_defl_f": ("m", "Front suspension deflection x_wf - (x_v - L_f*theta)"),
    "susp_defl_r": ("m", "Rear suspension deflection x_wr - (x_v + L_r*theta)"),
    "seat_defl": ("m", "Seat spring deflection x_v - L_p*theta - x_p"),
}
INSTANT_NAMES = model.STATE_NAMES + model.ACCELERATION_NAMES + (
    "tire_defl_f", "tire_defl_r", "susp_defl_f", "susp_defl_r", "seat_defl")
_INSTANT = [Variable(n, "output", *_STATE_TEXT[n]) for n in INSTANT_NAMES]

_METRIC_TEXT = {
    "a_p_max": ("m/s2", "Signed maximum of the seat acceleration so far (eq. 12, g1)"),
    "a_p_absmax": ("m/s2", "Maximum of |seat acceleration| so far (eq. 12)"),
    "a_v_absmax": ("m/s2", "Maximum of |body heave acceleration| so far (eq. 12)"),
    "tire_defl_f_absmax": ("m", "Maximum of |front tire deflection| so far (eq. 12, g2)"),
    "tire_defl_r_absmax": ("m", "Maximum of |rear tire deflection| so far (eq. 12, g3)"),
    "susp_defl_f_absmax": ("m", "Maximum of |front suspension deflection| so far"),
    "susp_defl_r_absmax": ("m", "Maximum of |rear suspension deflection| so far"),
    "a_p_rms": ("m/s2", "RMS of the seat acceleration over the internal steps so far"),
}
_METRICS = [Variable(n, "output", *_METRIC_TEXT[n]) for n in model.METRIC_NAMES[:len(_METRIC_TEXT)]]

# -- roads, ride comfort and road holding (MODEL.md (ride)), appended so that the value references
# of the variables above do not change.
_RIDE_SETTINGS = [
    Variable("road_class", "parameter", "1", "ISO 8608 road class 1..8 = A..H (road = 2)", 3, 1, 8,
             integer=True),
    Variable("road_seed", "parameter", "1", "Seed of the ISO 8608 profile's random phases (road = 2)",
             1, 0, 2 ** 31 - 1, integer=True),
    _p("road_x0", "m", "Front wheel's distance along the profile at t = 0; the rear wheel is "
       "L_f + L_r behind it (road = 2, 3)", 0.0, -ROAD_DISTANCE_MAX, ROAD_DISTANCE_MAX),
    Variable("road_file", "parameter", "", "CSV road profile with columns distance (m), height (m), "
             "linear between samples (road = 3)", "", string=True),
    _p("g", "m/s2", "Gravitational acceleration (static tire loads)", model.RIDE["g"], 0.0,
       positive=True),
    Variable("tire_contact", "parameter", "1", "Tire contact: 0 = bilateral (paper, the tire can "
             "pull), 1 = unilateral (the wheel leaves the ground)", model.RIDE["tire_contact"], 0, 1,
             integer=True),
    _p("susp_travel", "m", "Available suspension travel |susp_defl| (working space)",
       model.RIDE["susp_travel"], 0.0, positive=True),
]
_RIDE_TEXT = {
    "F_tire_f": ("N", "Front dynamic tire force k_wf (u_f - x_wf) + c_wf (du_f - v_wf), compression "
                 "positive (the total is the static load plus this)"),
    "F_tire_r": ("N", "Rear dynamic tire force k_wr (u_r - x_wr) + c_wr (du_r - v_wr), compression "
                 "positive (the total is the static load plus this)"),
    "a_p_w": ("m/s2", "ISO 2631-1 Wk-weighted seat acceleration"),
    "a_p_w_rms": ("m/s2", "RMS of the Wk-weighted seat acceleration over the internal steps so far"),
    "a_p_vdv": ("m/s1.75", "Vibration dose value (integral of a_p_w^4 dt)^(1/4) so far"),
    "a_p_mtvv": ("m/s2", "Maximum transient vibration value so far: max of the running RMS of "
                 "a_p_w (exponential, 1 s)"),
    "a_p_w_crest": ("1", "Crest factor max|a_p_w| / a_p_w_rms so far"),
    "DLC_f": ("1", "Front dynamic load coefficient rms(F_tire_f) / static load so far"),
    "DLC_r": ("1", "Rear dynamic load coefficient rms(F_tire_r) / static load so far"),
    "F_tire_f_min": ("N", "Minimum total front tire force (static + dynamic) so far"),
    "F_tire_r_min": ("N", "Minimum total rear tire force (static + dynamic) so far"),
    "lift_off_time_f": ("s", "Time the front tire force would be negative so far (wheel off the "
                        "ground; the bilateral tire pulls instead)"),
    "lift_off_time_r": ("s", "Time the rear tire force would be negative so far (wheel off the "
                        "ground; the bilateral tire pulls instead)"),
    "susp_over_time_f": ("s", "Time with |susp_defl_f| >= susp_travel so far"),
    "susp_over_time_r": ("s", "Time with |susp_defl_r| >= susp_travel so far"),
}
_RIDE_OUTPUTS = [Variable(n, "output", *_RIDE_TEXT[n])
                 for n in model.TIRE_FORCE_NAMES + model.METRIC_NAMES[len(_METRIC_TEXT):]]

# Appended after the ride outputs, so that no value reference above changes.
_SPEED_SETTINGS = [
    Variable("ride_measures", "parameter", "1", "Running ISO 2631-1 and road-holding measures in "
             "Co-Simulation: 1 = computed, 0 = skipped (they read 0, not computed; the paper's "
             "peaks and a_p_rms only, a faster evaluation)", model.RIDE["ride_measures"], 0, 1,
             integer=True),
]

#: The value reference, of no variable, through which the FMI 3.0 FMU's binary says that the
#: host completed an integrator step (``native/fmi3_shim.c``: pythonfmu3's library does not
#: pass fmi3CompletedIntegratorStep on); setting it is that call.
ACCEPTED_POINT_VR = 0x7FFFFFFF

VARIABLES: tuple[Variable, ...] = tuple(_TABLE1 + _DESIGN + _SETTINGS + _INPUTS + _INSTANT + _METRICS
                                        + _RIDE_SETTINGS + _RIDE_OUTPUTS + _SPEED_SETTINGS)
BY_NAME = {v.name: v for v in VARIABLES}


def allowed_range(v: Variable) -> str:
    """Human-readable admissible range of a parameter, for error messages."""
    lo = "(" if v.positive or v.min is None else "["
    lo_val = "-inf" if v.min is None else f"{v.min:g}"
    hi_val = "inf" if v.max is None else f"{v.max:g}"
    hi = "]" if v.max is not None else ")"
    return f"{lo}{lo_val}, {hi_val}{hi}"


def real_range(v: Variable) -> tuple[float, bool, float]:
    """``(low, low excluded, high)`` of a Real variable, as :func:`in_real_range` takes it."""
    return (-math.inf if v.min is None else v.min, bool(v.positive and v.min is not None),
            math.inf if v.max is None else v.max)


def in_real_range(value: float, low: float, low_excluded: bool, high: float) -> bool:
    """The range rule of a Real variable: finite, above ``low`` (or at it, unless
    ``low_excluded``) and at most ``high``. The slaves' fast path for parameters calls it too."""
    return (value > low if low_excluded else value >= low) and value <= high \
        and -math.inf < value < math.inf


def check_value(v: Variable, value) -> Optional[str]:
    """``None`` if ``value`` is admissible for ``v``, else why not, naming ``v`` and its range.

    Admissible means inside the model's valid range: there is no "accepted with a warning"
    case, since a study's design box is not the FMU's business (``optimizer/paper.toml``).
    """
    if v.string:
        return None if isinstance(value, (str, bytes)) else f"{v.name} = {value!r} is not a string"
    if v.enumeration is not None:
        items = {item.value: item for item in v.enumeration.items}
        if value not in items:
            allowed = ", ".join(f"{i.value} ({i.description})" for i in items.values())
            return (f"{v.name} = {value} is not a known {v.enumeration.name} code; "
                    f"allowed: {allowed}")
        return None
    if v.integer:
        if value != int(value) or not v.min <= value <= v.max:
            return f"{v.name} = {value} is outside the allowed range [{v.min:g}, {v.max:g}]"
        return None
    if in_real_range(value, *real_range(v)):
        return None
    if not -math.inf < value < math.inf:
        return f"{v.name} = {value} is not finite; allowed range {allowed_range(v)} {v.unit}"
    return f"{v.name} = {value:g} is outside the allowed range {allowed_range(v)} {v.unit}"


def convert(v: Variable, value):
    """``value`` as the Python type the slaves store for ``v`` (int, str or float)."""
    if v.integer:
        return int(value)
    if v.string:
        return value.decode() if isinstance(value, bytes) else str(value)
    return float(value)


# -- FMI 3.0 Model Exchange only: the ride states (model.RIDE_STATE_NAMES) and their derivatives.
# Local variables of the FMI 3.0 FMU, registered after its independent variable ``time``; not
# in VARIABLES (the FMI 2.0 FMU and the value references above do not have them).
_ME_TEXT = {
    "int_a_p_w2": ("m2/s3", "m2/s4", "Integral of a_p_w^2 dt (a_p_w_rms in Model Exchange)"),
    "int_a_p_w4": ("m4/s7", "m4/s8", "Integral of a_p_w^4 dt (a_p_vdv in Model Exchange)"),
    "ms_a_p_w": ("m2/s4", "m2/s5", "Running mean square of a_p_w, exponential with 1 s "
                 "(its maximum's square root is a_p_mtvv)"),
    "int_a_p2": ("m2/s3", "m2/s4", "Integral of a_p^2 dt (a_p_rms in Model Exchange)"),
    "int_F_tire_f2": ("N2.s", "N2", "Integral of F_tire_f^2 dt (DLC_f in Model Exchange)"),
    "int_F_tire_r2": ("N2.s", "N2", "Integral of F_tire_r^2 dt (DLC_r in Model Exchange)"),
    "int_lift_off_f": ("s", "1", "Time the front tire force would be negative "
                       "(lift_off_time_f in Model Exchange)"),
    "int_lift_off_r": ("s", "1", "Time the rear tire force would be negative "
                       "(lift_off_time_r in Model Exchange)"),
    "int_susp_over_f": ("s", "1", "Time with |susp_defl_f| >= susp_travel "
                        "(susp_over_time_f in Model Exchange)"),
    "int_susp_over_r": ("s", "1", "Time with |susp_defl_r| >= susp_travel "
                        "(susp_over_time_r in Model Exchange)"),
}
for _k in range(1, 9):
    _ME_TEXT[f"wk_{_k}"] = ("m/s", "m/s2", f"ISO 2631-1 Wk filter state {_k} (modal coordinates; "
                            f"a_p_w is a linear combination of the eight)")
#: (state row, derivative row) per ride state, in model.RIDE_STATE_NAMES order; kind "local".
ME_STATES: tuple[tuple[Variable, Variable], ...] = tuple(
    (Variable(name, "local", _ME_TEXT[name][0], _ME_TEXT[name][2] + "; a continuous state in "
              "Model Exchange, 0 at the start", 0.0),
     Variable(f"der({name})", "local", _ME_TEXT[name][1], f"Time derivative of {name}"))
    for name in model.RIDE_STATE_NAMES)
