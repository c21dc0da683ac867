"""End-to-end campaigns through the real FMU, with small budgets."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fmu_src import reference
from optimizer import ConfigError, config, paper_config, resume_campaign, run_campaign
from optimizer import campaign as campaign_mod
from optimizer import executor as executor_mod
from optimizer.config import DesignVariable
from optimizer.objective import Measure

# MODEL.md's reference objective values (eq. 12, squared penalty), from their one copy.
F_UNOPTIMIZED = reference.load().numbers("unoptimized")["F"]
F_TABLE2 = reference.load().numbers("table2")["F"]


def small(fmu_path, tmp_path, **overrides):
    base = dict(fmu=str(fmu_path), swarm_size=6, iterations=3, workers=1, out=str(tmp_path),
                seed=5)
    base.update(overrides)
    return paper_config().with_overrides(**base)


def best_of(result):
    return result.best.design, result.best.objective, result.history


@pytest.fixture(scope="module")
def small_run(fmu_path, tmp_path_factory):
    """One run of ``small``'s defaults (FMI 2.0, one worker, seed 5), which the tests below
    only read; a test that compares it with another run makes that other run itself."""
    return run_campaign(small(fmu_path, tmp_path_factory.mktemp("small")), progress=False)


def test_end_to_end_campaign_writes_a_complete_run_folder(small_run):
    d = small_run.run_dir
    for name in ("result.json", "history.csv", "evaluations.csv", "report.md", "checkpoint.json",
                 "convergence.png", "accelerations.png", "displacements.png"):
        assert (d / name).stat().st_size > 0, name
    data = json.loads((d / "result.json").read_text())
    assert set(data) == {"best", "baseline", "references", "evaluations", "failed", "seed",
                         "config", "fmu", "versions", "provenance", "history", "wall_time",
                         "units", "feasible_evaluations"}
    assert data["evaluations"] == 6 * 4
    assert data["baseline"]["objective"] == pytest.approx(F_UNOPTIMIZED, rel=5e-4)
    assert data["references"]["table2"]["objective"] == pytest.approx(F_TABLE2, rel=5e-4)
    assert set(data["best"]["design"]) == set(config.paper().design_names)
    assert data["fmu"]["sha256"] and data["fmu"]["guid"]
    assert data["versions"]["fmpy"] and data["versions"]["pythonfmu"]
    # The best is the minimum of everything evaluated, and re-simulating it gives that value.
    rows = (d / "evaluations.csv").read_text().splitlines()
    assert len(rows) == 1 + 24
    header = rows[0].split(",")
    fs = [float(r.split(",")[header.index("objective")]) for r in rows[1:]]
    assert data["best"]["objective"] == pytest.approx(min(fs), rel=1e-12)
    assert len((d / "history.csv").read_text().splitlines()) == 1 + 4


def _report_rows(text):
    """report.md's table as {quantity: [cells]}."""
    rows = [line.strip("|").split("|") for line in text.splitlines() if line.startswith("| ")]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


def test_report_shows_the_known_values_and_reductions(fmu_path, tmp_path):
    result = run_campaign(small(fmu_path, tmp_path, iterations=1), progress=False)
    rows = _report_rows((result.run_dir / "report.md").read_text())
    head = rows["quantity"]
    assert head[:3] == ["un-optimized", "paper Table 2", "optimized (this run)"]
    assert head[3:] == ["paper Table 2: reduction from un-optimized",
                        "optimized (this run): reduction from un-optimized"]
    f = rows["**F** (objective)"]
    assert float(f[0]) == pytest.approx(F_UNOPTIMIZED, rel=5e-4)
    assert float(f[1]) == pytest.approx(F_TABLE2, rel=5e-4)
    assert float(f[2]) == pytest.approx(result.best.objective, rel=1e-5)
    # Table 2 reduces F by (10.5133 - 2.7422) / 10.5133 = 73.9 % (MODEL.md's numbers).
    assert f[3] == f"{100 * (F_UNOPTIMIZED - F_TABLE2) / F_UNOPTIMIZED:.1f} %"
    # g1 = max a_p - 4.5 at Table 2: 3.1811 - 4.5 (MODEL.md).
    assert float(rows["g1 = `a_p_max` - 4.5 (m/s2)"][1]) == pytest.approx(3.1811 - 4.5, rel=5e-4)
    assert rows["`c_sr` (N.s/m)"][1] == "99.99" and rows["`k_pn` (N/m3)"][0] == "5.5e+06"
    # Every recorded metric of the config has a row, with its output's unit; nothing else does.
    names = {k.split("`")[1]: k for k in rows if k.startswith("`")}
    metric_rows = [n for n in names if n not in result.design_names]
    assert metric_rows == [m.name for m in paper_config().measures]
    assert names["tire_defl_f_absmax"] == "`tire_defl_f_absmax` (m)"
    assert names["a_p_rms"] == "`a_p_rms` (m/s2)"


