"""The optimizer on an FMU that is not ours: another model, other names, no running peaks.

A damped oscillator ``m x'' + c x' + k x = 0``, ``x(0) = 1`` (tests/fmus/Oscillator.py, built by
pythonfmu). Its only output is ``x``, so the plant samples it and reduces it itself. Minimizing
the RMS of ``x`` over a long horizon minimizes the integral of ``x**2``, whose minimizer over
``c`` we get independently from the Lyapunov equation (scipy), not from the FMU.
"""
from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import minimize_scalar

from optimizer import config, run_campaign

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def oscillator(test_fmus):
    return test_fmus["Oscillator"]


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
    # the FMU declares no units: result.json says so with an empty table, not a missing key
    assert json.loads((result.run_dir / "result.json").read_text())["units"] == {}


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
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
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


# -- FMUs written in C (tests/fmus, built by the test_fmus fixture) -------------------------
#
# The truth is computed here, independently of the FMUs: the integral of x**2 of the damped
# oscillator m x'' + c x' + k x = 0, x(0) = 1, x'(0) = 0, over [0, T] from the Lyapunov
# equation and the matrix exponential, and the lag's x(T) in closed form.

def ise(m: float, k: float, c: float, horizon: float) -> float:
    """The integral of x**2 over [0, horizon] for x(0) = 1, x'(0) = 0."""
    from scipy.linalg import expm
    a = np.array([[0.0, 1.0], [-k / m, -c / m]])
    p = solve_continuous_lyapunov(a.T, -np.diag([1.0, 0.0]))
    e = expm(a * horizon)
    return float((p - e.T @ p @ e)[0, 0])


def run_cli(*args: str, env: dict | None = None, timeout: float = 300):
    import os
    import subprocess
    import sys
    from pathlib import Path
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2]), **(env or {})}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          timeout=timeout)


def printed(stdout: str) -> dict[str, str]:
    """``name value [unit]`` lines of simulate."""
    return {line.split()[0]: line.split()[1] for line in stdout.splitlines()
            if len(line.split()) in (2, 3)}


def early_config(fmu, tmp_path, **extra) -> dict:
    return {
        "name": "early",
        "fmu": {"path": str(fmu), "stop_time": 20.0, "parameters": {"k": 4.0}},
        "design": {"c": [0.3, 8.0]},
        "objective": {"terms": [{"output": "ise", "reduction": "final", "weight": 1.0,
                                 "running_output": "ise"}]},
        "pso": {"swarm_size": 8, "iterations": 12},
        "run": {"seed": 2, "workers": 1, "out": str(tmp_path)},
        **extra,
    }


def test_an_fmu_that_reads_values_only_before_initialization_gets_them(test_fmus, tmp_path):
    # The early FMU uses a value only if it was set before enterInitializationMode (as
    # Hopsan's FMUs): set later, a fresh instance runs its defaults and a reset one the
    # previous design's, and the campaign reports another design's F.
    result = run_campaign(config.from_dict(early_config(test_fmus["early"], tmp_path)),
                          progress=False)
    c_star = minimize_scalar(lambda c: ise(1.0, 4.0, c, 20.0), bounds=(0.3, 8.0),
                             method="bounded", options={"xatol": 1e-9}).x
    assert c_star == pytest.approx(2.0, rel=1e-6)   # c* = sqrt(k m) on a long horizon
    assert result.best.design["c"] == pytest.approx(c_star, rel=0.02)
    # F is the FMU's ise at the best design: the truth at that design (RK4 at 1 ms)
    assert result.best.objective == pytest.approx(ise(1.0, 4.0, result.best.design["c"], 20.0),
                                                  rel=1e-9)
    assert result.failed_count == 0
    # one design through simulate, k as a parameter: what fmpy gives (it sets values early)
    p = run_cli("-m", "optimizer", "simulate", "--fmu", str(test_fmus["early"]), "k=4", "c=2",
                "stop_time=20")
    assert p.returncode == 0, p.stderr
    assert float(printed(p.stdout)["ise"]) == pytest.approx(ise(1.0, 4.0, 2.0, 20.0), rel=1e-5)


