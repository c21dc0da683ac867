"""The model core (``fmu_src.model``) against MODEL.md's reference numbers, and RK4's order.

Reference values are MODEL.md's ("Reference numbers", transcribed once into
``fmu_src/reference.toml``); they were measured there with an independent adaptive integrator
sampled on the 1 ms grid. The objective F is
recomputed here from the metrics with eq. 12 written out, as an independent statement of it.

RK4 order, as measured while writing these tests (max-norm error of the state against
dt = 0.125 ms, orders log2(e(2h)/e(h)) for dt = 4, 2, 1, 0.5 ms):

* paper road, state at t = 0.12 s (before the rear bump starts at xi = 0.1306 s): 4.0, 4.0, 4.0
* smooth road (constant road offset from t = 0 on), state at t = 1 s: 4.2, 4.1, 4.1
* paper road, state at t = 1 s: 1.5, 1.0, 1.6 -- first order. The road *rate* u' jumps at
  t = T and at xi, xi + T. xi is not on the dt grid, so a step straddles the jump (O(h)
  error); at t = T (on the grid) the step starting at T reuses the k1 of the previous step,
  which was evaluated with the left-limit rate h*omega instead of the right-limit 0 (also
  O(h)). With c_wf = c_wr = 0 (no rate term) and xi moved onto the grid, order 4 returns.
  The size of that first-order term is small (2.5e-5 of the state's scale at dt = 1 ms; the
  peaks still match an adaptive reference to 4e-5, see test_independent.py), so the order
  tests below use the two situations where the exact solution is smooth between grid
  points, rather than a loosened bound on the paper road.
"""
from __future__ import annotations

import math

import pytest

from fmu_src import model, reference
from fmu_src.road import ROAD_BUMP, ROAD_EXTERNAL

# MODEL.md, "Reference numbers" and "Parameters" (fmu_src/reference.toml: the one copy).
_REF = reference.load()
REL = _REF.tolerance  # 0.05 %: the printed digits
REFERENCE = {name: _REF.numbers(name) for name in _REF.printed}
DESIGNS = _REF.designs


def objective(m: dict[str, float]) -> float:
    """Paper eq. 12 with the squared penalty, as MODEL.md states it."""
    g = (m["a_p_max"] - 4.5,                 # g1: signed maximum of the seat acceleration
         m["tire_defl_f_absmax"] - 0.06,     # g2: front tire deflection
         m["tire_defl_r_absmax"] - 0.06)     # g3: rear tire deflection
    return 0.5 * m["a_p_absmax"] + 0.5 * m["a_v_absmax"] + sum(max(0.0, gi) ** 2 for gi in g)


@pytest.fixture(scope="module")
def responses() -> dict[str, model.Response]:
    """The core's 3 s response to the paper's bump for both reference designs."""
    return {name: model.simulate(design) for name, design in DESIGNS.items()}


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_core_reproduces_reference_table(responses, name: str) -> None:
    r = responses[name]
    assert r.ok
    for key, expected in REFERENCE[name].items():
        if key == "F":
            continue
        assert r.metrics[key] == pytest.approx(expected, rel=REL), key


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_objective_eq12(responses, name: str) -> None:
    assert objective(responses[name].metrics) == pytest.approx(REFERENCE[name]["F"], rel=REL)


def test_paper_printed_seat_peak(responses) -> None:
    """The paper prints 6.3965 m/s^2 for the un-optimized seat acceleration (signed max)."""
    assert responses["unoptimized"].metrics["a_p_max"] == pytest.approx(6.3965, rel=1e-3)


def test_table2_suspension_deflection(responses) -> None:
    """MODEL.md: for Table 2 the suspension deflection reaches 0.069 m front, 0.093 m rear."""
    m = responses["table2"].metrics
    assert m["susp_defl_f_absmax"] == pytest.approx(0.069, abs=5e-4)
    assert m["susp_defl_r_absmax"] == pytest.approx(0.093, abs=5e-4)


def test_body_acceleration_reduction(responses) -> None:
    """MODEL.md: max |x_v''| decreases by 73.5 % from the un-optimized to the Table 2 design."""
    before = responses["unoptimized"].metrics["a_v_absmax"]
    after = responses["table2"].metrics["a_v_absmax"]
    assert 1.0 - after / before == pytest.approx(0.735, abs=5e-4)


# -- RK4 convergence ------------------------------------------------------------------------

DTS = (4e-3, 2e-3, 1e-3, 5e-4)
DT_REF = 1.25e-4


def _state_error(y: tuple, ref: tuple) -> float:
    """Max-norm distance of two states, relative to the reference's largest component."""
    return max(abs(a - b) for a, b in zip(y, ref)) / max(abs(b) for b in ref)


def _orders(errors: list[float]) -> list[float]:
    """Observed orders log2(e(2h)/e(h)) of successive halvings."""
    return [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


def _run(design: dict[str, float], road: int, r: tuple | None, t_end: float, dt: float) -> tuple:
    """Final state of the core's RK4 from rest over ``[0, t_end]`` with step ``dt``."""
    p = model.parameter_tuple(design)
    if r is None:
        r = model.bump_road(p)
    m, _ = model.start(p, road, r, model.NO_TABLE, 0.0)
    n = int(round(t_end / dt))
    y, _, _, ok = model.advance(model.ZERO_STATE, m, p, road, r, model.NO_TABLE, 0.0, t_end / n, n)
    assert ok
    return tuple(y)


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_rk4_fourth_order_on_paper_road_before_rear_bump(name: str) -> None:
    """Up to t = 0.12 s < xi only the front sine acts, and its one rate jump is at t = 0."""
    design = DESIGNS[name]
    xi = (1.2 + 1.7) / 22.2
    t_end = 0.12
    assert t_end < xi
    ref = _run(design, ROAD_BUMP, None, t_end, DT_REF)
    errors = [_state_error(_run(design, ROAD_BUMP, None, t_end, dt), ref) for dt in DTS]
    for order in _orders(errors):
        assert 3.5 <= order <= 4.5, (errors, _orders(errors))


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_rk4_fourth_order_on_smooth_road(name: str) -> None:
    """A road offset held from t = 0 (external road, zero rate): smooth forcing for t > 0,
    so the full nonlinear response over 1 s is smooth and RK4 must show order 4."""
    design = DESIGNS[name]
    r = (0.0, 0.05, 0.0, 0.03, 0.0)  # (t0, u_f0, du_f, u_r0, du_r)
    ref = _run(design, ROAD_EXTERNAL, r, 1.0, DT_REF)
    errors = [_state_error(_run(design, ROAD_EXTERNAL, r, 1.0, dt), ref) for dt in DTS]
    for order in _orders(errors):
        assert 3.5 <= order <= 4.5, (errors, _orders(errors))