def test_one_and_two_workers_give_the_identical_result(small_run, fmu_path, tmp_path):
    one = small_run
    two = run_campaign(small(fmu_path, tmp_path / "2", workers=2), progress=False)
    assert best_of(one) == best_of(two)


def test_campaign_on_the_fmi3_fmu_equals_the_fmi2_one(small_run, fmu3_path, tmp_path):
    two = small_run
    three = run_campaign(small(fmu3_path, tmp_path / "3"), progress=False)
    assert best_of(two) == best_of(three)


def test_same_seed_same_result_other_seed_differs(small_run, fmu_path, tmp_path):
    a = small_run
    again = run_campaign(small(fmu_path, tmp_path / "again"), progress=False)
    b = run_campaign(small(fmu_path, tmp_path / "b", seed=6), progress=False)
    assert best_of(again) == best_of(a)
    assert ((a.run_dir / "evaluations.csv").read_bytes()
            == (again.run_dir / "evaluations.csv").read_bytes())
    assert a.best.design != b.best.design


def test_ctrl_c_saves_and_resume_gives_the_identical_result(fmu_path, tmp_path, monkeypatch):
    cfg = small(fmu_path, tmp_path / "full", iterations=5)
    full = run_campaign(cfg, progress=False)

    real_map = executor_mod.WorkerPool.map
    calls = {"n": 0}

    def interrupting_map(self, designs, conditions=None):
        calls["n"] += 1
        if calls["n"] == 3:  # Ctrl-C during the third swarm evaluation
            raise KeyboardInterrupt
        return real_map(self, designs, conditions)

    monkeypatch.setattr(executor_mod.WorkerPool, "map", interrupting_map)
    with pytest.raises(campaign_mod.CampaignInterrupted) as info:
        run_campaign(dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, out=str(tmp_path / "cut"))),
                     progress=False)
    run_dir = info.value.run_dir
    assert not (run_dir / "result.json").exists()
    assert json.loads((run_dir / "checkpoint.json").read_text())["history"]["count"] == 2
    monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    assert best_of(resumed) == best_of(full)
    assert resumed.evaluations == full.evaluations


