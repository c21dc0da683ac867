"""The study algorithms on problems with known answers: Pareto fronts, Sobol indices, sweeps.

ZDT1's front is f2 = 1 - sqrt(f1) on [0, 1], so its hypervolume to the reference point
(1.1, 1.1) is integral_0^1 (1.1 - (1 - sqrt f1)) df1 + 0.1 * 1.1 = 0.1 + 2/3 + 0.11.
BNH (Binh and Korn, two constraints) is compared with pymoo's own analytic front. The
Ishigami function's indices are analytic (a = 7, b = 0.1).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from optimizer.pareto import ParetoSearch, ParetoSettings, hypervolume, knee
from optimizer.sensitivity import SobolSettings, SobolSampler
from optimizer.sweep import Sweep, SweepSettings

ZDT1_HV = (0.1 + 2.0 / 3.0) + 0.1 * 1.1


def zdt1(X):
    f1 = X[:, 0]
    g = 1.0 + 9.0 * X[:, 1:].sum(axis=1) / (X.shape[1] - 1)
    return np.stack([f1, g * (1.0 - np.sqrt(f1 / g))], axis=1)


def bnh(X):
    x, y = X[:, 0], X[:, 1]
    F = np.stack([4 * x ** 2 + 4 * y ** 2, (x - 5) ** 2 + (y - 5) ** 2], axis=1)
    G = np.stack([(x - 5) ** 2 + y ** 2 - 25, 7.7 - (x - 8) ** 2 - (y + 3) ** 2], axis=1)
    return F, G


def run(search, fn, constrained=False):
    while not search.done:
        X = search.ask()
        if constrained:
            search.tell(*fn(X))
        else:
            search.tell(fn(X))
    return search


def test_zdt1_hypervolume_within_one_percent_of_the_analytic_front():
    # budget: 100 x 250 = 25,000 evaluations
    search = run(ParetoSearch(np.zeros(30), np.ones(30), 2,
                              settings=ParetoSettings(population=100, generations=250), seed=1), zdt1)
    _, F = search.front()
    hv = hypervolume(F, [1.1, 1.1])
    assert abs(hv - ZDT1_HV) / ZDT1_HV < 0.01, (hv, ZDT1_HV)


def test_constrained_front_within_one_percent_of_the_known_one():
    from pymoo.problems import get_problem
    reference_front = get_problem("bnh").pareto_front()
    ref = [140.0, 50.0]
    search = run(ParetoSearch([0, 0], [5, 3], 2, n_constr=2,
                              settings=ParetoSettings(population=100, generations=100), seed=2),
                 bnh, constrained=True)
    X, F = search.front()
    _, G = bnh(X)
    assert np.all(G <= 1e-9), "the front holds infeasible designs"
    hv, hv_ref = hypervolume(F, ref), hypervolume(reference_front, ref)
    assert abs(hv - hv_ref) / hv_ref < 0.01, (hv, hv_ref)


def test_failed_evaluations_never_enter_the_front():
    def flaky(X):
        F = zdt1(X)
        F[X[:, 0] < 0.3] = np.inf  # a third of the box "crashes"
        return F
    search = run(ParetoSearch(np.zeros(5), np.ones(5), 2,
                              settings=ParetoSettings(population=20, generations=10), seed=3), flaky)
    X, F = search.front()
    assert len(F) and np.all(np.isfinite(F)) and np.all(X[:, 0] >= 0.3)


def test_pareto_resume_and_any_evaluation_order_are_bit_identical():
    settings = ParetoSettings(population=12, generations=6)
    whole = run(ParetoSearch(np.zeros(4), np.ones(4), 2, settings=settings, seed=5), zdt1)
    part = ParetoSearch(np.zeros(4), np.ones(4), 2, settings=settings, seed=5)
    recorded = []
    for _ in range(3):
        X = part.ask()
        recorded.append((X, zdt1(X)))
        part.tell(recorded[-1][1])
    # A resume is a fresh search of the same seed told the recorded generations again.
    resumed = ParetoSearch(np.zeros(4), np.ones(4), 2, settings=settings, seed=5)
    for X, F in recorded:
        assert np.array_equal(resumed.ask(), X)
        resumed.tell(F)
    while not resumed.done:
        X = resumed.ask()
        order = np.arange(len(X))[::-1]  # workers finish in another order; results put back
        F = np.empty((len(X), 2))
        F[order] = zdt1(X[order])
        resumed.tell(F)
    assert np.array_equal(whole.front()[1], resumed.front()[1])
    assert np.array_equal(whole.front()[0], resumed.front()[0])
    other = run(ParetoSearch(np.zeros(4), np.ones(4), 2, settings=settings, seed=6), zdt1)
    assert not np.array_equal(whole.front()[0], other.front()[0])


def test_knee_is_the_compromise_of_a_convex_front():
    f1 = np.linspace(0, 1, 101)
    F = np.stack([f1, 1 - np.sqrt(f1)], axis=1)
    i = knee(F)
    # nearest the ideal point (0, 0) of 1 - sqrt(f1): minimize f1^2 + (1 - sqrt f1)^2
    expected = np.argmin(f1 ** 2 + (1 - np.sqrt(f1)) ** 2)
    assert i == expected and 0.1 < f1[i] < 0.6


def ishigami(X, a=7.0, b=0.1):
    return np.sin(X[:, 0]) + a * np.sin(X[:, 1]) ** 2 + b * X[:, 2] ** 4 * np.sin(X[:, 0])


def ishigami_indices(a=7.0, b=0.1):
    """Analytic first-order and total indices of the Ishigami function."""
    pi = math.pi
    v1 = 0.5 * (1 + b * pi ** 4 / 5) ** 2
    v2 = a ** 2 / 8
    v13 = b ** 2 * pi ** 8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v


def test_sobol_indices_of_ishigami_within_their_confidence_intervals():
    S1, ST = ishigami_indices()
    assert np.allclose(S1, [0.314, 0.442, 0.0], atol=1e-3)
    assert np.allclose(ST, [0.558, 0.442, 0.244], atol=1e-3)
    study = SobolSampler(["x1", "x2", "x3"], [-math.pi] * 3, [math.pi] * 3,
                       SobolSettings(base=2 ** 13, batch=5000), seed=11)
    while not study.done:
        study.tell(ishigami(study.ask()))
    (r,) = study.analyze()
    assert np.all(np.abs(r.S1 - S1) <= r.S1_conf), (r.S1, r.S1_conf)
    assert np.all(np.abs(r.ST - ST) <= r.ST_conf), (r.ST, r.ST_conf)
    assert np.all(r.S1_conf < 0.05)  # the intervals are informative, not wide enough to pass anything


def test_sobol_with_failures_reports_nan_and_the_count():
    study = SobolSampler(["a", "b"], [0, 0], [1, 1], SobolSettings(base=8, batch=100), seed=0)
    X = study.ask()
    Y = np.stack([X[:, 0], np.where(X[:, 1] > 0.5, np.inf, X[:, 1])], axis=1)
    study.tell(Y)
    good, bad = study.analyze()
    assert np.all(np.isfinite(good.S1)) and bad.failures > 0 and np.all(np.isnan(bad.ST))


@pytest.mark.parametrize("kind", ["lhs", "sobol", "grid"])
def test_sweep_points_cover_the_box(kind):
    lower, upper = np.array([1.0, 10.0]), np.array([2.0, 30.0])
    sweep = Sweep(lower, upper, SweepSettings(kind=kind, points=16, batch=7), seed=4)
    while not sweep.done:
        X = sweep.ask()
        sweep.tell(X.sum(axis=1))
    table = sweep.table()
    n = 16 * 16 if kind == "grid" else 16
    assert table.shape == (n, 3)
    assert np.all(table[:, :2] >= lower) and np.all(table[:, :2] <= upper)
    assert np.array_equal(table[:, 2], table[:, 0] + table[:, 1])
    if kind == "lhs":  # one point in each of the 16 strata of every variable
        for j in range(2):
            strata = np.floor((table[:, j] - lower[j]) / (upper[j] - lower[j]) * 16)
            assert sorted(strata) == list(range(16))


# -- scenario combination rules, on hand-made numbers ----------------------------------------

from optimizer.scenarios import Combine, Scenario, check_unique  # noqa: E402

ROADS = [Scenario("B_20", weight=1.0, parameters={"road": 2, "road_class": 2, "V": 20.0}),
         Scenario("C_20", weight=3.0, parameters={"road": 2, "road_class": 3, "V": 20.0})]


def test_weighted_mean_max_and_named_scenario():
    values = {"B_20": 0.4, "C_20": 0.8}
    assert Combine("mean").apply(values, ROADS) == pytest.approx((1 * 0.4 + 3 * 0.8) / 4)
    assert Combine("max").apply(values, ROADS) == 0.8
    assert Combine("B_20").apply(values, ROADS) == 0.4


def test_a_failure_in_a_read_scenario_makes_the_design_infeasible():
    values = {"B_20": 0.4, "C_20": float("nan")}
    assert Combine("mean").apply(values, ROADS) == math.inf
    assert Combine("max").apply(values, ROADS) == math.inf
    assert Combine("B_20").apply(values, ROADS) == 0.4  # the rule reads B_20 only


def test_scenario_and_rule_errors_name_the_field():
    with pytest.raises(ValueError, match=r"scenarios\.x\.weight = 0 must be > 0"):
        Scenario("x", weight=0)
    with pytest.raises(ValueError, match=r"objective\.terms\[0\]\.combine = 'D_20' must be one of mean, max, B_20, C_20"):
        Combine("D_20").check(ROADS, "objective.terms[0]")
    with pytest.raises(ValueError, match="used twice"):
        check_unique([ROADS[0], ROADS[0]])


def _brute_force_front(F: np.ndarray) -> np.ndarray:
    """Indices of the rows of ``F`` that no other row dominates (minimized), by pairs."""
    return np.array([i for i, a in enumerate(F)
                     if not any(np.all(b <= a) and np.any(b < a) for b in F)], dtype=int)


def test_the_front_is_every_feasible_non_dominated_design_evaluated():
    # A small population over many generations: NSGA-II's first rank soon outgrows it and
    # crowding drops members, so its final population is not the set found; the front is.
    told_X, told_F, told_G = [], [], []
    search = ParetoSearch([0, 0], [5, 3], 2, n_constr=2,
                          settings=ParetoSettings(population=12, generations=40), seed=4)
    hv = []
    while not search.done:
        X = search.ask()
        F, G = bnh(X)
        search.tell(F, G)
        told_X.append(X), told_F.append(F), told_G.append(G)
        hv.append(hypervolume(search.front()[1], [140.0, 50.0]))
    X, F, G = np.vstack(told_X), np.vstack(told_F), np.vstack(told_G)
    ok = np.all(G <= 0, axis=1)
    X, F = X[ok], F[ok]
    expected = {tuple(x) for x in X[_brute_force_front(F)]}
    front_X, front_F = search.front()
    assert {tuple(x) for x in front_X} == expected
    assert len(front_X) == len(expected) > 12  # more than one population holds
    assert np.array_equal(front_F, bnh(front_X)[0])
    assert all(b >= a for a, b in zip(hv, hv[1:]))  # an archive's hypervolume never falls


def test_a_reduction_is_given_for_magnitudes_only():
    from optimizer.report import reduction
    assert reduction(0.5, 2.0) == 75.0
    assert reduction(3.0, 2.0) == -50.0          # worse: a negative reduction
    assert reduction(0.0, 2.0) == 100.0
    assert reduction(890.0, -120.0) is None       # a minimum tire force, signed
    assert reduction(-4598.0, -120.0) is None
    assert reduction(-1.0, 2.0) is None
    assert reduction(1.0, 0.0) is None


def test_units_come_from_the_fmus_variables_and_follow_every_key():
    from types import SimpleNamespace as V
    from optimizer.objective import Measure
    from optimizer.units import labelled, unit_of, units
    variables = {"k_sf": V(unit="N/m", declaredType=None), "a_p_w": V(unit="m/s2", declaredType=None),
                 "DLC_r": V(unit="1", declaredType=None),
                 "F_tire_r_min": V(unit=None, declaredType=V(unit="N"))}
    table = units(["k_sf"], [Measure("a_p_w", "rms"), Measure("DLC_r", "final"),
                             Measure("F_tire_r_min", "final"), Measure("nowhere", "max")], variables)
    assert table == {"k_sf": "N/m", "a_p_w_rms": "m/s2", "F_tire_r_min_final": "N"}
    assert unit_of("C20_light.a_p_w_rms", table) == "m/s2"
    assert unit_of("a_p_w_rms[mean]", table) == "m/s2"
    assert labelled("DLC_r_final[max]", table) == "DLC_r_final[max]"  # dimensionless
    assert labelled("k_sf", table) == "k_sf (N/m)"