def test_serial_and_parallel_runs_agree_on_the_early_fmu(test_fmus, tmp_path):
    # Values that reach the FMU one run late make a score depend on which design the worker
    # ran before: serial and two-worker runs then disagree.
    runs = []
    for executor, workers in (("serial", 1), ("local", 2)):
        d = early_config(test_fmus["early"], tmp_path / executor)
        d["run"].update(executor=executor, workers=workers)
        d["pso"] = {"swarm_size": 6, "iterations": 4}
        runs.append(run_campaign(config.from_dict(d), progress=False))
    serial, local = runs
    assert serial.best.design == local.best.design
    assert serial.best.objective == local.best.objective
    assert serial.history == local.history


def test_the_plant_refuses_an_fmu_that_does_not_hold_a_value_it_was_given(test_fmus, monkeypatch):
    # Set in Initialization Mode (too late for this FMU), k reads back as its default: the
    # read-back after initialization refuses the FMU in one line before any design runs.
    from optimizer import plant as plant_mod
    from optimizer.objective import Measure
    from optimizer.plant import FmuPlant, PlantError, PlantSpec
    monkeypatch.setattr(plant_mod, "_before", lambda v: False)
    spec = PlantSpec(str(test_fmus["early"]), ("c",), (Measure("ise", "final", "ise"),),
                     parameters=(("k", 4.0),), stop_time=1.0)
    with pytest.raises(PlantError, match=r"is refused: k = 4.0 set in Initialization Mode reads "
                                         r"1.0 after initialization"):
        FmuPlant(spec)
    # a design variable alone: the start probe holds (c at its start value), and every
    # evaluation reads its values back and fails with the reason
    with FmuPlant(PlantSpec(spec.fmu_path, ("c",), spec.measures, stop_time=1.0)) as plant:
        first, second = plant.evaluate([2.0]), plant.evaluate([3.0])
    assert first.status == "fmu_error" and first.reason == (
        "the FMU is unfit: c = 2.0 set in Initialization Mode reads 0.5 after initialization "
        "(the FMU ignores or replaces values set where FMI allows it)")
    # (a refused evaluation leaves a fresh instance: the defaults again)
    assert "c = 3.0 set in Initialization Mode reads 0.5" in second.reason


def test_simulate_another_fmu_without_a_config_runs_its_defaults(test_fmus):
    # no config: the FMU's own defaults (m = 1, k = 1, c = 0.5) over its DefaultExperiment (20 s)
    p = run_cli("-m", "optimizer", "simulate", "--fmu", str(test_fmus["early"]))
    assert p.returncode == 0, p.stderr
    values = printed(p.stdout)
    assert float(values["stop_time"]) == 20.0
    assert float(values["ise"]) == pytest.approx(ise(1.0, 1.0, 0.5, 20.0), rel=1e-5)
    assert "F" not in values   # no objective, no F


def test_a_sensitivity_study_without_baseline_prints_its_indices(test_fmus, tmp_path):
    study = tmp_path / "sens.toml"
    study.write_text(textwrap.dedent(f'''
        name = "early-sensitivity"
        [fmu]
        path = "{test_fmus["early"]}"
        stop_time = 20.0
        [design]
        c = [0.3, 8.0]
        k = [1.0, 8.0]
        [objective]
        terms = [{{ output = "ise", reduction = "final", weight = 1.0, running_output = "ise" }}]
        [study]
        kind = "sensitivity"
        [sensitivity]
        base = 4
        [run]
        workers = 1
        out = "{tmp_path}"
    '''))
    p = run_cli("-m", "optimizer", "run", str(study), "--quiet")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert "ST of ise_final: " in p.stdout and "16 evaluations" in p.stdout


TYPED_FIXED = {"on": True, "u": 2.0, "r": 1.0, "mode": 2, "tag": "abc", "blob": "0a0b0c",
               "i8": -3, "u8": 200, "i16": -300, "u16": 60000, "i32": -70000,
               "u32": 4000000000, "i64": -2 ** 40, "u64": 2 ** 62}


def typed_config(fmu, tmp_path, **extra) -> dict:
    return {
        "name": "typed",
        "fmu": {"path": str(fmu), "stop_time": 10.0, "output_interval": 0.01,
                "parameters": dict(TYPED_FIXED)},
        "design": {"a": [0.5, 5.0], "n": [0.0, 10.0]},
        "objective": {"terms": [
            {"output": "err", "reduction": "final", "weight": 1.0, "running_output": "err"},
            {"output": "dev", "reduction": "final", "weight": 1.0, "running_output": "dev"}]},
        "pso": {"swarm_size": 16, "iterations": 30},
        "run": {"seed": 3, "workers": 1, "out": str(tmp_path)},
        **extra,
    }


