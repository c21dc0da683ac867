"""The human-readable part of a run folder: report.md and the PNG plots."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .results import atomic_write


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    return f"{x:.6g}"


def _reduction(new: float, old: float) -> str:
    if not old:
        return "-"
    return f"{100.0 * (old - new) / abs(old):.1f} %"


def report_markdown(result, report) -> str:
    """A table of the baseline, the references and our optimum side by side
    (``report``: the config's :class:`~optimizer.config.ReportConfig`, for labels)."""
    cols = [(report.baseline_label, result.baseline)] + \
        [(report.label(k), v) for k, v in result.references.items()] + \
        [(f"{report.best_label} (this run)", result.best)]
    cols = [(name, d) for name, d in cols if d is not None]
    lines = [f"# Campaign `{result.config['name']}`, seed {result.seed}", "",
             f"PSO: {result.config['pso']['swarm_size']} particles, "
             f"{result.config['pso']['iterations']} iterations, {result.evaluations} evaluations "
             f"({result.failed_count} failed). FMU `{result.fmu['path']}` "
             f"(sha256 {result.fmu['sha256'][:12]}).", ""]
    head = "| quantity | " + " | ".join(n for n, _ in cols)
    if result.baseline is not None:
        head += " | " + " | ".join(f"reduction ({n})" for n, _ in cols[1:])
    lines += [head + " |", "|" + "---|" * (head.count("|"))]

    def row(label, getter, reduce=False):
        vals = [getter(d) for _, d in cols]
        cells = [_fmt(v) for v in vals]
        if result.baseline is not None:
            base = vals[0]
            cells += [_reduction(v, base) if reduce and v is not None and base is not None else ""
                      for v in vals[1:]]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")

    for name in result.design_names:
        row(f"`{name}`", lambda d, n=name: d.design.get(n))
    metric_names = list(dict.fromkeys(n for _, d in cols for n in d.metrics))
    for name in metric_names:
        row(f"`{name}`", lambda d, n=name: d.metrics.get(n), reduce=True)
    for i, c in enumerate(result.config["objective"]["constraints"], start=1):
        name = f"{c['output']}_{c['reduction']}"
        row(f"g{i} = `{name}` - {c['limit']:g}",
            lambda d, n=name, lim=c["limit"]: d.metrics[n] - lim if n in d.metrics else None)
    row("**F** (objective)", lambda d: d.objective, reduce=True)
    lines += ["", f"Reductions are relative to the {report.baseline_label} design "
              "(positive = lower); a constraint holds where g <= 0.", ""]
    return "\n".join(lines)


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
