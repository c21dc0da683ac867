"""Answers that do not mislead: feasibility said plainly in every output, lower limits,
Deb's feasibility rules for the PSO, warnings for values almost surely not meant, and the
smaller refusals and clarities of the command line."""
from __future__ import annotations

import json
import math
import re
import tomllib

import numpy as np
import pytest

from optimizer import ConfigError, config
from optimizer.__main__ import main
from optimizer.objective import Constraint, Measure, Objective, Term
from optimizer.pso import ParticleSwarm, PSOSettings


def _paper_with(old: str, new: str) -> str:
    text = config.paper_text()
    assert old in text
    return text.replace(old, new)


def _run(tmp_path, capsys, text: str, *flags: str) -> tuple[int, str, str, dict, str]:
    """``python -m optimizer run`` of config ``text``: exit code, stdout, stderr, result.json
    and report.md."""
    path = tmp_path / "study.toml"
    path.write_text(text)
    code = main(["run", str(path), "--quiet", "--out", str(tmp_path / "runs"), *flags])
    out, err = capsys.readouterr()
    runs = list((tmp_path / "runs").glob("*/result.json"))
    data = json.loads(runs[0].read_text()) if runs else {}
    report = (runs[0].parent / "report.md").read_text() if runs else ""
    return code, out, err, data, report


# -- feasibility, in every output -------------------------------------------------------------

def test_an_infeasible_optimum_is_reported_as_infeasible(fmu_path, tmp_path, capsys):
    # a_p max <= 0.5 m/s^2 cannot be met on the bump inside the box (Table 2 peaks at 3.18)
    text = _paper_with('limit = 4.5, running_output = "a_p_max"',
                       'limit = 0.5, running_output = "a_p_max"')
    code, out, err, data, report = _run(tmp_path, capsys, text, "--fmu", str(fmu_path),
                                        "--swarm-size", "4", "--iterations", "1",
                                        "--workers", "1")
    assert code == 0, err
    best = data["best"]
    assert best["feasible"] is False
    [v] = [v for v in best["violations"] if v["measure"] == "a_p_max"]
    assert v["relation"] == "<=" and v["limit"] == 0.5
    assert v["by"] == pytest.approx(best["metrics"]["a_p_max"] - 0.5, rel=1e-12)
    assert data["baseline"]["feasible"] is False
    assert data["feasible_evaluations"] == 0
    # the summary: no column called "optimized", and the violation with its size
    assert not re.search(r"(?<!un-)optimized", out)
    assert "best found (infeasible)" in out
    line = [x for x in out.splitlines() if x.strip().startswith("best found (infeasible)")
            and "INFEASIBLE" in x]
    assert line and f"a_p_max = {best['metrics']['a_p_max']:.6g} > 0.5" in line[0]
    assert "**feasible** | **no** | **no** | **no**" in report
    assert "**infeasible**: `a_p_max`" in report


def test_a_feasible_optimum_says_so(fmu_path, tmp_path, capsys):
    # the paper campaign (seed 0, its whole budget): F = 1.9897, every constraint holds
    code, out, err, data, report = _run(tmp_path, capsys, config.paper_text(), "--fmu",
                                        str(fmu_path), "--workers", "1")
    assert code == 0, err
    assert data["best"]["objective"] == pytest.approx(1.98970, abs=5e-6)
    assert data["best"]["feasible"] is True and data["best"]["violations"] == []
    assert data["baseline"]["feasible"] is False  # the un-optimized a_p max is 6.4 > 4.5
    assert re.search(r"(?<!un-)optimized", out.splitlines()[0])
    assert [x for x in out.splitlines() if x.strip().startswith("optimized")
            and "feasible (every constraint holds)" in x]


def test_a_sweep_without_a_feasible_point_names_no_optimum(fmu_path, tmp_path, capsys):
    text = config.shipped_text("seat-sweep").replace('limit = 4.5, running_output = "a_p_max"',
                                                     'limit = 0.5, running_output = "a_p_max"')
    code, out, err, data, report = _run(tmp_path, capsys, text, "--fmu", str(fmu_path),
                                        "--swarm-size", "2")
    assert code == 0, err
    label = tomllib.loads(text)["report"].get("best_label", "optimized")
    assert label not in out and "best found (infeasible)" in out
    assert "0 of 4 points meet every constraint" in out
    assert data["best"]["feasible"] is False and data["feasible_evaluations"] == 0
    assert "No point meets every constraint: none is an optimum" in report


# -- lower limits --------------------------------------------------------------------------

def _constraint(**bound) -> dict:
    return {"output": "F_tire_r", "reduction": "min", "running_output": "F_tire_r_min", **bound}