def test_every_fmi3_scalar_type_as_fixed_value_measure_and_design_variable(test_fmus, tmp_path):
    # a: Float32 design variable, n: Int32 design variable (rounded to the nearest integer);
    # Boolean, Float32 input, Enumeration, String, Binary and every sized integer as fixed
    # values; Float32 and Int32 outputs as measures, sampled Float32 and Int64 ones reported.
    cfg = config.from_dict(typed_config(test_fmus["typed"], tmp_path, report={"measures": [
        {"output": "x", "reduction": "max"}, {"output": "int_sum", "reduction": "final"},
        {"output": "tag_len", "reduction": "final"}, {"output": "blob_len", "reduction": "final"}]}))
    result = run_campaign(cfg, progress=False)
    # x(T) = (u / a) (1 - exp(-a T)) = r: a* just below u / r = 2
    from scipy.optimize import brentq
    a_star = brentq(lambda a: 2.0 / a * (1 - math.exp(-10.0 * a)) - 1.0, 1.0, 3.0, xtol=1e-14)
    best = result.best
    assert best.design["a"] == pytest.approx(a_star, rel=1e-3)
    assert math.floor(best.design["n"] + 0.5) == 3   # dev = (n - 3)^2 = 0 only at n = 3
    assert best.metrics["dev_final"] == 0.0
    # err = |x(T) - r| (mode 2) at the a the FMU was given: a in single precision
    a32 = float(np.float32(best.design["a"]))
    x_end = 2.0 / a32 * (1 - math.exp(-10.0 * a32))
    assert best.metrics["err_final"] == pytest.approx(abs(x_end - 1.0), abs=2e-7)
    total = sum(v for k, v in TYPED_FIXED.items() if k[0] in "iu" and k != "u")
    wrapped = (total + 2 ** 63) % 2 ** 64 - 2 ** 63   # Int64 output of a sum modulo 2^64
    assert best.metrics["int_sum_final"] == float(wrapped)
    assert best.metrics["tag_len_final"] == 3.0 and best.metrics["blob_len_final"] == 3.0
    assert best.metrics["x_max"] == pytest.approx(x_end, rel=1e-6)   # x rises to x(T)
    assert result.failed_count == 0


def test_scenario_values_of_any_type(test_fmus, tmp_path):
    from optimizer import campaign
    from optimizer.plant import FmuPlant
    d = typed_config(test_fmus["typed"], tmp_path)
    del d["fmu"]["parameters"]["on"]
    d["scenarios"] = [{"name": "off", "parameters": {"on": False, "tag": "x"}},
                      {"name": "on", "parameters": {"on": True, "u": 1.0, "mode": 1, "i8": 5}}]
    spec, _ = campaign.check(config.from_dict(d), test_fmus["typed"])
    with FmuPlant(spec) as plant:
        off, on = plant.evaluate([2.0, 3.0], 0), plant.evaluate([2.0, 3.0], 1)
    assert off.ok and on.ok
    assert off.metrics["err_final"] == 1.0        # x stays 0: |0 - 1| (mode 2, [fmu]'s)
    x_end = 0.5 * (1 - math.exp(-20.0))           # u / a (1 - exp(-a T)), squared error
    assert on.metrics["err_final"] == pytest.approx((x_end - 1.0) ** 2, rel=1e-6)


def test_simulate_sets_any_type_by_name(test_fmus):
    p = run_cli("-m", "optimizer", "simulate", "--fmu", str(test_fmus["typed"]), "on=true", "u=2",
                "a=2", "tag=hello", "n=5", "i8=-7", "u64=9")
    assert p.returncode == 0, p.stderr
    values = printed(p.stdout)
    assert values["on"] == "true" and values["tag"] == "hello"
    x_end = 1 - math.exp(-20.0)   # stop time 10 s: the DefaultExperiment's
    assert float(values["x"]) == pytest.approx(float(np.float32(x_end)), rel=1e-6)
    assert float(values["dev"]) == 4.0 and float(values["int_sum"]) == 2.0
    assert float(values["tag_len"]) == 5.0
    # FMI 2.0: Boolean, Integer and String parameters of the early FMU (flip starts at -x0)
    p = run_cli("-m", "optimizer", "simulate", "--fmu", str(test_fmus["early"]), "flip=true",
                "substeps=3", "label=hello", "k=4", "c=2")
    assert p.returncode == 0, p.stderr
    values = printed(p.stdout)
    from scipy.linalg import expm
    x_end = -(expm(np.array([[0.0, 1.0], [-4.0, -2.0]]) * 20.0) @ [1.0, 0.0])[0]
    assert values["flip"] == "true" and float(values["label_len"]) == 5.0
    assert float(values["x"]) == pytest.approx(x_end, abs=1e-12) and x_end > 0
    p = run_cli("-m", "optimizer", "simulate", "--fmu", str(test_fmus["typed"]), "on=maybe")
    assert p.returncode == 2 and p.stderr.strip() == "error: simulate: on = 'maybe' is not a valid Boolean"


