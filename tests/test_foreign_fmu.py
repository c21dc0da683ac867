"""The optimizer on an FMU that is not ours: another model, other names, no running peaks.

A damped oscillator ``m x'' + c x' + k x = 0``, ``x(0) = 1``, built here with pythonfmu. Its
only output is ``x``, so the plant samples it and reduces it itself. Minimizing the RMS of
``x`` over a long horizon minimizes the integral of ``x**2``, whose minimizer over ``c`` we
get independently from the Lyapunov equation (scipy), not from the FMU.
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import minimize_scalar

from optimizer import config, run_campaign

SLAVE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class Oscillator(Fmi2Slave):
        description = "m x'' + c x' + k x = 0, x(0) = 1 (test FMU)"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.m, self.k, self.c, self.x, self.v = 1.0, 1.0, 0.5, 1.0, 0.0
            for name, unit in (("m", "kg"), ("k", "N/m"), ("c", "N.s/m")):
                self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                            variability=Fmi2Variability.fixed))
            self.register_variable(Real("x", causality=Fmi2Causality.output))
            # Named like a running maximum, but it is not one: |x| at the end of the last
            # step. Nothing may read it as max(x) unless a config says so.
            self.x_max = 0.0
            self.register_variable(Real("x_max", causality=Fmi2Causality.output))

        def do_step(self, t, h):
            n = max(1, round(h / 1e-3))
            dt = h / n
            f = lambda x, v: (v, -(self.c * v + self.k * x) / self.m)
            for _ in range(n):  # RK4
                a1 = f(self.x, self.v)
                a2 = f(self.x + dt / 2 * a1[0], self.v + dt / 2 * a1[1])
                a3 = f(self.x + dt / 2 * a2[0], self.v + dt / 2 * a2[1])
                a4 = f(self.x + dt * a3[0], self.v + dt * a3[1])
                self.x += dt / 6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
                self.v += dt / 6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
                self.x_max = abs(self.x)
            return True
''')


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory):
    from pythonfmu import FmuBuilder
    src = tmp_path_factory.mktemp("osc_src") / "Oscillator.py"
    src.write_text(SLAVE)
    return FmuBuilder.build_FMU(src, dest=tmp_path_factory.mktemp("osc"))


def ise_optimal_damping(m: float, k: float) -> float:
    """argmin over c of the integral of x**2 for x(0) = 1, v(0) = 0 (Lyapunov equation)."""
    def ise(c):
        a = np.array([[0.0, 1.0], [-k / m, -c / m]])
        p = solve_continuous_lyapunov(a.T, -np.diag([1.0, 0.0]))
        return p[0, 0]
    return minimize_scalar(ise, bounds=(0.05, 10.0), method="bounded", options={"xatol": 1e-8}).x


def test_campaign_on_a_foreign_fmu_finds_the_analytic_optimum(oscillator, tmp_path):
    cfg = config.from_dict({
        "name": "oscillator",
        "fmu": {"path": str(oscillator), "stop_time": 40.0, "output_interval": 0.01,
                "parameters": {"m": 1.0, "k": 4.0}},
        "design": {"c": [0.1, 10.0]},
        "objective": {"terms": [{"output": "x", "reduction": "rms", "weight": 1.0}]},
        "pso": {"swarm_size": 8, "iterations": 12},
        "run": {"seed": 1, "workers": 1, "out": str(tmp_path)},
    })
    result = run_campaign(cfg, progress=False)
    c_star = ise_optimal_damping(1.0, 4.0)
    assert c_star == pytest.approx(math.sqrt(4.0), rel=1e-5)   # c* = sqrt(k m)
    assert result.best.design["c"] == pytest.approx(c_star, rel=0.02)
    assert set(result.best.metrics) == {"x_rms"} and result.failed_count == 0
    assert (result.run_dir / "report.md").exists()


def test_an_output_named_like_a_running_max_is_not_read_as_one(oscillator, tmp_path):
    # max(x) over the horizon is x(0) = 1 (a damped oscillator released from rest at x = 1);
    # the FMU's output x_max is something else (|x(20 s)| <= exp(-0.1 / 2 * 20) = 0.37).
    base = {
        "name": "oscillator",
        "fmu": {"path": str(oscillator), "stop_time": 20.0, "output_interval": 0.01,
                "parameters": {"m": 1.0, "k": 4.0}},
        "design": {"c": [0.1, 10.0]},
        "pso": {"swarm_size": 2, "iterations": 0},
        "run": {"seed": 1, "workers": 1, "out": str(tmp_path)},
    }
    guessed = config.from_dict({**base, "objective": {
        "terms": [{"output": "x", "reduction": "max", "weight": 1.0}]}})
    result = run_campaign(guessed, progress=False)
    assert result.best.metrics["x_max"] == 1.0
    # Declared, the FMU's output is read (and here it is not the maximum of x).
    declared = config.from_dict({**base, "objective": {
        "terms": [{"output": "x", "reduction": "max", "weight": 1.0, "running_output": "x_max"}]}})
    result = run_campaign(declared, progress=False)
    assert result.best.metrics["x_max"] < 0.5


def test_simulate_any_fmu_and_any_of_its_parameters(oscillator, tmp_path):
    # c = 2 sqrt(k m) = 4 is critical damping: x(t) = (1 + 2 t) exp(-2 t) for x(0) = 1.
    import os
    import subprocess
    import sys
    from pathlib import Path
    study = tmp_path / "osc.toml"
    study.write_text(textwrap.dedent(f'''
        name = "oscillator"
        [fmu]
        path = "{oscillator}"
        stop_time = 40.0
        output_interval = 0.01
        [fmu.parameters]
        m = 1.0
        [design]
        c = [0.1, 10.0]
        [objective]
        terms = [{{ output = "x", reduction = "rms", weight = 1.0 }}]
    '''))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    p = subprocess.run([sys.executable, "-m", "optimizer", "simulate", str(study), "c=4", "k=4"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    values = {line.split()[0]: float(line.split()[1]) for line in p.stdout.splitlines()}
    t = np.arange(4001) * 0.01
    x = (1 + 2 * t) * np.exp(-2 * t)
    assert values["k"] == 4.0 and values["c"] == 4.0
    # simulate prints 6 significant digits
    assert values["x_rms"] == pytest.approx(math.sqrt(np.mean(x ** 2)), rel=5e-6)


def test_simulate_fails_when_a_measure_of_the_config_is_not_finite(oscillator, tmp_path, capsys):
    # k = -1e6: x grows like exp(1000 t) and overflows; the config's x_rms is not finite
    from optimizer.__main__ import main
    study = tmp_path / "osc.toml"
    study.write_text(textwrap.dedent(f'''
        name = "oscillator"
        [fmu]
        path = "{oscillator}"
        stop_time = 2.0
        output_interval = 0.01
        [design]
        c = [0.1, 10.0]
        [objective]
        terms = [{{ output = "x", reduction = "rms", weight = 1.0 }}]
    '''))
    assert main(["simulate", str(study), "c=0.5", "k=-1e6"]) == 1
    failed = capsys.readouterr().out.splitlines()[-1]
    assert failed.startswith("simulation failed (nonfinite): non-finite x_rms"), failed
