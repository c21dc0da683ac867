"""The PSO alone (no FMU): known optima of standard functions, determinism, bounds."""
from __future__ import annotations

import json

import numpy as np
import pytest

from optimizer.pso import ParticleSwarm, PSOSettings, SwarmState


def minimize(f, lower, upper, seed=0, **settings):
    swarm = ParticleSwarm(np.array(lower, float), np.array(upper, float), PSOSettings(**settings),
                          seed=seed)
    while not swarm.done:
        x = swarm.ask()
        swarm.tell(np.array([f(xi) for xi in x]))
    return swarm


def sphere(x):
    return float(np.sum(x ** 2))


def rosenbrock(x):
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rastrigin(x):
    return float(10.0 * x.size + np.sum(x ** 2 - 10.0 * np.cos(2.0 * np.pi * x)))


@pytest.mark.parametrize("seed", range(5))
def test_sphere_5d(seed):
    s = minimize(sphere, [-5] * 5, [5] * 5, seed, iterations=100)
    assert s.state.gbest_f < 1e-3
    assert np.all(np.abs(s.state.gbest_x) < 0.05)


@pytest.mark.parametrize("seed", range(5))
def test_rosenbrock_2d(seed):
    s = minimize(rosenbrock, [-2, -2], [2, 2], seed, iterations=150)
    np.testing.assert_allclose(s.state.gbest_x, [1.0, 1.0], atol=0.01)


@pytest.mark.parametrize("seed", range(5))
def test_rastrigin_2d_global_not_local(seed):
    # The nearest local minima are at |x| ~ 1 with f ~ 0.995: reaching f < 1e-3 means global.
    s = minimize(rastrigin, [-5.12, -5.12], [5.12, 5.12], seed, iterations=100)
    assert s.state.gbest_f < 1e-3


def test_optimum_on_the_boundary_is_reached_exactly():
    # Unconstrained optimum (3, -4, 0.5) lies outside the box in two coordinates.
    target = np.array([3.0, -4.0, 0.5])
    s = minimize(lambda x: float(np.sum((x - target) ** 2)), [-2] * 3, [2] * 3, 1, iterations=50)
    np.testing.assert_allclose(s.state.gbest_x, [2.0, -2.0, 0.5], atol=1e-4)
    assert s.state.gbest_x[0] == 2.0 and s.state.gbest_x[1] == -2.0


def test_positions_stay_in_bounds_and_velocity_is_clamped():
    lower, upper = np.array([0.0, 10.0]), np.array([1.0, 30.0])
    settings = PSOSettings(swarm_size=20, iterations=30, velocity_fraction=0.1)
    swarm = ParticleSwarm(lower, upper, settings, seed=4)
    first = True
    while not swarm.done:
        x = swarm.ask()
        assert np.all(x >= lower) and np.all(x <= upper)
        if not first:
            assert np.all(np.abs(swarm.state.v) <= 0.1 * (upper - lower) + 1e-15)
        first = False
        swarm.tell(np.array([-float(np.sum(xi)) for xi in x]))  # pushes against the upper bound


def test_evaluation_count_and_inertia_schedule():
    calls = []
    s = minimize(lambda x: calls.append(1) or sphere(x), [-1], [1], swarm_size=30, iterations=50)
    assert len(calls) == 30 * 51  # the paper campaign: 1530 evaluations
    cfg = s.settings
    assert cfg.inertia(0) == pytest.approx(0.9) and cfg.inertia(50) == pytest.approx(0.4)
    assert cfg.inertia(25) == pytest.approx(0.65)


def test_same_seed_same_run_different_seed_different_run():
    a = minimize(rosenbrock, [-2, -2], [2, 2], seed=7, iterations=20)
    b = minimize(rosenbrock, [-2, -2], [2, 2], seed=7, iterations=20)
    c = minimize(rosenbrock, [-2, -2], [2, 2], seed=8, iterations=20)
    assert np.array_equal(a.state.gbest_x, b.state.gbest_x) and a.state.gbest_f == b.state.gbest_f
    assert not np.array_equal(a.state.gbest_x, c.state.gbest_x)


def test_state_round_trip_through_json_continues_identically():
    f = rastrigin
    full = minimize(f, [-5, -5], [5, 5], seed=3, iterations=30)
    part = ParticleSwarm(np.array([-5.0, -5.0]), np.array([5.0, 5.0]),
                         PSOSettings(iterations=30), seed=3)
    for _ in range(12):
        x = part.ask()
        part.tell(np.array([f(xi) for xi in x]))
    saved = json.loads(json.dumps(part.state.to_json()))
    resumed = ParticleSwarm(np.array([-5.0, -5.0]), np.array([5.0, 5.0]),
                            PSOSettings(iterations=30), seed=3, state=SwarmState.from_json(saved))
    while not resumed.done:
        x = resumed.ask()
        resumed.tell(np.array([f(xi) for xi in x]))
    assert np.array_equal(resumed.state.gbest_x, full.state.gbest_x)
    assert np.array_equal(resumed.state.x, full.state.x)


def test_failed_evaluations_never_become_best():
    def f(x):
        return np.inf if x[0] < 0 else float(x[0] ** 2)
    s = minimize(f, [-1], [1], seed=0, iterations=10)
    assert np.isfinite(s.state.gbest_f) and s.state.gbest_x[0] >= 0


@pytest.mark.parametrize("field,value", [("swarm_size", 0), ("iterations", -1), ("w_min", 2.0),
                                         ("c1", -0.1), ("velocity_fraction", 0.0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"pso.{field}"):
        PSOSettings(**{field: value})


def test_bad_bounds():
    with pytest.raises(ValueError, match="lower 2 must be < upper 1"):
        ParticleSwarm(np.array([0.0, 2.0]), np.array([1.0, 1.0]))


def test_best_is_the_lowest_value_told_and_its_position():
    swarm = ParticleSwarm([-1.0, -1.0], [1.0, 1.0], PSOSettings(swarm_size=6, iterations=4), seed=3)
    with pytest.raises(RuntimeError, match="before the first tell"):
        swarm.best
    seen = []
    while not swarm.done:
        x = swarm.ask()
        f = [float(np.sum((p - 0.3) ** 2)) for p in x]
        seen += zip(f, map(tuple, x))
        swarm.tell(f)
        f_low, x_low = min(seen)
        x_best, f_best = swarm.best
        assert f_best == f_low and tuple(x_best) == x_low
    x_best[0] = 99.0  # a copy: the caller cannot move the swarm's best
    assert swarm.best[0][0] != 99.0
