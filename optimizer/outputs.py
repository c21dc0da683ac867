"""The outputs of a finished campaign: tables, result.json, report.md and the plots.

Each file is written whole to a temporary name and renamed (:mod:`optimizer.results`), so a
run folder never holds half a file; all of them can be rewritten from the run store.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import plots
from .config import CampaignConfig, ReportConfig
from .problem import Problem
from .report import plot_convergence, plot_signals, report_markdown
from .results import atomic_write, write_csv, write_json
from .store import CampaignResult
from .study import Study
from .units import labelled

def write_tables(result: CampaignResult, records: list[dict], problem: Problem, study: Study,
                 run_dir: Path) -> None:
    """evaluations.csv (every design: its metrics in each scenario, the combined values, F),
    history.csv (per batch), the kind's own table (pareto.csv, sobol.csv) and result.json."""
    names = result.design_names
    metric_names = list(dict.fromkeys(n for r in records for n in r["metrics"]))
    combined = problem.combined_labels

    def row(r):
        values = problem.combined(_floats(r["metrics"])) if combined else {}
        return [r["index"], r["iteration"], r["particle"], *[r["design"][n] for n in names],
                *[r["metrics"].get(n, "") for n in metric_names],
                *[values[c] for c in combined], r["objective"], r["status"], r["reason"]]

    write_csv(run_dir / "evaluations.csv",
              ["index", study.step_name, study.member_name, *names, *metric_names, *combined,
               "objective", "status", "reason"], map(row, records))
    cols = study.history_columns
    write_csv(run_dir / "history.csv", list(cols), ([h[k] for k in cols] for h in result.history))
    if result.kind == "pareto":
        _write_front(result, problem, run_dir)
    if result.kind == "sensitivity":
        write_csv(run_dir / "sobol.csv",
                  ["measure", "variable", "S1", "S1_conf", "ST", "ST_conf", "failures"],
                  ([m, v, float(ix.S1[j]), float(ix.S1_conf[j]), float(ix.ST[j]),
                    float(ix.ST_conf[j]), ix.failures]
                   for m, ix in result.sensitivity.items() for j, v in enumerate(names)))
    write_json(run_dir / "result.json", result.to_dict())


def objective_labels(problem: Problem, units: dict[str, str] | None = None) -> list[str]:
    """The Pareto objectives' names: each term's value, with its weight if it is not 1 (and
    with its unit, given ``units``)."""
    labels = []
    for t in problem.objective.terms:
        name = t.label if problem.scenarios else t.measure.name
        name = labelled(name, units) if units else name
        labels.append(name if t.weight == 1 else f"{t.weight:g} {name}")
    return labels


def _write_front(result: CampaignResult, problem: Problem, run_dir: Path) -> None:
    names = result.design_names
    labels = [f"f{i} {label}" for i, label in enumerate(objective_labels(problem), start=1)]
    g = [f"g{i} {c.label if problem.scenarios else c.measure.name}"
         for i, c in enumerate(problem.objective.constraints, start=1)]
    metric_names = list(dict.fromkeys(n for d in result.front for n in d.metrics))
    rows = []
    for i, d in enumerate(result.front):
        gs = problem.objective.constraint_values(d.metrics, problem.scenarios)
        rows.append([i, int(i == result.knee), *[d.design[n] for n in names], *d.objectives,
                     *gs, *[d.metrics.get(n, "") for n in metric_names], d.objective])
    write_csv(run_dir / "pareto.csv",
              ["index", "knee", *names, *labels, *g, *metric_names, "objective"], rows)


def _floats(metrics: dict) -> dict[str, float]:
    """Metrics as a run folder's JSON holds them ("inf", "nan" as strings) back to floats."""
    return {k: float(v) for k, v in metrics.items()}


def plotted_designs(result: CampaignResult, report: ReportConfig) -> dict[str, dict[str, float]]:
    """The designs whose signals the figures show, by display label."""
    return {label: d.design for label, d in result.compared(report, " (this run)")}


def write_report(result: CampaignResult, cfg: CampaignConfig, problem: Problem,
                 series: dict[str, dict[str, dict[str, np.ndarray]]], run_dir: Path,
                 records: list[dict]) -> None:
    """The kind's plots, the configured signal figures and report.md. ``series``: the
    figures' signals by scenario name (``""``: the first), then by design label."""
    report = cfg.report
    refs = {report.label(k): v.objective for k, v in result.references.items()
            if math.isfinite(v.objective)}
    if result.kind == "pso":
        plot_convergence(result.history, run_dir / "convergence.png", refs)
    elif result.kind == "pareto":
        labels = objective_labels(problem, result.units)
        marks = {label: d.objectives for label, d in result.others(report)}
        plots.plot_pareto(np.array([d.objectives for d in result.front]).reshape(-1, len(labels)),
                          labels, run_dir / "pareto.png", marks, result.knee,
                          f"{cfg.name}: non-dominated designs")
        plots.plot_hypervolume([h["generation"] for h in result.history],
                               [h["hypervolume"] for h in result.history],
                               run_dir / "hypervolume.png", f"{cfg.name}: hypervolume")
    elif result.kind == "sensitivity":
        shown = {k: result.sensitivity[k] for k in problem.headline}
        plots.plot_sobol(result.design_names, shown, run_dir / "sobol.png",
                         f"{cfg.name}: Sobol indices")
    elif result.kind == "sweep" and len(result.design_names) <= 2:
        x, y = sweep_table(result, problem, records)
        limits = {c.label if problem.scenarios else c.measure.name: c.limit
                  for c in problem.objective.constraints}

        def named(key: str) -> str:
            return labelled(key, result.units)
        plots.plot_sweep(x, [named(n) for n in result.design_names],
                         {named(k): v for k, v in y.items()}, run_dir / "sweep.png",
                         f"{cfg.name}: sweep", {named(k): v for k, v in limits.items()})
    for fig in report.figures:
        shown = cfg.figure_scenario(fig)
        title = f"{fig.title} (scenario {shown})" if shown else fig.title
        plot_signals(series.get(fig.scenario, {}), [(s.output, s.label) for s in fig.signals],
                     run_dir / fig.file, title.strip())
    atomic_write(run_dir / "report.md", report_markdown(result, cfg, problem, records))


def sweep_table(result: CampaignResult, problem: Problem,
                records: list[dict]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A sweep's points and its headline measures (:attr:`Problem.headline`)."""
    x = np.array([[float(r["design"][n]) for n in result.design_names] for r in records])
    columns = {c: j for j, c in enumerate(problem.columns)}
    v = np.array([problem.vector(_floats(r["metrics"]), float(r["objective"]))
                  for r in records]).reshape(len(records), -1)
    return x.reshape(len(records), -1), {h: v[:, columns[h]] for h in problem.headline}
