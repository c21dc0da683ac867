"""The outputs of a finished study: tables, result.json, the SSP files, report.md and the
plots.

Each file is written whole to a temporary name and renamed (:mod:`optimizer.atomic`), so a
run folder never holds half a file; all of them can be rewritten from the run store.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from . import default_fmu
from .config import CampaignConfig, ReportConfig
from .objective import metric_name
from .problem import Problem
from .report import plot_signals, report_markdown
from .atomic import atomic_write, write_csv, write_json
from .store import CampaignResult
from .trial import Trial


def write_tables(result: CampaignResult, trials: Iterable[Trial], problem: Problem,
                 run_dir: Path) -> None:
    """evaluations.csv (every design: its metrics in each scenario, the combined values, F),
    history.csv (per batch), the kind's own tables (pareto.csv, sobol.csv) and result.json."""
    study = result.study
    names = result.design_names
    metric_names = list(dict.fromkeys(n for t in trials for n in t.metrics))
    combined = problem.combined_labels

    def row(t: Trial):
        values = problem.combined(t.metrics) if combined else {}
        return [t.index, t.step, t.member, *[t.design[n] for n in names],
                *[t.metrics.get(n, "") for n in metric_names],
                *[values[c] for c in combined], t.objective, t.status.value, t.reason]

    write_csv(run_dir / "evaluations.csv",
              ["index", study.step_name, study.member_name, *names,
               *map(metric_name, metric_names), *combined,
               "objective", "status", "reason"], map(row, trials))
    cols = study.history_columns
    write_csv(run_dir / "history.csv", list(cols), ([h[k] for k in cols] for h in result.history))
    study.write_tables(result, run_dir)
    write_json(run_dir / "result.json", result.to_dict())


def step_of(cfg: CampaignConfig, stop_time: float) -> float:
    """The plant's communication step: one step over the run where the FMU reduces every
    measure itself, else the output interval (:class:`~optimizer.plant.FmuPlant`)."""
    return stop_time if all(m.running_output for m in cfg.measures) else cfg.fmu.output_interval


def write_handover(result: CampaignResult, cfg: CampaignConfig, fmu_path: Path,
                   run_dir: Path) -> list[str]:
    """The designs in SSP (:mod:`optimizer.ssp`) for the tools engineers work in: the
    kind's designs of note (``best.ssv``, ``knee.ssv``), ``baseline.ssv`` and
    ``reference-NAME.ssv`` (the design variables in the FMU's units), and per design of
    note a system package (``best.ssp``: the FMU, the design, each scenario's fixed values
    and stop time). Returns the files written."""
    from . import ssp
    from .campaign import plant_spec
    model = ssp.Model.read(fmu_path)
    names = result.design_names
    report = cfg.report
    noted = result.study.handed_over(result, report)
    sets = list(noted)
    if result.baseline is not None:
        sets.append(("baseline", report.baseline_label, result.baseline))
    sets += [(f"reference-{ssp.safe_stem(k)}", report.label(k), t)
             for k, t in result.references.items()]
    written = []
    for stem, label, t in sets:
        design = {n: t.design[n] for n in names}
        ssp.write_parameter_set(run_dir / f"{stem}.ssv", stem, design, model,
                                f"{label}: {cfg.name}")
        written.append(f"{stem}.ssv")
    spec = plant_spec(cfg, fmu_path)
    conditions = []
    for i in range(max(1, len(cfg.scenarios))):
        parameters, stop_time = spec.condition(i)
        conditions.append(ssp.Condition(cfg.scenarios[i].name if cfg.scenarios else "",
                                        dict(parameters), stop_time, step_of(cfg, stop_time)))
    read = list(dict.fromkeys(m.running_output or m.output for m in cfg.measures))
    for stem, label, t in noted:
        ssp.system_package(run_dir / f"{stem}.ssp", model, stem,
                           {n: t.design[n] for n in names}, conditions, read,
                           f"{label}: {cfg.name}")
        written.append(f"{stem}.ssp")
    return written


def plotted_designs(result: CampaignResult, report: ReportConfig) -> dict[str, dict[str, float]]:
    """The designs whose signals the figures show, by display label."""
    return {label: d.design for label, d in result.compared(report, " (this run)")}


def write_report(result: CampaignResult, cfg: CampaignConfig, problem: Problem,
                 series: dict[str, dict[str, dict[str, np.ndarray]]] | None, run_dir: Path,
                 trials: Iterable[Trial], record_series: bool = True) -> None:
    """The kind's plots, the configured signal figures, report.md and report.html.
    ``series``: the figures' signals by scenario name (``""``: the first), then by design
    label (``None``: not recorded, the figures are left as they are); ``record_series``:
    write them to signals.json too (:mod:`optimizer.histories`), as a run does."""
    from . import histories, html_report
    report = cfg.report
    if record_series and series is not None and report.figures:
        histories.write(series, run_dir)
    result.study.plot(result, cfg, trials, run_dir)
    designs = plotted_designs(result, report)
    for fig in report.figures if series is not None else ():
        shown = cfg.figure_scenario(fig)
        title = f"{fig.title} (scenario {shown})" if shown else fig.title
        plot_signals(series.get(fig.scenario, {}), [(s.output, s.label) for s in fig.signals],
                     run_dir / fig.file, title.strip(),
                     default_fmu.lift_off_levels(cfg, shown, designs,
                                                 [s.output for s in fig.signals]))
    atomic_write(run_dir / "report.md", report_markdown(result, cfg, problem, trials))
    html_report.write(result, cfg, problem, trials, series, run_dir)