KILLER = """
import os, signal, sys
from optimizer import store
from optimizer.__main__ import main
real = store.RunStore.commit
calls = [0]
def commit(self, body, records, history):
    calls[0] += 1
    if calls[0] == int(os.environ["KILL_AT_COMMIT"]):
        # The hardest moment: the records are appended, the checkpoint not yet replaced.
        self.records.append(records)
        os.kill(os.getpid(), signal.SIGKILL)
    real(self, body, records, history)
store.RunStore.commit = commit
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("kill_at", [4])
def test_kill_9_then_resume_gives_the_identical_result(fmu_path, tmp_path, kill_at):
    # The campaign process kills itself with SIGKILL at a chosen commit (no timing involved).
    args = ["--fmu", str(fmu_path), "--swarm-size", "6", "--iterations", "6", "--seed", "2",
            "--workers", "1", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2]),
           "KILL_AT_COMMIT": str(kill_at)}
    proc = subprocess.run([sys.executable, "-c", KILLER, *args, "--out", str(tmp_path / "cut")],
                          env=env, capture_output=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    [run_dir] = (tmp_path / "cut").iterdir()
    assert not (run_dir / "result.json").exists()
    ck = json.loads((run_dir / "checkpoint.json").read_text())
    # Commit 1 is the empty start; commit 4 (iteration 2) was killed before its checkpoint.
    assert ck["history"]["count"] == kill_at - 2
    lines = (run_dir / "evaluations.jsonl").read_bytes().count(b"\n")
    assert lines == 6 * (kill_at - 1), "the killed commit's records were appended"
    litter = run_dir / ".checkpoint.json.99999.tmp"  # what a writer killed mid-write leaves
    litter.write_text("{")
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    assert not litter.exists()
    full = run_campaign(paper_config().with_overrides(
        fmu=str(fmu_path), swarm_size=6, iterations=6, seed=2, workers=1,
        out=str(tmp_path / "full")), progress=False)
    assert best_of(resumed) == best_of(full)
    assert ((run_dir / "evaluations.csv").read_bytes()
            == (full.run_dir / "evaluations.csv").read_bytes())


def test_failing_evaluations_are_recorded_and_the_campaign_finishes(fmu_path, tmp_path):
    # dt as a design variable: RK4 at dt > ~0.045 s is unstable for the tire mode, so some
    # particles diverge (the FMU returns a non-OK doStep status) and must score +inf.
    cfg = small(fmu_path, tmp_path, swarm_size=8, iterations=2)
    cfg = dataclasses.replace(cfg, design=cfg.design + (DesignVariable("dt", 1e-3, 0.08),),
                              baseline={**cfg.baseline, "dt": 1e-3},
                              references={k: {**v, "dt": 1e-3} for k, v in cfg.references.items()},
                              fmu=dataclasses.replace(cfg.fmu, parameters={}))
    result = run_campaign(cfg, progress=False)
    assert result.evaluations == 8 * 3
    assert 0 < result.failed_count < result.evaluations
    for f in result.failed:
        assert f["status"] == "fmu_error" and "diverged" in f["reason"]
    rows = (result.run_dir / "evaluations.csv").read_text().splitlines()
    assert sum(",inf,fmu_error," in r for r in rows) == result.failed_count
    assert result.best.status == "ok" and result.best.objective < float("inf")


@pytest.mark.parametrize("mutate,message", [
    (lambda c: dataclasses.replace(c, design=c.design + (DesignVariable("k_xx", 1.0, 2.0),)),
     "design: 'k_xx' is not a variable of the FMU"),
    (lambda c: dataclasses.replace(c, design=(DesignVariable("k_sf", -1000.0, 55000.0),) + c.design[1:]),
     "design.k_sf: bounds [-1000, 55000] leave the FMU's range (0, inf)"),
    # the FMU refuses k_sf = 0 and says so in its min: a box from 0 is refused up front
    # (it was accepted, and the PSO's particles on the bound failed in the FMU)
    (lambda c: dataclasses.replace(c, design=(DesignVariable("k_sf", 0.0, 55000.0),) + c.design[1:]),
     "design.k_sf: bounds [0, 55000] leave the FMU's range (0, inf)"),
    (lambda c: dataclasses.replace(c, design=c.design + (DesignVariable("a_p", 0.0, 1.0),)),
     "design: 'a_p' is output, Real; a design variable is a parameter or input of type Float64, "
     "Float32 or an integer type (rounded to the nearest integer)"),
    (lambda c: dataclasses.replace(c, fmu=dataclasses.replace(c.fmu, parameters={"dtt": 1e-3})),
     "fmu.parameters: 'dtt' is not a variable of the FMU"),
    (lambda c: dataclasses.replace(c, fmu=dataclasses.replace(c.fmu, parameters={"dt": 0.5})),
     "fmu.parameters.dt = 0.5 is outside the FMU's range (0, 0.1]"),
    (lambda c: dataclasses.replace(c, fmu=dataclasses.replace(c.fmu, parameters={"k_sf": 2e4})),
     "fmu.parameters.k_sf: a design variable cannot be fixed"),
    # a running_output read instead does not excuse an output the FMU does not have: the
    # output names the measure everywhere
    (lambda c: dataclasses.replace(c, objective=dataclasses.replace(c.objective, terms=(
        dataclasses.replace(c.objective.terms[0], measure=Measure("a_p_xx", "absmax",
                                                                  "a_p_absmax")),
        *c.objective.terms[1:]))),
     "objective.terms[0].output = 'a_p_xx' is not a variable of the FMU"),
    (lambda c: dataclasses.replace(c, objective=dataclasses.replace(c.objective, constraints=(
        *c.objective.constraints[:1],
        dataclasses.replace(c.objective.constraints[1], measure=Measure("tire_xx", "absmax",
                                                                        "tire_defl_f_absmax")),
        *c.objective.constraints[2:]))),
     "objective.constraints[1].output = 'tire_xx' is not a variable of the FMU"),
    (lambda c: dataclasses.replace(c, report=dataclasses.replace(c.report, measures=(
        Measure("a_xx", "absmax", "a_v_absmax"),))),
     "report.measures[0].output = 'a_xx' is not a variable of the FMU"),
])
def test_config_errors_against_the_fmu_are_one_line(fmu_path, tmp_path, mutate, message):
    cfg = mutate(small(fmu_path, tmp_path))
    with pytest.raises(ConfigError) as info:
        run_campaign(cfg, progress=False)
    assert str(info.value) == message
    assert not list(tmp_path.iterdir()), "no run folder for a config that cannot run"


@pytest.mark.parametrize("table,value,message", [
    ("design", {"k_sf": [5.0, 1.0]}, "design.k_sf: lower 5 must be < upper 1"),
    ("design", {"k_sf": [1.0]}, "design.k_sf = [1.0] must be [lower, upper]"),
    ("design", {"k_sf": [1.0, "x"]}, "design.k_sf = 'x' must be a finite number"),
    ("pso", {"swarm_size": 0}, "pso.swarm_size = 0 must be an integer >= 1"),
    ("pso", {"speed": 1}, "pso.speed is not a known key"),
    ("run", {"workers": -1}, "run.workers = -1 must be an integer >= 0 (0: one per core)"),
    ("run", {"executor": "mpi"}, "run.executor = 'mpi' must be one of local, dask, serial"),
    ("run", {"time_limit": 1e-05},
     "run.time_limit = 1e-05 must be 0 (derived from the first evaluations) or at least 1 s"),
    ("objective", {"terms": [{"output": "a_p", "reduction": "peak", "weight": 1}]},
     "objective.terms[0].reduction = 'peak' for output 'a_p' must be one of max, min, absmax, rms"),
    ("objective", {"terms": [{"output": "a_p", "reduction": "max"}]},
     "objective.terms[0].weight is missing"),
    ("fmu", {"stop_time": 0.0}, "fmu.stop_time = 0.0 must be in (0, inf]"),
    ("colour", {}, "config.colour is not a known key"),
    ("fmu", {"parameters": {"k_sf": 20000.0}},
     "fmu.parameters.k_sf: a design variable cannot be fixed by [fmu.parameters]"),
])
def test_config_errors_name_the_field(table, value, message):
    d = tomllib.loads((Path(config.__file__).parent / "paper.toml").read_text())
    d[table] = value
    with pytest.raises(ConfigError) as info:
        config.from_dict(d)
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_a_time_limit_below_a_second_is_refused_from_the_flag_too():
    with pytest.raises(ConfigError, match=r"^run.time_limit = 0.5 must be 0 \(derived"):
        paper_config().with_overrides(time_limit=0.5)
    assert paper_config().with_overrides(time_limit=1.0).run.time_limit == 1.0


def test_toml_syntax_error_names_the_file_and_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[design\nk_sf = 1\n")
    with pytest.raises(ConfigError, match=r"bad.toml.*line 1"):
        config.load(path)


def test_cli_reports_config_errors_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[design]\nk_sf = [2.0, 1.0]\n[objective]\n"
                   "terms = [{output = 'a_p', reduction = 'absmax', weight = 1}]\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    p = subprocess.run([sys.executable, "-m", "optimizer", "run", str(bad)], capture_output=True,
                       text=True, env=env, cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr == "error: design.k_sf: lower 2 must be < upper 1\n"
    p = subprocess.run([sys.executable, "-m", "optimizer", "--fmu", str(tmp_path / "none.fmu")],
                       capture_output=True, text=True, env=env, cwd=tmp_path)
    assert p.returncode == 2 and "fmu.path" in p.stderr and p.stderr.count("\n") == 1


def test_cli_simulate_prints_the_reference_metrics(fmu_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    p = subprocess.run([sys.executable, "-m", "optimizer", "simulate", "--fmu", str(fmu_path),
                        "k_sf=15000", "k_sr=15000", "k_p=105000", "k_pn=2.5e6", "c_sf=1216.62",
                        "c_sr=99.99", "c_p=170.34"], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    values = {line.split()[0]: float(line.split()[1]) for line in p.stdout.splitlines()}
    assert values["a_p_max"] == pytest.approx(3.1811, rel=5e-4)
    assert values["F"] == pytest.approx(F_TABLE2, rel=5e-4)


def test_cli_config_writes_the_embedded_default_that_loads_back(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    p = subprocess.run([sys.executable, "-m", "optimizer", "config"], capture_output=True,
                       text=True, env=env)
    assert p.returncode == 0
    path = tmp_path / "mine.toml"
    path.write_text(p.stdout)
    assert config.load(path) == config.paper()


def test_the_cli_imports_no_plotting_or_statistics_library_it_does_not_use():
    # scipy.stats and matplotlib took 1.1 of the 1.3 s that every command paid at start-up;
    # they are imported where a sweep samples and where a plot is drawn.
    code = ("import sys, optimizer.__main__, optimizer.worker; "
            "print(' '.join(m for m in ('scipy.stats', 'matplotlib', 'pymoo', 'SALib') "
            "if m in sys.modules))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == []


def test_an_out_that_is_a_file_is_refused_without_claiming_committed_results(fmu_path, tmp_path,
                                                                             capsys):
    from optimizer.__main__ import main
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("")
    code = main(["--fmu", str(fmu_path), "--out", str(not_a_folder), "--swarm-size", "2",
                 "--iterations", "1", "--workers", "1", "--quiet"])
    assert code == 3  # RunFolderError: the run folder cannot be used
    assert capsys.readouterr().err == (f"error: run.out = {str(not_a_folder)!r}: the run folder "
                                       f"cannot be created there (Not a directory)\n")


def test_ctrl_c_in_simulate_says_interrupted_not_start_up(monkeypatch, capsys):
    import optimizer.__main__ as cli

    def interrupted(self, args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli.Simulate, "take_action", interrupted)
    assert cli.main(["simulate", "stop_time=1e9"]) == 130
    assert capsys.readouterr().err == "\ninterrupted\n"


@pytest.mark.parametrize("argv,message", [
    (["config", "--swarm-size", "5"], "--swarm-size does not apply to config (it takes no flags)"),
    (["config", "robust", "--seed", "1"], "--seed does not apply to config (it takes no flags)"),
    (["studies", "--seed", "3"], "--seed does not apply to studies (it takes no flags)"),
    (["simulate", "--iterations", "5"],
     "--iterations does not apply to simulate (it takes --fmu, --time-limit, --ssv)"),
    (["simulate", "k_sf=15000", "--workers", "2"],
     "--workers does not apply to simulate (it takes --fmu, --time-limit, --ssv)"),
])
def test_a_flag_that_means_nothing_for_the_command_is_refused(argv, message, capsys):
    from optimizer.__main__ import main
    assert main(argv) == 2
    assert capsys.readouterr() == ("", f"error: {message}\n")


def test_config_takes_its_name_and_quiet(capsys):
    from optimizer.__main__ import main
    assert main(["config", "robust", "--quiet"]) == 0
    assert capsys.readouterr().out == config.shipped_text("robust")


def test_simulate_names_an_unknown_study_as_run_does(capsys):
    from optimizer.__main__ import main
    assert main(["run", "nosuchstudy"]) == 2
    refused = capsys.readouterr().err
    assert main(["simulate", "nosuchstudy", "k_sf=15000"]) == 2
    assert capsys.readouterr().err == refused
    assert "neither a config file nor a shipped study" in refused


def test_simulate_takes_the_study_after_the_assignments(fmu_path, capsys):
    from optimizer.__main__ import main
    assert main(["simulate", "scenario=C30_light", "--fmu", str(fmu_path), "robust",
                 "stop_time=0.5"]) == 0
    values = dict(line.split()[:2] for line in capsys.readouterr().out.splitlines())
    assert values["V"] == "30" and values["road_class"] == "3"
    assert main(["simulate", "robust", "pareto"]) == 2
    assert capsys.readouterr().err == ("error: simulate takes at most one config file or shipped "
                                       "study, got 'robust' and 'pareto'\n")


def _simulate_cli(argv, capsys):
    from optimizer.__main__ import main
    code = main(["simulate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_shows_the_uncomputed_ride_finals_of_ride_measures_off_as_zero(fmu_path, capsys):
    # ride_measures = 0: the FMU skips the ride measures and they read 0 (not computed, no
    # NaN); the config's own measures (here the paper's peaks) are computed as always.
    code, out, err = _simulate_cli(["--fmu", str(fmu_path), "ride_measures=0"], capsys)
    assert code == 0, out + err
    values = {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}
    assert values["a_p_w_rms"] == 0.0 and values["DLC_f"] == 0.0 and values["F_tire_f_min"] == 0.0
    assert values["a_p_absmax"] == pytest.approx(6.4617, rel=5e-4)
    assert values["F"] == pytest.approx(F_UNOPTIMIZED, rel=5e-4)


def test_simulate_refuses_ride_measures_off_where_the_config_reads_them(fmu_path, capsys):
    # 0 there is "not computed", not a value to optimize: a one-line config error up front
    code, out, err = _simulate_cli(["robust", "scenario=C20_light", "--fmu", str(fmu_path),
                                    "ride_measures=0", "stop_time=0.5"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: fmu.parameters.ride_measures = 0 leaves a_p_w_rms, DLC_f_final")
    assert err.endswith("uncomputed (the FMU reads 0 there): set ride_measures = 1 or drop them\n")


@pytest.mark.parametrize("value,message", [
    ("k_sf=-5", "simulate: k_sf = -5 is outside the FMU's range (0, inf)"),
    ("V=-1", "fmu.parameters.V = -1 is outside the FMU's range (0, inf)"),
    # 0: the modelDescription's min is the smallest positive normal double (FMI's min is
    # inclusive), so 0 is refused before anything runs
    ("k_sf=0", "simulate: k_sf = 0 is outside the FMU's range (0, inf)"),
    ("V=0", "fmu.parameters.V = 0 is outside the FMU's range (0, inf)"),
    ("dt=0", "fmu.parameters.dt = 0 is outside the FMU's range (0, 0.1]"),
    ("m_v=0", "fmu.parameters.m_v = 0 is outside the FMU's range (0, inf)"),
])
def test_simulate_refuses_a_value_outside_the_fmus_range_in_one_line(fmu_path, capsys, value,
                                                                     message):
    code, out, err = _simulate_cli(["--fmu", str(fmu_path), value], capsys)
    assert (code, out, err) == (2, "", f"error: {message}\n")


def test_simulate_with_scenarios_refuses_a_value_outside_the_fmus_range(fmu_path, capsys):
    # Refused before anything runs, from the modelDescription (whose min says "> 0"). An FMU
    # that declares an inclusive min and refuses the value itself gets its own message
    # instead ("simulate: the FMU refuses a value (scenario ...): ...").
    code, out, err = _simulate_cli(["robust", "--fmu", str(fmu_path), "V=0", "stop_time=0.2"],
                                   capsys)
    assert (code, out) == (2, "")
    assert err == "error: fmu.parameters.V = 0 is outside the FMU's range (0, inf)\n"


def test_an_fmu_error_shows_the_fmus_message_without_pythonfmus_trailer(fmu_path, tmp_path,
                                                                       capsys):
    short = tmp_path / "short.csv"  # the rear wheel starts 2.9 m before it
    short.write_text("distance,height\n0,0\n1,0.01\n")
    code, out, _ = _simulate_cli(["--fmu", str(fmu_path), "road=3", f"road_file={short}"],
                                 capsys)
    assert code == 1
    # The FMU reads a pinned copy of the file; its message names the file as given.
    assert out.splitlines()[-1] == (
        f"simulation failed (fmu_error): fmi2ExitInitializationMode failed with status 4 "
        f"(fatal). road_x0 = 0 m puts the rear wheel at -2.9 m, before the start of "
        f"road_file '{short}' (0 m); road_x0 must be at least 2.9 m (the wheelbase behind it)")


@pytest.mark.parametrize("table,message", [
    ("baseline", "baseline.k_sf = -35000 is outside the FMU's range (0, inf)"),
    ("references.table2", "references.table2.k_sf = -35000 is outside the FMU's range (0, inf)"),
])
def test_baseline_and_references_are_checked_against_the_fmus_range(fmu_path, tmp_path, table,
                                                                    message):
    cfg = small(fmu_path, tmp_path)
    if table == "baseline":
        cfg = dataclasses.replace(cfg, baseline={**cfg.baseline, "k_sf": -35000.0})
    else:
        cfg = dataclasses.replace(cfg, references={
            "table2": {**cfg.references["table2"], "k_sf": -35000.0}})
    with pytest.raises(ConfigError) as info:
        run_campaign(cfg, progress=False)
    assert str(info.value) == message
    assert not list(tmp_path.iterdir())


def test_a_reference_outside_the_design_box_but_inside_the_fmus_range_is_legal(fmu_path,
                                                                               tmp_path):
    cfg = small(fmu_path, tmp_path)
    assert cfg.references["table2"]["c_sr"] < next(d.lower for d in cfg.design
                                                   if d.name == "c_sr")
    campaign_mod.check(cfg, fmu_path)  # paper Table 2: c_sr = 99.99 below the box's 100


def test_a_relative_fmu_path_is_relative_to_the_config_file(fmu_path, tmp_path, monkeypatch):
    import shutil
    from optimizer import default_fmu
    (tmp_path / "x" / "sub").mkdir(parents=True)
    (tmp_path / "x" / "build").mkdir()
    shutil.copy(fmu_path, tmp_path / "x" / "build" / "HalfCarSeat.fmu")
    text = config.paper_text().replace('path = ""', 'path = "../build/HalfCarSeat.fmu"', 1)
    assert text != config.paper_text()
    (tmp_path / "x" / "sub" / "rel.toml").write_text(text)
    monkeypatch.chdir(tmp_path)  # neither the config's folder nor its FMU's
    cfg = config.load("x/sub/rel.toml")
    assert default_fmu.resolve_fmu(cfg) == tmp_path / "x" / "build" / "HalfCarSeat.fmu"
    # a --fmu flag stays relative to the working directory
    assert cfg.with_overrides(fmu="x/build/HalfCarSeat.fmu").fmu.path == "x/build/HalfCarSeat.fmu"


def test_an_enumeration_is_set_by_item_name_in_simulate_and_named_in_errors(fmu_path):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}

    def simulate(*args):
        return subprocess.run([sys.executable, "-m", "optimizer", "simulate", "--fmu",
                               str(fmu_path), *args], capture_output=True, text=True, env=env)
    by_name, by_number = simulate("road=iso8608"), simulate("road=2")
    assert by_name.returncode == 0, by_name.stderr
    assert by_name.stdout == by_number.stdout
    bad = simulate("road=gravel")
    assert bad.returncode == 2
    assert bad.stderr == ("error: simulate: road = 'gravel' must be one of external (0), "
                          "bump (1), iso8608 (2), file (3)\n")
    d = tomllib.loads(config.paper_text())
    d["fmu"]["parameters"]["road"] = "iso8608"   # a config names an item as simulate does
    spec, _ = campaign_mod.check(config.from_dict(d), fmu_path)
    assert dict(spec.parameters)["road"] == 2
    d["fmu"]["parameters"]["road"] = "gravel"
    with pytest.raises(config.ConfigError, match=r"^fmu.parameters.road = 'gravel' must be one "
                       r"of external \(0\), bump \(1\), iso8608 \(2\), file \(3\)$"):
        campaign_mod.check(config.from_dict(d), fmu_path)