def test_a_lower_limit_holds_above_it_and_is_violated_below():
    # "at least 500 N": the wheel in the air (-4020 N) violates it, 768 N holds it
    d = tomllib.loads(config.paper_text())
    d["objective"]["constraints"] = [_constraint(min=500.0)]
    cfg = config.from_dict(d)
    [c] = cfg.objective.constraints
    assert (c.sense, c.limit, c.relation) == ("min", 500.0, ">=")
    terms = {"a_p_absmax": 1.0, "a_v_absmax": 1.0}
    lifted = cfg.objective({**terms, "F_tire_r_min": -4020.0})
    holding = cfg.objective({**terms, "F_tire_r_min": 768.0})
    assert holding == pytest.approx(1.0)                       # 0.5 + 0.5, no penalty
    assert lifted == pytest.approx(1.0 + 4520.0 ** 2)
    [v] = cfg.objective.violations({**terms, "F_tire_r_min": -4020.0})
    assert (v["measure"], v["relation"], v["by"]) == ("F_tire_r_min", ">=", 4520.0)
    assert cfg.objective.violations({**terms, "F_tire_r_min": 768.0}) == []
    # the recorded config reads back with its lower limit
    again = config.from_dict(cfg.to_dict())
    assert again.objective.constraints == cfg.objective.constraints
    # max = L is limit = L
    d["objective"]["constraints"] = [_constraint(max=500.0)]
    assert config.from_dict(d).objective.constraints[0].sense == "max"


@pytest.mark.parametrize("bound,given", [
    (dict(limit=500.0, min=500.0), "gives limit and min"),
    (dict(min=400.0, max=900.0), "gives max and min"),
    (dict(), "gives no bound"),
])
def test_an_ambiguous_constraint_is_refused_in_one_line(bound, given):
    d = tomllib.loads(config.paper_text())
    d["objective"]["constraints"] = [_constraint(**bound)]
    with pytest.raises(ConfigError) as e:
        config.from_dict(d)
    message = str(e.value)
    assert "\n" not in message
    assert message.startswith(f"objective.constraints[0] {given}: give exactly one of max = L")


# -- Deb's feasibility rules ------------------------------------------------------------------

def _swarm_on_constrained_parabola(rule: str) -> tuple[float, float]:
    """min x^2 over [-2, 2] subject to x >= 1, F with the squared penalty of weight 1: the
    penalty's optimum is x = 0.5 (infeasible); the constrained optimum is x = 1."""
    swarm = ParticleSwarm([-2.0], [2.0], PSOSettings(swarm_size=12, iterations=60,
                                                     constraint_handling=rule), seed=1)
    while not swarm.done:
        x = swarm.ask()[:, 0]
        g = 1.0 - x
        f = x ** 2 + np.maximum(0.0, g) ** 2
        swarm.tell(f, np.maximum(0.0, g))
        if rule == "feasibility":
            state = swarm.state.to_json()  # the rule's state survives a checkpoint
            assert json.loads(json.dumps(state)) == state
    return float(swarm.state.gbest_x[0]), float(swarm.state.gbest_f)


def test_the_penalty_lets_a_limit_be_exceeded_and_the_feasibility_rule_does_not():
    x, _ = _swarm_on_constrained_parabola("penalty")
    assert x == pytest.approx(0.5, abs=1e-3)   # 1 - x = 0.5 over the limit
    x, f = _swarm_on_constrained_parabola("feasibility")
    assert x >= 1.0 and x == pytest.approx(1.0, abs=1e-3) and f == pytest.approx(x * x)


def test_the_feasibility_rule_is_a_config_choice():
    d = tomllib.loads(config.paper_text())
    d["pso"]["constraint_handling"] = "feasibility"
    assert config.from_dict(d).settings.constraint_handling == "feasibility"
    d["pso"]["constraint_handling"] = "deb"
    with pytest.raises(ConfigError, match=r"^pso.constraint_handling = 'deb' must be one of "
                                          r"penalty, feasibility$"):
        config.from_dict(d)