@pytest.mark.parametrize("change,message", [
    (lambda c: (c["fmu"]["parameters"].pop("on"), c["design"].update(on=[0.0, 1.0])),
     "design: 'on' is parameter, Boolean; a design variable is a parameter or input of type "
     "Float64, Float32 or an integer type (rounded to the nearest integer)"),
    (lambda c: c["design"].update(n=[0.0, 20.0]),
     "design.n: bounds [0, 20] leave the FMU's range [0, 10]"),
    (lambda c: c["fmu"]["parameters"].update(on=1.5),
     "fmu.parameters.on = 1.5 must be true or false (the FMU's on is Boolean)"),
    (lambda c: c["fmu"]["parameters"].update(i8=200),
     "fmu.parameters.i8 = 200 is outside the FMU's range [-128, 127]"),
    (lambda c: c["fmu"]["parameters"].update(blob="xyz"),
     "fmu.parameters.blob = 'xyz' must be a string of hexadecimal digits (the FMU's blob is Binary)"),
    (lambda c: c["fmu"]["parameters"].update(x=1.0),
     "fmu.parameters: 'x' cannot be set (it is output, Float32; settable: parameters and inputs "
     "of every scalar type but Clock)"),
    (lambda c: c["objective"]["terms"].append({"output": "tag", "reduction": "final", "weight": 1.0}),
     "objective: output of measure tag_final: 'tag' is String; signals are numeric variables "
     "(Float64, Float32, Int8..UInt64, FMI 2.0 Real and Integer)"),
])
def test_what_cannot_apply_is_refused_in_one_line_before_anything_runs(test_fmus, tmp_path, change,
                                                                       message):
    from optimizer import campaign
    from optimizer.config import ConfigError
    d = typed_config(test_fmus["typed"], tmp_path)
    change(d)
    with pytest.raises(ConfigError) as refused:
        campaign.check(config.from_dict(d), test_fmus["typed"])
    assert str(refused.value) == message


@pytest.mark.parametrize("change,message", [
    (lambda c: c["design"].update(A=[0.0, 1.0]),
     "design: 'A' is an FMI 3.0 array (Float64[2]); the plant sets and reads scalar variables "
     "only, so it cannot be a design variable"),
    (lambda c: c["fmu"]["parameters"].update(A=1.0),
     "fmu.parameters: 'A' is an FMI 3.0 array (Float64[2]); the plant sets and reads scalar "
     "variables only, so it cannot be a fixed value"),
    (lambda c: c["objective"]["terms"].append({"output": "xs", "reduction": "max", "weight": 1.0}),
     "objective: output of measure xs_max: 'xs' is an FMI 3.0 array (Float64[2]); the plant sets "
     "and reads scalar variables only, so it cannot be read as a signal"),
    (lambda c: c.update(report={"figures": [{"file": "xs.png", "title": "xs",
                                             "signals": [{"output": "xs", "label": "xs"}]}]}),
     "report.figures: 'xs' is an FMI 3.0 array (Float64[2]); the plant sets and reads scalar "
     "variables only, so it cannot be read as a signal"),
])
def test_fmi3_arrays_are_refused_before_anything_runs(test_fmus, tmp_path, change, message):
    # wherever an array is named (a Float64 parameter A[2], a Float64 output xs[2]), in a
    # config of nothing but Float64 scalars otherwise
    from optimizer import campaign
    from optimizer.config import ConfigError
    d = {"name": "arrays",
         "fmu": {"path": str(test_fmus["typed"]), "stop_time": 1.0, "parameters": {}},
         "design": {"r": [0.0, 2.0]},
         "objective": {"terms": [{"output": "x64", "reduction": "final", "weight": 1.0}]}}
    change(d)
    with pytest.raises(ConfigError) as refused:
        campaign.check(config.from_dict(d), test_fmus["typed"])
    assert str(refused.value) == message


