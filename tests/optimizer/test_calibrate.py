"""Calibration (``[study] kind = "calibrate"``): the solver on functions whose answer is
known, the statistics against linear regression's closed form, the one-line errors, and
calibrations of records whose truth is known: made noise-free by the FMU itself, made by
an independent integration of the model (scipy's DOP853), made by a C FMU the project did
not write; kill -9 and resume, and 1 vs 2 workers, end bit for bit alike.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from optimizer import config
from optimizer.calibration import fit
from optimizer.campaign import check, resume as resume_campaign, run as run_campaign
from optimizer.config import ConfigError
from optimizer.errors import RunFolderError
from optimizer.least_squares import LeastSquares, LeastSquaresSettings

from test_campaign import KILLER

ROOT = Path(__file__).parents[2]


def _module(path: Path, name: str):
    """A script of tests/ that is not on the path (the records' generator, a reference)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RECORD = _module(ROOT / "tests" / "scripts" / "calibrate_record.py", "calibrate_record")
simulate, times, write_records = RECORD.simulate, RECORD.times, RECORD.write_records
SIX = ("k_sf", "k_sr", "k_p", "c_sf", "c_sr", "c_p")
#: A design used nowhere else: neither the paper's, Table 2, nor the shipped study's truth.
NEW = {"k_sf": 22000.0, "k_sr": 47000.0, "k_p": 83000.0, "c_sf": 1150.0, "c_sr": 520.0,
       "c_p": 610.0}


# -- the solver and the statistics, on their own ---------------------------------------------

def _drive(ls: LeastSquares, residuals) -> list[np.ndarray]:
    asked = []
    while not ls.done:
        X = ls.ask()
        asked.append(X.copy())
        ls.tell([residuals(x) for x in X])
    return asked


def test_least_squares_recovers_an_exponential_from_every_start_and_replays_bit_for_bit():
    t = np.linspace(0.0, 3.0, 40)
    y = 2.5 * np.exp(-1.3 * t)

    def residuals(x):
        return x[0] * np.exp(-x[1] * t) - y

    settings = LeastSquaresSettings(starts=4, iterations=100)
    ls = LeastSquares([0.1, 0.1], [10.0, 5.0], len(t), settings, seed=3)
    asked = _drive(ls, residuals)
    assert len(ls.runs) == 4
    for s in ls.runs:
        x = ls.lower + s.u * ls.span
        assert abs(x[0] / 2.5 - 1) < 1e-9 and abs(x[1] / 1.3 - 1) < 1e-9
    # The first batch is every start's first design; a Jacobian is one batch of n designs
    # (forward steps of one coordinate each); a residual vector, one design.
    assert len(asked[0]) == 4 and {len(X) for X in asked[1:]} == {1, 2}
    # Told the same residuals, a second solver asks the same designs, bit for bit.
    again = _drive(LeastSquares([0.1, 0.1], [10.0, 5.0], len(t), settings, seed=3), residuals)
    assert len(again) == len(asked) and all(np.array_equal(a, b) for a, b in zip(asked, again))


def test_a_failed_first_design_ends_its_start_not_the_study():
    ls = LeastSquares([0.0], [1.0], 3, LeastSquaresSettings(starts=2, iterations=20), seed=0)
    first = [True]

    def residuals(x):
        if first[0]:
            first[0] = False
            return None
        return np.array([x[0] - 0.25, 0.0, 0.0])
    while not ls.done:
        ls.tell([residuals(x) for x in ls.ask()])
    assert ls.runs[0].failed and not ls.runs[1].failed
    assert abs(ls.lower[0] + ls.runs[1].u[0] - 0.25) < 1e-9


def test_intervals_are_linear_regressions_closed_form():
    # y = a + b t + noise: the covariance of OLS is s^2 (X^T X)^-1, s^2 = SSR / (m - 2),
    # the interval estimate +- t_{0.975, m-2} se (scipy.stats.t), computed here directly.
    from scipy.stats import t as student
    rng = np.random.default_rng(5)
    tt = np.linspace(0.0, 1.0, 30)
    sigma = 0.1
    y = 1.0 + 2.0 * tt + rng.normal(0.0, sigma, tt.size)
    X = np.column_stack([np.ones_like(tt), tt])
    beta = np.linalg.solve(X.T @ X, X.T @ y)
    r = (X @ beta - y) / sigma
    s2 = r @ r / (tt.size - 2)
    cov = s2 * np.linalg.inv(X.T @ X / sigma ** 2)
    q = student.ppf(0.975, tt.size - 2)
    f = fit(("a", "b"), beta, X / sigma, r, np.array([-10.0, -10.0]), np.array([10.0, 10.0]))
    assert np.allclose(f.stderr, np.sqrt(np.diag(cov)), rtol=1e-12)
    assert np.allclose(f.low, beta - q * np.sqrt(np.diag(cov)), rtol=1e-12)
    rho = cov[0, 1] / math.sqrt(cov[0, 0] * cov[1, 1])
    assert math.isclose(f.correlation[0][1], rho, rel_tol=1e-12)
    assert f.identified == (True, True)
    # Two parameters the data see only as their sum: J^T J is singular, neither identified.
    g = fit(("a", "b"), beta, np.column_stack([X[:, 0], X[:, 0]]) / sigma, r,
            np.array([-10.0, -10.0]), np.array([10.0, 10.0]))
    assert g.identified == (False, False) and all(math.isinf(s) for s in g.stderr)
    # Nearly so: a correlation above 0.95 is named.
    h = fit(("a", "b"), beta, np.column_stack([X[:, 1], X[:, 1] + 0.01 * X[:, 0]]) / sigma, r,
            np.array([-1e9, -1e9]), np.array([1e9, 1e9]))
    assert h.identified == (False, False) and "correlation" in h.why[0]


# -- configs with records of a known design ---------------------------------------------------

def _toml(fmu: Path, names=SIX, starts: int = 3, iterations: int = 40,
          experiments=("bump", "C20"), extra: str = "") -> str:
    box = {"k_sf": (15e3, 55e3), "k_sr": (15e3, 55e3), "k_p": (25e3, 105e3),
           "c_sf": (100.0, 1500.0), "c_sr": (100.0, 1500.0), "c_p": (100.0, 1500.0)}
    params = {"bump": "{ road = 1 }",
              "C20": "{ road = 2, road_class = 3, road_seed = 11, V = 20.0 }"}
    text = [f'name = "cal"', "[study]", 'kind = "calibrate"', "[fmu]", f'path = "{fmu}"',
            "stop_time = 2.0", "[fmu.parameters]", "ride_measures = 0"]
    for e in experiments:
        text += ["[[scenarios]]", f'name = "{e}"', f'data = "{e}.csv"', f"parameters = {params[e]}"]
    text += ["[design]", *(f"{n} = [{box[n][0]!r}, {box[n][1]!r}]" for n in names)]
    text += ["[calibrate]", "signals = [",
             '  { output = "a_p", column = "seat_acc", sigma = 0.05 },',
             '  { output = "a_v", column = "body_acc", sigma = 0.05 },', "]",
             f"starts = {starts}", f"iterations = {iterations}"]
    text += ["[baseline]", *(f"{n} = {v!r}" for n, v in
                             {"k_sf": 35e3, "k_sr": 35e3, "k_p": 55e3, "c_sf": 750.0,
                              "c_sr": 750.0, "c_p": 750.0}.items() if n in names)]
    return "\n".join(text) + "\n" + extra


def _study(tmp_path: Path, fmu: Path, truth: dict, noise_seed: int | None, **kw) -> Path:
    """A calibrate config in ``tmp_path`` with records of ``truth`` beside it."""
    path = tmp_path / "cal.toml"
    path.write_text(_toml(fmu, **kw))
    cfg = config.from_dict(tomllib.loads(path.read_text()))
    write_records(cfg, str(fmu), {n: truth[n] for n in cfg.design_names}, tmp_path,
                  noise_seed)
    return path


def _result(run_dir: Path) -> dict:
    return json.loads((run_dir / "result.json").read_text())


@pytest.mark.slow
def test_noise_free_records_recovered_within_1e_6_from_starts_over_the_box(fmu_path, tmp_path):
    path = _study(tmp_path, fmu_path, NEW, None)
    cfg = config.load(path).with_overrides(out=str(tmp_path / "runs"), workers=2)
    result = run_campaign(cfg, progress=False)
    cal = _result(result.run_dir)["calibration"]
    starts = np.array([s["start"] for s in cal["starts"]])
    # The Latin hypercube puts one start in each third of every parameter's range.
    for j, n in enumerate(cfg.design_names):
        d = cfg.design[j]
        assert sorted(((starts[:, j] - d.lower) / (d.upper - d.lower) * 3).astype(int)) == [0, 1, 2]
    for s in cal["starts"]:  # every start, not only the best
        assert not s["failed"]
        for j, n in enumerate(cfg.design_names):
            assert abs(s["estimate"][j] / NEW[n] - 1) < 1e-6, (n, s)
    assert all(p["verdict"] == "identified" for p in cal["parameters"].values())


def _shipped_like(tmp_path: Path, fmu: Path) -> Path:
    """A short, noisy calibration (2 starts of 6 residual evaluations)."""
    return _study(tmp_path, fmu, NEW, 99, starts=2, iterations=6)


def _same(a: Path, b: Path) -> None:
    for name in ("evaluations.csv", "history.csv", "calibration.csv", "agreement.csv",
                 "evaluations.jsonl"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ra, rb = _result(a), _result(b)
    for r in (ra, rb):
        del r["wall_time"], r["provenance"]
        r["config"]["run"].pop("out"), r["config"]["run"].pop("workers")
    assert ra == rb


@pytest.mark.slow
def test_one_and_two_workers_and_kill_9_then_resume_end_identical(fmu_path, tmp_path):
    from optimizer.__main__ import main
    path = _shipped_like(tmp_path, fmu_path)
    runs = {}
    for w in (1, 2):
        out = tmp_path / f"w{w}"
        assert main(["run", str(path), "--workers", str(w), "--out", str(out), "--quiet"]) == 0
        [runs[w]] = out.iterdir()
    _same(runs[1], runs[2])
    # Killed (SIGKILL, by the process itself) at its 5th commit: its records appended, the
    # checkpoint not; resumed on 2 workers.
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "KILL_AT_COMMIT": "5"}
    proc = subprocess.run([sys.executable, "-c", KILLER, "run", str(path), "--workers", "1",
                           "--quiet", "--out", str(tmp_path / "cut")], env=env,
                          capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    [cut] = (tmp_path / "cut").iterdir()
    assert not (cut / "result.json").exists()
    assert json.loads((cut / "checkpoint.json").read_text())["history"]["count"] == 3
    resume_campaign(cut, progress=False, workers=2, fmu=str(fmu_path))
    _same(runs[1], cut)


@pytest.mark.slow
def test_a_changed_record_is_refused_on_resume(fmu_path, tmp_path):
    path = _shipped_like(tmp_path, fmu_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "KILL_AT_COMMIT": "3"}
    proc = subprocess.run([sys.executable, "-c", KILLER, "run", str(path), "--workers", "1",
                           "--quiet", "--out", str(tmp_path / "cut")], env=env,
                          capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    [cut] = (tmp_path / "cut").iterdir()
    record = tmp_path / "bump.csv"
    record.write_text(record.read_text() + "# a comment more: other bytes, the same values\n")
    with pytest.raises(RunFolderError, match=r"scenarios\.bump\.data changed since the run "
                                             r"started"):
        resume_campaign(cut, progress=False, fmu=str(fmu_path))


@pytest.mark.dask
def test_a_dask_cluster_ends_as_one_local_worker(fmu_path, tmp_path):
    pytest.importorskip("distributed")
    from optimizer.__main__ import main
    path = _shipped_like(tmp_path, fmu_path)
    runs = {}
    for name, flags in (("local", ["--workers", "1"]),
                        ("dask", ["--executor", "dask", "--workers", "2"])):
        out = tmp_path / name
        assert main(["run", str(path), *flags, "--out", str(out), "--quiet"]) == 0
        [runs[name]] = out.iterdir()
    for r in runs.values():  # the executor is part of the config it records
        d = json.loads((r / "result.json").read_text())
        assert d["config"]["run"].pop("executor") in ("local", "dask")
        (r / "result.json").write_text(json.dumps(d))
    _same(runs["local"], runs["dask"])


# -- bad input: one line naming the field ----------------------------------------------------

def _bad(tmp_path: Path, fmu: Path, edit) -> str:
    path = _study(tmp_path, fmu, NEW, None, experiments=("bump",))
    edit(tmp_path)
    with pytest.raises(ConfigError) as e:
        cfg = config.load(path)
        check(cfg, fmu)
    message = str(e.value)
    assert "\n" not in message
    return message


def _record(tmp_path: Path, text: str) -> None:
    (tmp_path / "bump.csv").write_text(text)


def _toml_edit(old: str, new: str):
    def edit(tmp_path):
        p = tmp_path / "cal.toml"
        assert old in p.read_text()
        p.write_text(p.read_text().replace(old, new))
    return edit


@pytest.mark.parametrize("edit, expected", [
    (lambda d: (d / "bump.csv").unlink(),
     r"scenarios.bump.data = '.*bump.csv': cannot be read \(No such file"),
    (lambda d: _record(d, "t,seat_acc,body_acc\n0,0,0\n"),
     r"scenarios.bump.data = .*: no 'time' column"),
    (lambda d: _record(d, "time,seat_acc,body_acc\n0,0,0\n0.02,0,0\n0.01,0,0\n"),
     r"scenarios.bump.data = .*: time is not increasing at line 4 \(0.02 s, then 0.01 s\)"),
    (lambda d: _record(d, "time,seat_acc,body_acc\n0,0,0\ninf,0,0\n"),
     r"line 3, column 'time' = 'inf' is not a finite number"),
    (lambda d: _record(d, "# rig\ntime,seat_acc,body_acc\n0,0,0\n0.01,nan,0\n"),
     r"line 4, column 'seat_acc' = 'nan' is not a finite number \(rows with missing values "
     r"are refused, not skipped\)"),
    (lambda d: _record(d, "time,seat_acc\n0,0\n"),
     r"calibrate.signals\[1\].column = 'body_acc' is not a column of scenarios.bump.data"),
    (lambda d: _record(d, "time,seat_acc,body_acc\n0,0,0\n2.5,0,0\n"),
     r"scenarios.bump.data = .*: its last time 2.5 s is after the experiment's stop time 2 s"),
    (_toml_edit("sigma = 0.05 },\n  { output", "sigma = 0.0 },\n  { output"),
     r"calibrate.signals\[0\].sigma = 0.0 must be > 0"),
    (_toml_edit('output = "a_v"', 'output = "a_body"'),
     r"calibrate.signals: output: 'a_body' is not a variable of the FMU"),
    (_toml_edit('data = "bump.csv"\n', ""), r"scenarios.bump.data is missing"),
    (_toml_edit("[calibrate]", '[objective]\nterms = [{ output = "a_p", reduction = "rms", '
                'weight = 1.0 }]\n[calibrate]'), r"objective: a calibrate study minimizes"),
])
def test_bad_input_is_one_line_naming_the_field(fmu_path, tmp_path, edit, expected):
    import re
    message = _bad(tmp_path, fmu_path, edit)
    assert re.search(expected, message), message


def test_an_optional_signal_may_be_absent(fmu_path, tmp_path):
    path = _study(tmp_path, fmu_path, NEW, None, experiments=("bump",))
    _toml_edit('column = "body_acc", sigma = 0.05 }',
               'column = "body_acc", sigma = 0.05, optional = true }')(tmp_path)
    csv = (tmp_path / "bump.csv").read_text().splitlines()
    kept = [line for line in csv if line.startswith("#")]
    rows = [line.split(",")[:2] for line in csv if not line.startswith("#")]
    (tmp_path / "bump.csv").write_text("\n".join(kept + [",".join(r) for r in rows]) + "\n")
    cfg = config.load(path)
    problem = cfg.problem()
    assert problem.size == len(rows) - 1  # seat_acc only
    check(cfg, fmu_path)


# -- records the FMU did not make ------------------------------------------------------------

@pytest.mark.slow
def test_records_of_an_independent_integration_are_recovered_within_their_intervals(
        fmu_path, tmp_path):
    """The bump response of a new design integrated by scipy's DOP853 from the equations of
    MODEL.md (tests/fmu_src/test_independent.py's matrices), sampled at 100 Hz, plus Gaussian noise
    of sigma 0.05 m/s2 (seeded): the 95 % intervals hold the design."""
    from scipy.integrate import solve_ivp
    ref = _module(ROOT / "tests" / "fmu_src" / "test_independent.py", "independent_reference")
    TABLE1, matrices, road_constants, H = ref.TABLE1, ref.matrices, ref.road_constants, ref.H
    truth = {"k_sf": 31000.0, "k_sr": 26000.0, "k_p": 90000.0, "c_sf": 700.0, "c_sr": 1100.0,
             "c_p": 300.0}
    q = {**TABLE1, "k_pn": 5.5e6, **truth}
    M, C, K, b = matrices(q)
    Minv = np.linalg.inv(M)
    omega, T, xi = road_constants(q)
    seat = np.array([-1.0, 0.0, 0.0, 1.0, -q["L_p"]])

    def accel(t, x, v, front, rear):
        uf, duf = (H * math.sin(omega * t), H * omega * math.cos(omega * t)) if front else (0, 0)
        ur, dur = ((H * math.sin(omega * (t - xi)), H * omega * math.cos(omega * (t - xi)))
                   if rear else (0, 0))
        f = np.array([0.0, q["k_wf"] * uf + q["c_wf"] * duf, q["k_wr"] * ur + q["c_wr"] * dur,
                      0.0, 0.0])
        return Minv @ (f + q["k_pn"] * (seat @ x) ** 3 * b - C @ v - K @ x)

    t = times(2.0)
    acc = np.empty((len(t), 2))
    breaks = sorted({0.0, T, xi, xi + T, 2.0})
    y = np.zeros(10)
    for a, c in zip(breaks[:-1], breaks[1:]):  # no adaptive step straddles a kink
        mid = 0.5 * (a + c)
        on = (0.0 <= mid <= T, 0.0 <= mid - xi <= T)
        inside = (t >= a) & (t <= c)
        sol = solve_ivp(lambda s, z: np.concatenate([z[5:], accel(s, z[:5], z[5:], *on)]),
                        (a, c), y, method="DOP853", t_eval=np.unique(np.r_[t[inside], c]),
                        rtol=1e-11, atol=1e-13, max_step=1e-3)
        assert sol.success
        for i, z in zip(np.flatnonzero(inside), sol.y.T):
            ti = t[i]
            a_all = accel(ti, z[:5], z[5:], 0.0 <= ti <= T, 0.0 <= ti - xi <= T)
            acc[i] = a_all[0], a_all[3]
        y = sol.y[:, -1]
    rng = np.random.default_rng(424242)
    from optimizer import measured
    measured.write(tmp_path / "bump.csv", t, {"seat_acc": acc[:, 0] + rng.normal(0, 0.05, len(t)),
                                              "body_acc": acc[:, 1] + rng.normal(0, 0.05, len(t))},
                   ["DOP853 (scipy), rtol 1e-11, Gaussian noise sigma 0.05"])
    path = tmp_path / "cal.toml"
    path.write_text(_toml(fmu_path, experiments=("bump",), starts=2))
    cfg = config.load(path).with_overrides(out=str(tmp_path / "runs"), workers=2)
    result = run_campaign(cfg, progress=False)
    cal = _result(result.run_dir)["calibration"]
    for n, p in cal["parameters"].items():
        assert p["low"] <= truth[n] <= p["high"], (n, p)
        assert p["verdict"] == "identified"


@pytest.mark.slow
def test_a_foreign_c_fmu_is_calibrated_from_its_own_trajectory(test_fmus, tmp_path):
    """``adaptive`` (tests/fmus: a variable-step Bogacki-Shampine oscillator in C): its
    ``k`` and ``c`` from 10 s of ``x`` at 20 Hz that it simulated itself at k = 2.3,
    c = 0.37."""
    fmu = test_fmus["adaptive"]
    text = "\n".join([
        'name = "oscillator"', "[study]", 'kind = "calibrate"', "[fmu]", f'path = "{fmu}"',
        "stop_time = 10.0", "[[scenarios]]", 'name = "free"', 'data = "free.csv"',
        "[design]", "k = [0.5, 5.0]", "c = [0.05, 2.0]",
        "[calibrate]", 'signals = [{ output = "x", column = "x", sigma = 0.01 }]',
        "starts = 2", "iterations = 40", "[baseline]", "k = 1.0", "c = 0.5"]) + "\n"
    path = tmp_path / "osc.toml"
    path.write_text(text)
    cfg = config.from_dict(tomllib.loads(text))
    truth = {"k": 2.3, "c": 0.37}
    [(t, x)] = simulate(cfg, str(fmu), truth, rate=20)
    from optimizer import measured
    measured.write(tmp_path / "free.csv", t, {"x": x[:, 0]})
    result = run_campaign(config.load(path).with_overrides(out=str(tmp_path / "runs")),
                          progress=False)
    cal = _result(result.run_dir)["calibration"]
    for n, v in truth.items():
        assert abs(cal["parameters"][n]["estimate"] / v - 1) < 1e-6, cal["parameters"][n]
        assert cal["parameters"][n]["verdict"] == "identified"


# -- the shipped study -----------------------------------------------------------------------

@pytest.mark.slow
def test_shipped_study_holds_the_truth_in_its_intervals(fmu_path, tmp_path):
    cfg = config.named("calibrate").with_overrides(fmu=str(fmu_path), out=str(tmp_path))
    truth = cfg.references["truth"]
    result = run_campaign(cfg, progress=False)
    cal = _result(result.run_dir)["calibration"]
    for n, p in cal["parameters"].items():
        assert p["low"] <= truth[n] <= p["high"], (n, p)
        if p["verdict"] == "identified":
            assert abs(p["estimate"] / truth[n] - 1) < 0.02, (n, p)
    # The cubic seat spring: the seat deflects a few mm, where k_pn d^3 is a thousandth
    # of k_p d, so these records cannot tell its rate.
    verdicts = {n: p["verdict"] for n, p in cal["parameters"].items()}
    assert verdicts.pop("k_pn").startswith("not identifiable")
    assert set(verdicts.values()) == {"identified"}
    assert set(verdicts) == set(SIX)
    for e in ("bump", "C20"):
        assert (result.run_dir / f"fit_{e}.png").stat().st_size > 0
    report = (result.run_dir / "report.md").read_text()
    assert "| parameter | un-calibrated | truth | estimate | 95 % interval | verdict |" in report


def test_simulate_prints_each_experiments_sums_of_squares(fmu_path, tmp_path, capsys):
    from optimizer.__main__ import main
    path = _study(tmp_path, fmu_path, NEW, None)
    # At the design the noise-free records were made from, every residual is 0.
    assert main(["simulate", str(path), *(f"{n}={v!r}" for n, v in NEW.items())]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.strip()}
    assert rows["scenario"] == ["a_p_ssr", "a_v_ssr"]
    assert rows["bump"] == ["0", "0"] and rows["C20"] == ["0", "0"] and rows["F"] == ["0"]
    # One experiment's outputs, as for any study (no record read).
    assert main(["simulate", str(path), "scenario=bump"]) == 0
    assert "a_p " in capsys.readouterr().out


@pytest.mark.slow
def test_failing_designs_are_scored_and_the_calibration_goes_on(test_fmus, tmp_path):
    """``Faulty`` (tests/fmus: y = (x - 0.3)^2, its doStep refused for x > 0.6): a record
    of y = 0.04 has one answer in [0.3, 1], x = 0.5. One of the three Latin-hypercube starts
    lies in each third of the box, so the last one, above 0.767, fails at once."""
    fmu = test_fmus["Faulty"]
    text = "\n".join([
        'name = "faulty"', "[study]", 'kind = "calibrate"', "[fmu]", f'path = "{fmu}"',
        "stop_time = 2.0", "[fmu.parameters]", "mode = 5.0", "threshold = 0.6",
        "[[scenarios]]", 'name = "rig"', 'data = "rig.csv"', "[design]", "x = [0.3, 1.0]",
        "[calibrate]", 'signals = [{ output = "y", column = "y", sigma = 0.01 }]',
        "starts = 3", "iterations = 30"]) + "\n"
    (tmp_path / "f.toml").write_text(text)
    from optimizer import measured
    t = np.array([0.5, 1.0, 1.5, 2.0])
    measured.write(tmp_path / "rig.csv", t, {"y": np.full(len(t), 0.04)})
    result = run_campaign(config.load(tmp_path / "f.toml").with_overrides(
        out=str(tmp_path / "runs"), workers=1), progress=False)
    assert result.failed_count > 0
    assert {f["status"] for f in result.failed} == {"fmu_error"}
    assert all(f["design"]["x"] > 0.6 for f in result.failed)
    cal = _result(result.run_dir)["calibration"]
    assert [s["failed"] for s in cal["starts"]].count(True) >= 1
    assert abs(cal["parameters"]["x"]["estimate"] / 0.5 - 1) < 1e-6


@pytest.mark.slow
def test_the_report_command_rebuilds_a_calibrations_files(fmu_path, tmp_path):
    from optimizer.__main__ import main
    path = _shipped_like(tmp_path, fmu_path)
    assert main(["run", str(path), "--workers", "1", "--out", str(tmp_path / "r"),
                 "--quiet"]) == 0
    [run_dir] = (tmp_path / "r").iterdir()
    names = ("report.md", "calibration.csv", "agreement.csv", "result.json")
    before = {n: (run_dir / n).read_bytes() for n in names}
    (run_dir / "report.md").unlink()
    (run_dir / "fit_bump.png").unlink()
    assert main(["report", str(run_dir), "--quiet"]) == 0
    assert {n: (run_dir / n).read_bytes() for n in names} == before
    assert (run_dir / "fit_bump.png").stat().st_size > 0
    assert "experiment bump" in (run_dir / "report.html").read_text()
