"""The human-readable part of a run folder: report.md and the PNG plots."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .units import suffix


def fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    return f"{x:.6g}"


def reduction(new: float, old: float) -> float | None:
    """``100 (old - new) / old``, the percent reduction from ``old``, or ``None`` where a
    reduction means nothing: unless ``old > 0`` and ``new >= 0`` (a magnitude such as an
    acceleration, a DLC or F). A signed quantity (a minimum tire force, higher is better,
    negative where the wheel pulls) has no reduction: -120 N to 890 N is not "-837 %"."""
    if not (old > 0.0 and new >= 0.0):
        return None
    return 100.0 * (old - new) / old


def _reduction(new: float, old: float) -> str:
    r = reduction(new, old)
    return "-" if r is None else f"{r:.1f} %"


def report_markdown(result, cfg, problem, trials=()) -> str:
    """report.md: the study's designs of note beside the baseline and the references (the
    values its objective reads, then each measure per scenario), and the kind's section.
    ``cfg``: the :class:`~optimizer.config.CampaignConfig`; ``problem``: its
    :class:`~optimizer.problem.Problem`; ``trials``: the evaluations (a sweep counts where
    its constraints hold)."""
    report = cfg.report
    cols = result.compared(report, " (this run)")
    sims = (f", {result.simulations} simulations in {len(problem.scenarios)} scenarios"
            if problem.scenarios else "")
    lines = [f"# Study `{result.config['name']}` ({result.kind}), seed {result.seed}", "",
             f"{result.study.describe()}; {result.evaluations} evaluations{sims} "
             f"({result.failed_count} failed). FMU `{result.fmu['path']}` "
             f"(sha256 {result.fmu['sha256'][:12]}).", ""]
    if problem.scenarios:
        lines += _scenarios(problem, cfg.fmu.stop_time)
    if cols:
        lines += _designs(result, cols, problem, report)
    if problem.scenarios and cols and problem.measures:
        lines += _per_scenario(cols, problem, result.units)
    lines += result.study.report_section(result, cfg, trials)
    if report.figures:
        lines += _figures(cfg)
    return "\n".join(lines)


def _figures(cfg) -> list[str]:
    """The configured signal figures, each under the scenario it was simulated in."""
    lines = ["## Figures", ""]
    for f in cfg.report.figures:
        where = f" (scenario `{cfg.figure_scenario(f)}`)" if cfg.scenarios else ""
        lines += [f"`{f.file}`: {f.title or ', '.join(s.label for s in f.signals)}{where}", "",
                  f"![{f.title or f.file}]({f.file})", ""]
    return lines


def _scenarios(problem, stop_time: float) -> list[str]:
    lines = ["## Scenarios", "", "| scenario | weight | stop time (s) | parameters |",
             "|---|---|---|---|"]
    for s in problem.scenarios:
        params = ", ".join(f"`{k}` = {v}" for k, v in s.parameters.items())
        stop = f"{stop_time if s.stop_time is None else s.stop_time:g}"
        lines.append(f"| `{s.name}` | {s.weight:g} | {stop} | {params} |")
    rules = ", ".join(f"`{x.label}`" for x in list(problem.objective.terms)
                      + list(problem.objective.constraints))
    if not rules:  # a calibration's residuals: every experiment's, together
        return lines + [""]
    return lines + ["", f"Each value the objective reads combines the scenarios by its rule "
                    f"(weighted `mean`, `max`, or one scenario's value): {rules}.", ""]


def _designs(result, cols, problem, report) -> list[str]:
    lines = []
    head = "| quantity | " + " | ".join(n for n, _ in cols)
    reductions = result.baseline is not None and len(cols) > 1
    if reductions:
        head += " | " + " | ".join(f"reduction ({n})" for n, _ in cols[1:])
    lines += [head + " |", "|" + "---|" * (head.count("|"))]

    def row(label, getter, reduce=False):
        vals = [getter(d) for _, d in cols]
        cells = [fmt(v) for v in vals]
        if reductions:
            base = vals[0]
            cells += [_reduction(v, base) if reduce and v is not None and base is not None else ""
                      for v in vals[1:]]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    def named(key: str) -> str:
        return f"`{key}`{suffix(key, result.units)}"

    for name in result.design_names:
        row(named(name), lambda d, n=name: d.design.get(n))
    sc = problem.scenarios
    if sc:  # the combined values the objective reads; each scenario's follow
        for t in problem.objective.terms:
            row(named(t.label), lambda d, t=t: t.value(d.metrics, sc), reduce=True)
    else:
        metric_names = list(dict.fromkeys(n for _, d in cols for n in d.metrics))
        for name in metric_names:
            row(named(name), lambda d, n=name: d.metrics.get(n), reduce=True)
    for i, c in enumerate(problem.objective.constraints, start=1):
        name = c.label if sc else c.measure.name
        g = (f"`{name}` - {c.limit:g}" if c.sense == "max" else f"{c.limit:g} - `{name}`")
        row(f"g{i} = {g}{suffix(name, result.units)}",
            lambda d, c=c: c.g(c.value(d.metrics, sc)) if d.metrics else None)
    if problem.objective.constraints:
        row("**feasible**", lambda d: "yes" if d.feasible else "**no**")
    row("**F** (objective)", lambda d: d.objective, reduce=True)
    lines.append("")
    if reductions:
        lines.append(f"Reductions are relative to the {report.baseline_label} design "
                     "(positive = lower; none for a quantity that is not positive there).")
    if problem.objective.constraints:
        lines += ["A constraint holds where g <= 0.", ""]
        lines += [f"- {name}: {violated(d.violations)}" for name, d in cols]
    return lines + [""]


def violated(violations: list[dict] | None) -> str:
    """``feasible (every constraint holds)``, or ``**infeasible**: DLC_r[max] = 0.3505 > 0.35
    (by 0.0005); ...``: what a design violates, by how much."""
    if not violations:
        return "feasible (every constraint holds)"
    return "**infeasible**: " + "; ".join(
        f"`{v['measure']}` = {fmt(v['value'])} {'>' if v['relation'] == '<=' else '<'} "
        f"{v['limit']:g} (by {v['by']:.3g})" for v in violations)


def _per_scenario(cols, problem, units: dict[str, str]) -> list[str]:
    from .objective import scenario_key
    lines = ["## Every measure per scenario", ""]
    for m in problem.measures:
        lines += [f"`{m.name}`{suffix(m.name, units)}:", "", "| scenario | " + " | ".join(n for n, _ in cols) + " |",
                  "|" + "---|" * (len(cols) + 1)]
        for s in problem.scenarios:
            cells = [fmt(d.metrics.get(scenario_key(s.name, m.name))) for _, d in cols]
            lines.append(f"| `{s.name}` | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _figure():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write(path, buf.getvalue())


def plot_convergence(history: list[dict], path: Path,
                     references: dict[str, float] | None = None) -> None:
    """Best and mean F per iteration; reference designs' F as dashed lines."""
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    k = [h["iteration"] for h in history]
    ax.plot(k, [h["best"] for h in history], label="best F")
    ax.plot(k, [h["mean"] for h in history], label="swarm mean F (finite)", alpha=0.7)
    for name, f in (references or {}).items():
        ax.axhline(f, linestyle="--", linewidth=1, color="gray")
        ax.annotate(f"{name}: F = {f:.4g}", (k[-1], f), ha="right", va="bottom", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective F")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_signals(series: dict[str, dict[str, np.ndarray]], outputs: list[tuple[str, str]],
                 path: Path, title: str) -> None:
    """One panel per ``(output, label)``, one line per design (as the paper's Figs. 2 and 3)."""
    plt = _figure()
    fig, axes = plt.subplots(len(outputs), 1, figsize=(7, 2.6 * len(outputs)), sharex=True,
                             squeeze=False)
    for ax, (name, label) in zip(axes[:, 0], outputs):
        for design, s in series.items():
            if name in s:
                ax.plot(s["time"], s[name], label=design)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
