"""The outputs of a finished campaign: tables, result.json, report.md and the plots.

Each file is written whole to a temporary name and renamed (:mod:`optimizer.results`), so a
run folder never holds half a file; all of them can be rewritten from the run store.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .config import ReportConfig
from .report import plot_convergence, plot_signals, report_markdown
from .results import atomic_write, write_csv, write_json
from .store import CampaignResult

HISTORY_COLUMNS = ("iteration", "evaluations", "best", "mean", "spread", "failed")


def write_tables(result: CampaignResult, records: list[dict], run_dir: Path) -> None:
    """evaluations.csv (every evaluation), history.csv (per iteration) and result.json."""
    names = result.design_names
    metric_names = list(dict.fromkeys(n for r in records for n in r["metrics"]))
    write_csv(run_dir / "evaluations.csv",
              ["index", "iteration", "particle", *names, *metric_names, "objective", "status",
               "reason"],
              ([r["index"], r["iteration"], r["particle"], *[r["design"][n] for n in names],
                *[r["metrics"].get(n, "") for n in metric_names], r["objective"], r["status"],
                r["reason"]] for r in records))
    write_csv(run_dir / "history.csv", list(HISTORY_COLUMNS),
              ([h[k] for k in HISTORY_COLUMNS] for h in result.history))
    write_json(run_dir / "result.json", result.to_dict())


def plotted_designs(result: CampaignResult, report: ReportConfig) -> dict[str, dict[str, float]]:
    """The designs whose signals the figures show, by display label."""
    designs = {}
    if result.baseline is not None:
        designs[report.baseline_label] = result.baseline.design
    designs.update({report.label(k): v.design for k, v in result.references.items()})
    designs[f"{report.best_label} (this run)"] = result.best.design
    return designs


def write_report(result: CampaignResult, report: ReportConfig,
                 series: dict[str, dict[str, np.ndarray]], run_dir: Path) -> None:
    """convergence.png, the configured signal figures and report.md."""
    refs = {report.label(k): v.objective for k, v in result.references.items()
            if math.isfinite(v.objective)}
    plot_convergence(result.history, run_dir / "convergence.png", refs)
    for fig in report.figures:
        plot_signals(series, [(s.output, s.label) for s in fig.signals], run_dir / fig.file,
                     fig.title)
    atomic_write(run_dir / "report.md", report_markdown(result, report))