def test_a_variable_step_fmu_gets_its_tolerance(test_fmus, tmp_path):
    # The adaptive FMU's solver runs to the tolerance given at set-up (its rtol shows it),
    # else to a coarse 1e-2. Its DefaultExperiment asks 1e-9; [fmu] tolerance overrides.
    from optimizer import campaign
    from optimizer.plant import FmuPlant
    d = {
        "name": "adaptive",
        "fmu": {"path": str(test_fmus["adaptive"]), "stop_time": 40.0, "output_interval": 0.5,
                "parameters": {"k": 4.0}},
        "design": {"c": [0.3, 8.0]},
        "objective": {"terms": [{"output": "ise", "reduction": "final", "weight": 1.0,
                                 "running_output": "ise"}]},
        "report": {"measures": [{"output": "rtol", "reduction": "final"}]},
    }
    truth = ise(1.0, 4.0, 2.0, 40.0)
    spec, _ = campaign.check(config.from_dict(d), test_fmus["adaptive"])
    with FmuPlant(spec) as plant:
        ev = plant.evaluate([2.0])
    assert ev.ok and ev.metrics["rtol_final"] == 1e-9
    assert ev.metrics["ise_final"] == pytest.approx(truth, rel=1e-8)
    d["fmu"]["tolerance"] = 1e-3
    spec, _ = campaign.check(config.from_dict(d), test_fmus["adaptive"])
    with FmuPlant(spec) as plant:
        ev = plant.evaluate([2.0])
    assert ev.ok and ev.metrics["rtol_final"] == 1e-3
    d["fmu"]["tolerance"] = 2.0
    with pytest.raises(config.ConfigError, match=r"^fmu.tolerance = 2.0 must be in \[0, 1\]$"):
        config.from_dict(d)


# -- python -m fmu_src validate --generic on the C FMUs ------------------------------------

def generic(path) -> dict:
    from fmu_src.validate import validate
    return {r.check: r for r in validate(path, echo=None, generic=True)}


def test_generic_validation_takes_the_time_after_a_step_within_rounding(test_fmus):
    # typed counts its time in 1 ms steps: after the step to 0.7 s it reports
    # 0.70000000000000007, one rounding unit off t + h, as the Reference FMUs do
    r = generic(test_fmus["typed"])["c-host-outputs"]
    assert r.status == "PASS", r.detail


def test_generic_validation_compares_a_restored_state_within_the_solver_tolerance(test_fmus):
    # adaptive's step size is not part of its FMU state: a continuation agrees to within
    # its tolerance, not bit for bit
    r = generic(test_fmus["adaptive"])["state-roundtrip (CS)"]
    assert r.status == "PASS", r.detail
    assert "outputs agree within" in r.detail and "<= 1e-08" in r.detail


def test_generic_validation_limits_each_check_and_leaves_no_files(test_fmus, tmp_path):
    # typed_endless's default experiment (1e8 s of 1 ms steps) never ends: the check is killed at
    # its limit, the others run, and nothing is left in the temporary folder
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    p = run_cli("-m", "fmu_src", "validate", "--generic", "--time-limit", "3",
                str(test_fmus["typed_endless"]),
                env={"TMPDIR": str(scratch)}, timeout=200)
    assert p.returncode == 1, p.stderr
    lines = {line.split(":")[0]: line for line in p.stdout.splitlines()}
    assert lines["FAIL c-host-outputs"].startswith("FAIL c-host-outputs: did not finish within 3 s")
    assert lines["PASS host-exit"] and lines["PASS fmpy-validate"]
    assert list(scratch.iterdir()) == []


def test_generic_validation_says_when_the_simulation_not_the_exit_failed(test_fmus):
    # adaptive_strict asks 1e-14 over its 3 s output interval: one doStep is too much work for it
    r = generic(test_fmus["adaptive_strict"])["host-exit"]
    assert r.status == "FAIL"
    assert r.detail.startswith("fmpy.simulate_fmu (3 s) failed in 2 of 2 processes, before the "
                               "exit was reached: CoSimulation: FMICallException: fmi2DoStep failed")
    assert "too much work" in r.detail and "unloading" not in r.detail
