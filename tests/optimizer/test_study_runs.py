"""The study kinds end to end on our FMU: the shipped robust, Pareto, sensitivity and sweep
studies at reduced budgets, scenarios against separate single-scenario runs, 1 vs 2
workers, kill -9 and resume, and the config's one-line errors."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from optimizer import config
from optimizer.__main__ import main
from optimizer.campaign import plant_spec, resume as resume_campaign
from optimizer.config import ConfigError
from optimizer.executor import WorkerPool
from optimizer.objective import metric_name, scenario_key
from optimizer.plant import FmuPlant, PlantSpec

from test_campaign import KILLER

pytestmark = pytest.mark.slow

ROOT = Path(__file__).parents[2]


def _run(args, out, capsys=None) -> Path:
    """``python -m optimizer ARGS`` in this process; the run folder it made."""
    before = set(out.iterdir()) if out.exists() else set()
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    [run_dir] = set(out.iterdir()) - before
    return run_dir


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- scenarios ------------------------------------------------------------------------------

def test_per_scenario_measures_equal_separate_single_scenario_runs(fmu_path):
    cfg = config.named("robust").with_overrides(fmu=str(fmu_path))
    spec = plant_spec(cfg, fmu_path)
    design = [cfg.baseline[n] for n in cfg.design_names]
    n = len(cfg.scenarios)
    pool = WorkerPool(spec, 2)
    try:
        together = pool.map([design] * n, list(range(n)))
        # one design's scenarios spread over both workers
        assert all(w.done > 0 for w in pool._pool), [w.done for w in pool._pool]
    finally:
        pool.close()
    for s, ev in zip(cfg.scenarios, together):
        # A separate run: the scenario's values as the spec's own fixed parameters.
        single = PlantSpec(str(fmu_path), cfg.design_names, cfg.measures,
                           tuple({**cfg.fmu.parameters, **s.parameters}.items()),
                           cfg.fmu.stop_time if s.stop_time is None else s.stop_time)
        with FmuPlant(single) as alone:  # in this process: a separate plant, its own instance
            ev1 = alone.evaluate(design)
        assert ev.ok and ev1.ok
        assert ev.metrics == ev1.metrics, s.name  # bit for bit
    # and the scenarios differ from each other (the parameters reached the FMU)
    values = {ev.metrics["a_p_w_rms"] for ev in together}
    assert len(values) == n


def test_a_figure_is_simulated_in_the_scenario_it_names(fmu_path, monkeypatch):
    import numpy as np
    from optimizer import campaign, outputs
    cfg = config.named("robust").with_overrides(fmu=str(fmu_path))
    [fig] = cfg.report.figures
    assert fig.scenario == "C20_light" and fig.scenario != cfg.scenarios[0].name
    design = dict(cfg.baseline)
    monkeypatch.setattr(outputs, "plotted_designs", lambda result, report: {"base": design})
    pool = WorkerPool(plant_spec(cfg, fmu_path), 1)
    try:
        series = campaign._figure_series(cfg, None, pool)
    finally:
        pool.close()
    [s] = [s for s in cfg.scenarios if s.name == "C20_light"]
    single = PlantSpec(str(fmu_path), cfg.design_names, cfg.measures,
                       tuple({**cfg.fmu.parameters, **s.parameters}.items()), cfg.fmu.stop_time)
    with FmuPlant(single) as alone:
        expected = alone.signals(design, ["a_p_w", "F_tire_r"])
    got = series["C20_light"]["base"]
    for name in ("time", "a_p_w", "F_tire_r"):
        assert np.array_equal(got[name], expected[name]), name


def test_shipped_robust_study_end_to_end_and_one_vs_two_workers(fmu_path, tmp_path, capsys):
    args = ["run", "robust", "--fmu", str(fmu_path), "--swarm-size", "4", "--iterations", "1"]
    one = _run([*args, "--workers", "1"], tmp_path / "1")
    two = _run([*args, "--workers", "2"], tmp_path / "2")
    assert (one / "evaluations.csv").read_bytes() == (two / "evaluations.csv").read_bytes()
    data = json.loads((one / "result.json").read_text())
    assert data["evaluations"] == 8 and data["simulations"] == 8 * 12
    cfg = config.named("robust")
    problem = cfg.problem()
    # every measure in every scenario, for the optimum, the baseline and Table 2
    for key in ("best", "baseline"):
        assert set(data[key]["metrics"]) == set(map(metric_name, problem.metric_keys))
    table2 = data["references"]["table2"]
    assert set(table2["metrics"]) == set(map(metric_name, problem.metric_keys))
    # F of a design is recomputed from its per-scenario metrics by the combination rules
    m = data["baseline"]["metrics"]
    mean = sum(m[metric_name(scenario_key(s.name, "a_p_w_rms"))] for s in cfg.scenarios) / 12
    g = [max(m[metric_name(scenario_key(s.name, f"DLC_{a}_final"))] for s in cfg.scenarios) - 0.35
         for a in "fr"]
    f = mean + 100.0 * sum(max(0.0, x) ** 2 for x in g)
    assert data["baseline"]["objective"] == pytest.approx(f, rel=1e-12)
    rows = _csv(one / "evaluations.csv")
    assert len(rows) == 8 and "C30_heavy.DLC_r_final" in rows[0] and "a_p_w_rms[mean]" in rows[0]
    report = (one / "report.md").read_text()
    assert "## Every measure per scenario" in report and "`C30_heavy`" in report
    assert "paper Table 2" in report
    assert data["units"]["k_sf"] == "N/m" and data["units"]["a_p_w_rms"] == "m/s2"
    assert "| `a_p_w_rms[mean]` (m/s2) |" in report and "`DLC_r_final`:" in report
    assert (one / "C20_light.png").stat().st_size > 0
    assert "![robust: seat and rear wheel](C20_light.png)" in report
    # simulate: the baseline in every scenario, F combined as the study combines it
    capsys.readouterr()
    assert main(["simulate", "robust", "--fmu", str(fmu_path)]) == 0
    out = capsys.readouterr().out
    [f_line] = [line for line in out.splitlines() if line.startswith("F ")]
    assert float(f_line.split()[1]) == pytest.approx(data["baseline"]["objective"], rel=1e-5)
    assert "C30_heavy" in out


# -- Pareto ---------------------------------------------------------------------------------

PARETO = ["run", "pareto", "--swarm-size", "8", "--iterations", "4"]


def test_shipped_pareto_study_end_to_end_and_one_vs_two_workers(fmu_path, tmp_path, capsys):
    one = _run([*PARETO, "--fmu", str(fmu_path), "--workers", "1"], tmp_path / "1")
    capsys.readouterr()
    two = _run([*PARETO, "--fmu", str(fmu_path), "--workers", "2"], tmp_path / "2")
    summary = capsys.readouterr().out
    # the front's time histories, sampled on both workers, are those one worker samples
    for name in ("evaluations.csv", "pareto.csv", "history.csv", "front_signals.json"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    # the summary: each objective's reduction in its own unit, none for F (m/s², 1, m)
    data = json.loads((two / "result.json").read_text())
    base, knee = data["baseline"]["metrics"], data["front"][data["knee"]]["metrics"]
    lines = summary.splitlines()
    for name in ("a_p_w_rms", "DLC_r_final", "susp_defl_f_absmax"):
        [line] = [x for x in lines if x.split()[:1] == [name]]
        assert line.endswith(f"{100 * (base[name] - knee[name]) / base[name]:.1f} %"), line
    [f_line] = [x for x in lines if x.split()[:1] == ["F"]]
    assert "%" not in f_line
    assert f_line.split()[-1] == f"{data['front'][data['knee']]['objective']:.6g}"
    assert "(no reduction for F: it adds terms of different units)" in lines
    for name in ("pareto.png", "hypervolume.png", "report.md"):
        assert (one / name).stat().st_size > 0
    front = _csv(one / "pareto.csv")
    assert front and sum(r["knee"] == "1" for r in front) == 1
    objectives = ["f1 a_p_w_rms", "f2 DLC_r_final", "f3 susp_defl_f_absmax"]
    F = [[float(r[k]) for k in objectives] for r in front]
    # non-dominated among themselves and feasible
    for a in F:
        assert not any(all(y <= x for x, y in zip(a, b)) and b != a for b in F)
    assert all(float(r["g1 DLC_f_final"]) <= 0 and float(r["g2 susp_defl_r_absmax"]) <= 0
               for r in front)
    # ... and exactly the feasible designs that no feasible evaluation of the run dominates
    rows = [r for r in _csv(one / "evaluations.csv") if r["status"] == "ok"
            and float(r["DLC_f_final"]) <= 0.35 and float(r["susp_defl_r_absmax"]) <= 0.1]
    E = [[float(r[k]) for k in ("a_p_w_rms", "DLC_r_final", "susp_defl_f_absmax")] for r in rows]
    expected = {tuple(r[n] for n in config.named("pareto").design_names)
                for r, a in zip(rows, E)
                if not any(all(y <= x for x, y in zip(a, b)) and b != a for b in E)}
    assert {tuple(r[n] for n in config.named("pareto").design_names) for r in front} == expected
    history = _csv(one / "history.csv")
    assert [int(h["generation"]) for h in history] == [0, 1, 2, 3]
    hv = [float(h["hypervolume"]) for h in history]
    assert hv[-1] > 0 and all(b >= a for a, b in zip(hv, hv[1:]))  # an archive's: never falls
    report = (one / "report.md").read_text()
    assert "**Knee**" in report and "paper Table 2" in report
    _tables_are_rectangular(report)


def _kill_and_resume(args, tmp_path, kill_at, env_extra=None):
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "KILL_AT_COMMIT": str(kill_at)}
    proc = subprocess.run([sys.executable, "-c", KILLER, *args, "--workers", "1", "--quiet",
                           "--out", str(tmp_path / "cut")], env=env, capture_output=True,
                          timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]
    [run_dir] = (tmp_path / "cut").iterdir()
    assert not (run_dir / "result.json").exists()
    resume_campaign(run_dir, progress=False, trust_fmu=True, workers=2)
    return run_dir


def test_pareto_kill_9_then_resume_is_identical(fmu_path, tmp_path):
    args = [*PARETO, "--fmu", str(fmu_path)]
    cut = _kill_and_resume(args, tmp_path, kill_at=3)
    full = _run([*args, "--workers", "1"], tmp_path / "full")
    for name in ("evaluations.csv", "pareto.csv", "history.csv", "front_signals.json"):
        assert (cut / name).read_bytes() == (full / name).read_bytes(), name


# -- sensitivity ----------------------------------------------------------------------------

def _small_sensitivity(tmp_path) -> Path:
    """The shipped sensitivity study with N = 16 told in batches of 32 (5 batches)."""
    text = config.shipped_text("sensitivity").replace("base = 512", "base = 16\nbatch = 32")
    path = tmp_path / "sens.toml"
    path.write_text(text)
    return path


def test_sensitivity_study_one_vs_two_workers_and_kill_9_resume(fmu_path, tmp_path):
    toml = _small_sensitivity(tmp_path)
    args = ["run", str(toml), "--fmu", str(fmu_path)]
    one = _run([*args, "--workers", "1"], tmp_path / "1")
    two = _run([*args, "--workers", "2"], tmp_path / "2")
    cut = _kill_and_resume(args, tmp_path, kill_at=3)
    for name in ("evaluations.csv", "sobol.csv", "history.csv"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
        assert (one / name).read_bytes() == (cut / name).read_bytes(), name
    rows = _csv(one / "sobol.csv")
    assert len(_csv(one / "evaluations.csv")) == 16 * 9
    st = {(r["measure"], r["variable"]): float(r["ST"]) for r in rows}
    # Physics the indices must show: the front DLC hardly depends on the seat, and the
    # seat's damping matters for the seat's comfort.
    assert st[("DLC_f_final", "c_sf")] > 10 * abs(st[("DLC_f_final", "c_p")])
    assert (one / "sobol.png").stat().st_size > 0
    assert "Variables ranked by ST" in (one / "report.md").read_text()


# -- sweep ----------------------------------------------------------------------------------

def test_shipped_sweep_tabulates_and_plots_the_grid(fmu_path, tmp_path):
    d = _run(["run", "seat-sweep", "--fmu", str(fmu_path), "--swarm-size", "3"], tmp_path)
    rows = _csv(d / "evaluations.csv")
    assert len(rows) == 9
    assert sorted({float(r["k_p"]) for r in rows}) == [25000.0, 65000.0, 105000.0]
    assert all(r["status"] == "ok" and float(r["a_p_w_rms"]) > 0 for r in rows)
    assert (d / "sweep.png").stat().st_size > 0
    # the best point: the lowest F among the points where a_p_max <= 4.5 holds
    holding = [r for r in rows if float(r["a_p_max"]) <= 4.5]
    best = min(holding, key=lambda r: float(r["objective"]))
    data = json.loads((d / "result.json").read_text())
    assert data["best"]["design"] == {"k_p": float(best["k_p"]), "c_p": float(best["c_p"])}
    report = (d / "report.md").read_text()
    assert f"`a_p_max` <= 4.5 holds at {len(holding)} of 9 points." in report
    assert "Sweep: a grid of 3 x 3 points; 9 evaluations" in report
    _tables_are_rectangular(report)


def test_a_new_kind_is_one_class_and_one_registry_entry(fmu_path, tmp_path, monkeypatch):
    """A kind the package does not ship (the box's corners, told in batches of 3), registered
    by one entry in kinds.KINDS: its table is read and written back, it runs through the one
    loop, and its records, history, result.json and report name it."""
    import dataclasses
    from optimizer import kinds
    from optimizer.campaign import run
    from optimizer.kinds.batched import Batched
    from optimizer.sweep import Sweep, SweepSettings

    @dataclasses.dataclass(frozen=True)
    class CornerSettings:
        batch: int = 2

    class Corners(Batched):
        name, settings_type, budget, member_name = "corners", CornerSettings, {}, "corner"

        def sample(self):
            return Sweep(self.lower, self.upper, SweepSettings("grid", 2, self.settings.batch))

        def describe(self) -> str:
            return "the box's corners"

    monkeypatch.setitem(kinds.KINDS, "corners", Corners)
    d = tomllib.loads(config.shipped_text("seat-sweep"))
    del d["sweep"]
    d["study"], d["corners"] = {"kind": "corners"}, {"batch": 3}
    d["run"]["out"] = str(tmp_path)
    cfg = config.from_dict(d).with_overrides(fmu=str(fmu_path), workers=1)
    assert cfg.settings == CornerSettings(3)
    assert config.from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()
    assert cfg.to_dict()["corners"] == {"batch": 3}
    result = run(cfg, progress=False)
    rows = _csv(result.run_dir / "evaluations.csv")
    assert [(r["batch"], r["corner"]) for r in rows] == [("0", "0"), ("0", "1"), ("0", "2"),
                                                         ("1", "0")]
    assert {(float(r["k_p"]), float(r["c_p"])) for r in rows} == {
        (25000.0, 100.0), (25000.0, 1500.0), (105000.0, 100.0), (105000.0, 1500.0)}
    data = json.loads((result.run_dir / "result.json").read_text())
    assert data["kind"] == "corners" and data["evaluations"] == 4 and len(data["history"]) == 2
    assert "the box's corners; 4 evaluations" in (result.run_dir / "report.md").read_text()


def _tables_are_rectangular(markdown: str) -> None:
    """Every row of every table in ``markdown`` has its header's number of cells."""
    width = None
    for line in markdown.splitlines():
        if not line.startswith("|"):
            width = None
            continue
        cells = line.count("|") - 1
        if width is None:
            width = cells
        assert cells == width, line


# -- config ---------------------------------------------------------------------------------

def _robust(**edit) -> dict:
    d = tomllib.loads(config.shipped_text("robust"))
    for path, value in edit.items():
        *keys, last = path.split("__")
        t = d
        for k in keys:
            t = t[int(k)] if isinstance(t, list) else t[k]
        if value is None:
            del t[last]
        else:
            t[last] = value
    return d


@pytest.mark.parametrize("edit, message", [
    ({"study": {"kind": "genetic"}}, "study.kind = 'genetic' must be one of pso, pareto"),
    ({"objective__terms__0__combine": "median"}, "objective.terms[0].combine = 'median' must "
                                                 "be one of mean, max, B10_light"),
    ({"scenarios__1__name": "B10_light"}, "the name 'B10_light' is used twice"),
    ({"scenarios__0__weight": 0}, "scenarios.B10_light.weight = 0 must be in (0, inf]"),
    ({"scenarios__0__parameters": {"k_sf": 1.0}}, "scenarios.B10_light.parameters.k_sf: a "
                                                  "design variable cannot be fixed"),
    ({"scenarios__0__stop_time": -1.0}, "scenarios.B10_light.stop_time = -1.0 must be in (0"),
    ({"scenarios": []}, "scenarios must be a list of tables"),
    ({"pareto": {"population": 10}}, "[pareto] is given but study.kind = 'pso'"),
    ({"report__figures__0__scenario": "D99"}, "report.figures[0].scenario = 'D99' must be one "
                                              "of B10_light, B10_heavy"),
])
def test_study_and_scenario_errors_name_the_field(edit, message):
    d = _robust(**{k: v for k, v in edit.items() if "__" in k})
    d.update({k: v for k, v in edit.items() if "__" not in k})
    with pytest.raises(ConfigError) as e:
        config.from_dict(d)
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_pareto_needs_two_or_three_objectives_and_combine_needs_scenarios():
    d = tomllib.loads(config.shipped_text("pareto"))
    d["objective"]["terms"] = d["objective"]["terms"][:1]
    with pytest.raises(ConfigError, match="a pareto study takes 2 or 3 objectives"):
        config.from_dict(d)
    d = tomllib.loads(config.shipped_text("pareto"))
    d["objective"]["terms"][0]["combine"] = "max"
    with pytest.raises(ConfigError, match=r"objective.terms\[0\].combine needs \[\[scenarios\]\]"):
        config.from_dict(d)


def test_a_figure_scenario_needs_scenarios():
    d = tomllib.loads(config.paper_text())
    d["report"]["figures"][0]["scenario"] = "C20_light"
    with pytest.raises(ConfigError, match=r"report.figures\[0\].scenario needs \[\[scenarios\]\]"):
        config.from_dict(d)


def test_a_scenario_parameter_outside_the_fmus_range_is_refused(fmu_path, tmp_path):
    d = _robust(scenarios__0__parameters={"road_class": 9})
    d["fmu"]["path"] = str(fmu_path)
    d["run"]["out"] = str(tmp_path)
    from optimizer.campaign import run
    with pytest.raises(ConfigError, match=r"scenarios.B10_light.parameters.road_class = 9 is "
                                          r"outside the FMU's range \[1, 8\]"):
        run(config.from_dict(d), progress=False)
    assert not list(tmp_path.iterdir())  # nothing ran, no run folder


def test_budget_flags_scale_each_kind_and_refuse_what_does_not_apply():
    assert config.named("pareto").with_overrides(swarm_size=12, iterations=3).settings \
        .population == 12
    assert config.named("sensitivity").with_overrides(swarm_size=64).settings.base == 64
    with pytest.raises(ConfigError, match="--iterations does not apply to a sensitivity study"):
        config.named("sensitivity").with_overrides(iterations=3)
    with pytest.raises(ConfigError, match="sensitivity.base = 48 must be a power of 2"):
        config.named("sensitivity").with_overrides(swarm_size=48)


def test_every_shipped_study_loads_and_round_trips():
    for name in config.shipped():
        cfg = config.named(name)
        assert config.from_dict(cfg.to_dict()) == cfg, name


def test_cli_lists_the_shipped_studies(capsys):
    assert main(["studies"]) == 0
    out = capsys.readouterr().out
    for name in ("paper (pso)", "robust (pso)", "pareto (pareto)", "sensitivity (sensitivity)"):
        assert name in out
    assert main(["run", "no-such-study"]) == 2
    assert "'no-such-study' is neither a config file nor a shipped study" in capsys.readouterr().err


def test_a_scenario_that_always_fails_stops_the_study_naming_it(fmu_path, tmp_path):
    d = _robust()
    d["scenarios"] = d["scenarios"][:2]
    del d["report"]["figures"]  # its scenario, C20_light, is not among these
    short = tmp_path / "short.csv"  # the rear wheel starts before it: every design fails
    short.write_text("distance,height\n0,0\n1,0.01\n")
    d["scenarios"][1]["parameters"] = {"road": 3, "road_file": str(short)}
    # F reads only the good scenario; a design failing in any scenario still fails
    d["objective"]["terms"][0]["combine"] = "B10_light"
    d["fmu"]["path"] = str(fmu_path)
    d["run"].update(out=str(tmp_path / "runs"), workers=1)
    d["pso"].update(swarm_size=2, iterations=1)
    from optimizer.campaign import CampaignFailed, run
    with pytest.raises(CampaignFailed) as e:
        run(config.from_dict(d), progress=False)
    message = str(e.value)
    assert "every evaluation of the first iteration failed (2 of 2; first: fmu_error" in message
    assert "B10_heavy: " in message and "short.csv" in message
    assert "\n" not in message


def test_a_pareto_study_over_scenarios_combines_each_objective_by_its_rule(fmu_path, tmp_path):
    d = _robust()
    d["scenarios"] = d["scenarios"][4:7]  # B30_light, B30_heavy, C10_light
    del d["report"]["figures"]  # its scenario, C20_light, is not among these
    d["study"] = {"kind": "pareto"}
    d["pareto"] = {"population": 8, "generations": 2}
    d["objective"]["terms"].append({"output": "DLC_r", "reduction": "final", "weight": 1.0,
                                    "running_output": "DLC_r", "combine": "max"})
    d["objective"]["constraints"] = d["objective"]["constraints"][:1]
    d["fmu"]["path"] = str(fmu_path)
    d["run"].update(out=str(tmp_path), workers=2)
    from optimizer.campaign import run
    result = run(config.from_dict(d), progress=False)
    front = _csv(result.run_dir / "pareto.csv")
    assert front and result.simulations == 16 * 3
    names = [s["name"] for s in d["scenarios"]]
    for row in front:
        rms = [float(row[f"{n}.a_p_w_rms"]) for n in names]
        dlc = [float(row[f"{n}.DLC_r_final"]) for n in names]
        assert float(row["f1 a_p_w_rms[mean]"]) == pytest.approx(sum(rms) / 3, rel=1e-12)
        assert float(row["f2 DLC_r_final[max]"]) == max(dlc)
        assert float(row["g1 DLC_f_final[max]"]) == pytest.approx(
            max(float(row[f"{n}.DLC_f_final"]) for n in names) - 0.35, rel=1e-12)