def test_the_feasibility_rule_resumes_bit_for_bit(fmu_path, tmp_path, monkeypatch):
    from optimizer import executor as executor_mod
    from optimizer import resume_campaign, run_campaign
    from optimizer.campaign import CampaignInterrupted
    d = tomllib.loads(config.paper_text())
    d["pso"].update(constraint_handling="feasibility", swarm_size=6, iterations=3)
    d["fmu"]["path"] = str(fmu_path)
    d["run"].update(workers=1, seed=2)
    cfg = config.from_dict(d)
    full = run_campaign(cfg.with_overrides(out=str(tmp_path / "full")), progress=False)
    real_map, calls = executor_mod.WorkerPool.map, {"n": 0}

    def interrupting(self, designs, conditions=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real_map(self, designs, conditions)
    monkeypatch.setattr(executor_mod.WorkerPool, "map", interrupting)
    with pytest.raises(CampaignInterrupted) as e:
        run_campaign(cfg.with_overrides(out=str(tmp_path / "cut")), progress=False)
    monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    resumed = resume_campaign(e.value.run_dir, progress=False, fmu=str(fmu_path))
    assert (resumed.best.design, resumed.best.objective, resumed.history) == \
        (full.best.design, full.best.objective, full.history)
    assert full.best.feasible is True


# -- workers for the work there is ---------------------------------------------------------

def test_more_workers_than_work_are_capped_and_said(fmu_path, tmp_path, capsys, monkeypatch):
    from optimizer import executor as executor_mod
    started = []
    real_init = executor_mod.WorkerPool.__init__

    def counting(self, spec, workers, limit=None):
        started.append(workers)
        real_init(self, spec, workers, limit)
    monkeypatch.setattr(executor_mod.WorkerPool, "__init__", counting)
    code = main(["--fmu", str(fmu_path), "--swarm-size", "2", "--iterations", "1",
                 "--workers", "64", "--quiet", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert started[0] == 2
    assert ("warning: run.workers = 64: each iteration has 2 simulations; starting 2 workers\n"
            in err)


def test_the_work_of_a_batch_is_its_designs_times_the_scenarios():
    from optimizer import campaign as campaign_mod
    robust = config.named("robust").with_overrides(swarm_size=1, workers=64)
    with pytest.warns(campaign_mod.CampaignWarning,
                      match=r"^run.workers = 64: each iteration has 12 simulations \(1 x 12 "
                            r"scenarios\); starting 12 workers$"):
        assert campaign_mod.local_workers(robust, campaign_mod.make_study(robust)) == 12
    robust = robust.with_overrides(workers=5)  # less than the work: as asked, no warning
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert campaign_mod.local_workers(robust, campaign_mod.make_study(robust)) == 5


# -- names, refusals and columns ------------------------------------------------------------

def _paper_dict(fmu_path) -> dict:
    d = tomllib.loads(config.paper_text())
    d["fmu"]["path"] = str(fmu_path)
    return d


def test_an_enumeration_is_given_by_name_in_a_config(fmu_path):
    from optimizer.campaign import check
    d = _paper_dict(fmu_path)
    d["fmu"]["parameters"] = {"road": "iso8608", "road_class": 3}
    d["scenarios"] = [{"name": "bump", "parameters": {"road": "bump"}},
                      {"name": "road", "parameters": {"road": 2}}]
    spec, _ = check(config.from_dict(d), fmu_path)
    assert dict(spec.parameters)["road"] == 2
    assert [dict(c.parameters)["road"] for c in spec.conditions] == [1, 2]
    d["scenarios"][0]["parameters"]["road"] = "iso"
    with pytest.raises(ConfigError) as e:
        check(config.from_dict(d), fmu_path)
    assert str(e.value) == ("scenarios.bump.parameters.road = 'iso' must be one of external (0), "
                            "bump (1), iso8608 (2), file (3)")


def test_a_bad_report_measure_is_named_as_report_measures(fmu_path):
    from optimizer.campaign import check
    d = _paper_dict(fmu_path)
    d["report"]["measures"][1]["running_output"] = "susp_defl_r_absmaxx"
    with pytest.raises(ConfigError) as e:
        check(config.from_dict(d), fmu_path)
    assert str(e.value) == ("report.measures[1].running_output = 'susp_defl_r_absmaxx' is not "
                            "a variable of the FMU")
    d["report"]["measures"][1]["running_output"] = "k_sf"   # a parameter, not an output
    with pytest.raises(ConfigError, match=r"^report.measures\[1\].running_output = 'k_sf' is "
                                          r"not an output of the FMU \(it is parameter\)$"):
        check(config.from_dict(d), fmu_path)


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0"])
def test_simulate_refuses_a_stop_time_that_is_not_finite_and_positive(value, fmu_path, capsys):
    assert main(["simulate", "--fmu", str(fmu_path), f"stop_time={value}"]) == 2
    assert capsys.readouterr().err == (f"error: simulate: stop_time = {value} must be finite "
                                       f"and > 0\n")


def test_simulate_prints_values_with_their_units(fmu_path, capsys):
    assert main(["simulate", "--fmu", str(fmu_path), "road_class=3"]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()}
    assert rows["k_sf"][1:] == ["N/m"] and rows["c_p"][1:] == ["N.s/m"]
    assert rows["stop_time"][1:] == ["s"] and rows["dt"][1:] == ["s"]
    assert rows["a_p_absmax"][1:] == ["m/s2"] and rows["tire_defl_f_absmax"][1:] == ["m"]
    assert rows["theta"][1:] == ["rad"]       # an output's final value, from its variable
    assert rows["road_class"][1:] == [] and rows["F"][1:] == []   # without a unit: none


def test_a_long_label_never_runs_into_the_next_column(fmu_path, tmp_path, capsys):
    text = _paper_with('baseline_label = "un-optimized"', 'baseline_label = "stock"')
    text = text.replace('best_label = "optimized"',
                        'best_label = "comfort optimum of the long name"')
    text = text.replace("[references.table2]", "[references.t2]")
    code, out, err, _, _ = _run(tmp_path, capsys, text, "--fmu", str(fmu_path),
                                "--swarm-size", "3", "--iterations", "0", "--workers", "1")
    assert code == 0, err
    head = out.splitlines()[0]
    labels = ["stock", "t2", "best found (infeasible)"
              if "best found (infeasible)" in head else "comfort optimum of the long name"]
    cells = [c for c in re.split(r"\s{2,}", head.strip()) if c]
    assert cells[:3] == labels


# -- legal, but almost surely not meant ------------------------------------------------------

def _warnings(fmu_path, capsys, *pairs) -> tuple[list[str], dict[str, str]]:
    assert main(["simulate", "--fmu", str(fmu_path), *pairs]) == 0
    out, err = capsys.readouterr()
    values = {line.split()[0]: line.split()[1] for line in out.splitlines()}
    return [line for line in err.splitlines() if line.startswith("warning:")], values


def test_a_bump_height_in_mm_is_warned_about(fmu_path, capsys):
    [line], values = _warnings(fmu_path, capsys, "h=50")
    assert line == "warning: h = 50 m: a bump higher than 1 m (h is in m: the paper's bump is 0.05 m)"
    assert float(values["a_p_absmax"]) > 9000                    # and it still runs as asked
    assert _warnings(fmu_path, capsys, "h=0.05")[0] == []
    assert _warnings(fmu_path, capsys, "h=50", "road=2")[0] == []  # no bump: h is not read


def _pothole(tmp_path):
    path = tmp_path / "pothole.csv"
    path.write_text("distance,height\n0,0\n38,0\n40,-0.05\n42,0\n100,0\n")
    return path


def test_a_road_file_the_road_does_not_read_is_warned_about(fmu_path, tmp_path, capsys):
    path = _pothole(tmp_path)
    [line], _ = _warnings(fmu_path, capsys, f"road_file={path}")
    assert line == f"warning: road_file = {str(path)!r} is not read: road = 1, not 3 (file)"
    lines, _ = _warnings(fmu_path, capsys, f"road_file={path}", "road=file", "road_x0=30",
                         "V=10")
    assert lines == []


def test_a_road_file_event_beyond_the_distance_driven_is_warned_about(fmu_path, tmp_path, capsys):
    # road_x0 = 5 m, V = 10 m/s, 3 s: the front wheel ends at 35 m, the pothole is at 38-42 m
    path = _pothole(tmp_path)
    run = (f"road_file={path}", "road=3", "road_x0=5", "V=10")
    [line], values = _warnings(fmu_path, capsys, *run)
    assert line == (f"warning: road_file {str(path)!r}: the wheels drive over 2.1 to 35 m of "
                    f"it, where it is flat; its height changes only between 38 and 42 m "
                    f"(road_x0 = 5 m, V = 10 m/s, 3 s)")
    assert float(values["a_p_absmax"]) == 0.0
    lines, values = _warnings(fmu_path, capsys, *run, "stop_time=4")  # reaches 45 m
    assert lines == [] and float(values["a_p_absmax"]) > 1.0


def test_a_campaign_shows_the_fmus_warnings_once(fmu_path, tmp_path, capsys):
    text = _paper_with("[fmu.parameters]          #", "[fmu.parameters]\nh = 50.0  #")
    code, out, err, _, _ = _run(tmp_path, capsys, text, "--fmu", str(fmu_path),
                                "--swarm-size", "3", "--iterations", "1", "--workers", "1")
    assert code == 0, err
    assert [line for line in err.splitlines() if line.startswith("warning:")] == [
        "warning: the FMU warns: h = 50 m: a bump higher than 1 m (h is in m: the paper's "
        "bump is 0.05 m)"]
