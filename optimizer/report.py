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
    lines = [f"# Study `{result.config['name']}` ({result.kind}), seed {result.seed}", "",
             describe_line(result, problem), ""]
    if problem.scenarios:
        lines += _scenarios(problem, cfg.fmu.stop_time)
    if cols:
        lines += _designs(result, cols, problem, cfg)
    if problem.scenarios and cols and problem.measures:
        lines += _per_scenario(cols, problem, result.units)
    lines += result.study.report_section(result, cfg, trials)
    shown = result.study.plot_files(result)
    if shown:
        lines += ["## Plots", ""]
        for file, title in shown:
            lines += [f"`{file}`: {title}", "", f"![{title}]({file})", ""]
    if report.figures:
        lines += _figures(cfg)
    lines += ["The interactive page of this run, every table sortable, is `report.html` "
              "(it opens offline).", ""]
    return "\n".join(lines)


def describe_line(result, problem) -> str:
    """The study's algorithm, budget, evaluations and FMU, one line."""
    sims = (f", {result.simulations} simulations in {len(problem.scenarios)} scenarios"
            if problem.scenarios else "")
    return (f"{result.study.describe()}; {result.evaluations} evaluations{sims} "
            f"({result.failed_count} failed). FMU `{result.fmu['path']}` "
            f"(sha256 {result.fmu['sha256'][:12]}).")


def on_bounds(design: dict[str, float], cfg) -> list[tuple[str, str]]:
    """The variables of ``design`` on a bound of the box, as ``(name, "lower"|"upper")``
    (within a millionth of the variable's range: the algorithms clip to the bounds)."""
    out = []
    for d in cfg.design:
        x, tol = design.get(d.name), 1e-6 * (d.upper - d.lower)
        if x is None:
            continue
        if abs(x - d.lower) <= tol:
            out.append((d.name, "lower"))
        elif abs(x - d.upper) <= tol:
            out.append((d.name, "upper"))
    return out


def bounds_lines(result, cfg, cols) -> list[str]:
    """For each of the study's own designs of note with variables on a bound of the box:
    a line saying so (there the box, not the physics, decided)."""
    own = {label for label, _ in result.study.own(result, cfg.report, " (this run)")}
    lines = []
    for label, d in cols:
        hits = on_bounds(d.design, cfg) if label in own else []
        if hits:
            where = ", ".join(f"`{n}` on its {side} bound" for n, side in hits)
            lines.append(f"{label}: {where}. The design box, not the physics, stopped "
                         f"{'it' if len(hits) == 1 else 'them'}; a wider box may do better.")
    return lines


def _figures(cfg) -> list[str]:
    """The configured signal figures, each under the scenario it was simulated in."""
    from .default_fmu import lift_off_levels
    lines = ["## Figures", ""]
    for f in cfg.report.figures:
        shown = cfg.figure_scenario(f)
        where = f" (scenario `{shown}`)" if cfg.scenarios else ""
        lines += [f"`{f.file}`: {f.title or ', '.join(s.label for s in f.signals)}{where}", "",
                  f"![{f.title or f.file}]({f.file})", ""]
        if cfg.stop_time_of(shown) > WINDOW:
            lines += [f"The record is longer than {WINDOW:g} s: the figure shows the "
                      f"{WINDOW:g} s around the largest excursion of `{f.signals[0].output}` "
                      f"(its title names them); `report.html` has the whole record.", ""]
        levels = lift_off_levels(cfg, shown, {}, [s.output for s in f.signals])
        known = [f"`{s.output}`" for s in f.signals if s.output in levels]
        if known:
            lines += [f"Dashed on {', '.join(known)}: where the wheel lifts off (the dynamic tire "
                      "force at minus the static load, from the run's masses and geometry).", ""]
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


def _designs(result, cols, problem, cfg) -> list[str]:
    report = cfg.report
    lines = []
    head = "| quantity | " + " | ".join(n for n, _ in cols)
    reductions = result.baseline is not None and len(cols) > 1
    if reductions:
        head += " | " + " | ".join(f"{n}: reduction from {report.baseline_label}"
                                   for n, _ in cols[1:])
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
    mixed = mixed_units(problem, result.units)
    row("**F** (objective" + ("; it adds terms of different units)" if mixed else ")"),
        lambda d: d.objective, reduce=not mixed)
    lines.append("")
    if reductions:
        lines.append(f"Reductions are relative to the {report.baseline_label} design "
                     "(positive = lower; none for a quantity that is not positive there"
                     + (", nor for F, whose terms have different units" if mixed else "")
                     + ").")
    if problem.objective.constraints:
        lines += ["A constraint holds where g <= 0.", ""]
        lines += [f"- {name}: {violated(d.violations)}" for name, d in cols]
    bounds = bounds_lines(result, cfg, cols)
    if bounds:
        lines += [""] + [f"- {b}" for b in bounds]
    return lines + [""]


def mixed_units(problem, units: dict[str, str]) -> bool:
    """Whether F adds terms of different units (a reduction of it then means nothing)."""
    from .units import unit_of
    terms = problem.objective.terms
    return len({unit_of(t.label if problem.scenarios else t.measure.name, units)
                for t in terms}) > 1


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
    """Best and mean F per iteration; the other designs' F (the baseline, the references) as
    dashed lines where they fall near the curves, else named in a note (a far one would
    squeeze the curves flat). A log scale only where the curves span more than a decade."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6, 4.3))
    k = [h["iteration"] for h in history]
    best = np.array([h["best"] for h in history], float)
    mean = np.array([h["mean"] for h in history], float)
    ax.plot(k, best, label="best F")
    ax.plot(k, mean, label="swarm mean F (finite)", alpha=0.7)
    shown = np.concatenate([best[np.isfinite(best)], mean[np.isfinite(mean)]])
    lo, hi = (float(shown.min()), float(shown.max())) if shown.size else (1.0, 1.0)
    log = lo > 0 and hi / lo > 10
    far = []
    for name, f in (references or {}).items():
        if lo / 2 <= f <= 2 * hi or (not log and lo - (hi - lo) <= f <= hi + (hi - lo)):
            ax.axhline(f, linestyle="--", linewidth=1, color="gray")
            ax.annotate(f"{name}: F = {f:.4g}", (k[-1], f), ha="right", va="bottom", fontsize=8)
        else:
            far.append(f"{name}: F = {f:.4g}")
    if far:
        ax.text(0.98, 0.97, "off the axes:\n" + "\n".join(far), transform=ax.transAxes,
                ha="right", va="top", fontsize=8, color="dimgray",
                bbox={"facecolor": "white", "edgecolor": "lightgray", "alpha": 0.9})
    if log:
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective F")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8,
              frameon=False)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


#: A signal figure (PNG) of a longer record shows a window this long (s); the page keeps
#: every sample, zoomable.
WINDOW = 10.0


def record_span(series: dict[str, dict[str, np.ndarray]]) -> tuple[float, float] | None:
    """The first and last time over the designs' records; ``None`` without samples."""
    times = [np.asarray(s["time"], float) for s in series.values() if len(s["time"])]
    if not times:
        return None
    return float(min(t[0] for t in times)), float(max(t[-1] for t in times))


def window(series: dict[str, dict[str, np.ndarray]], output: str,
           length: float = WINDOW) -> tuple[float, float] | None:
    """The ``length`` s a figure of a record longer than that shows: centred on the time of
    the largest excursion ``|y - mean(y)|`` of ``output`` over the designs (finite samples),
    moved inside the record; ``None`` for a record no longer than ``length``."""
    span = record_span(series)
    if span is None or span[1] - span[0] <= length:
        return None
    largest, at = -1.0, span[0] + length / 2
    for s in series.values():
        if output not in s:
            continue
        y = np.asarray(s[output], float)
        ok = np.isfinite(y)
        if not ok.any():
            continue
        excursion = np.where(ok, np.abs(y - y[ok].mean()), -1.0)
        i = int(np.argmax(excursion))
        if excursion[i] > largest:
            largest, at = float(excursion[i]), float(np.asarray(s["time"], float)[i])
    start = min(max(at - length / 2, span[0]), span[1] - length)
    return start, start + length


def lift_off_lines(levels: dict[str, float], unit: str = "N") -> list[tuple[float, str]]:
    """The lift-off lines of one panel from ``{design label: level}``: one line where every
    design's static load is the same, else one per level naming its designs."""
    by_level: dict[float, list[str]] = {}
    for label, level in levels.items():
        by_level.setdefault(level, []).append(label)
    if len(by_level) == 1:
        level = next(iter(by_level))
        return [(level, f"wheel lift-off: dynamic force = -static load = {level:.0f} {unit}")]
    return [(level, f"lift-off of {', '.join(labels)}: {level:.0f} {unit}")
            for level, labels in by_level.items()]


def plot_signals(series: dict[str, dict[str, np.ndarray]], outputs: list[tuple[str, str]],
                 path: Path, title: str,
                 levels: dict[str, dict[str, float]] | None = None) -> None:
    """One panel per ``(output, label)``, one line per design (as the paper's Figs. 2 and 3);
    one legend above the panels, where it covers no data. A record longer than
    :data:`WINDOW` is shown in the window :func:`window` picks on the first output, named
    in the title. ``levels``: per output, each design's lift-off level (the static load's
    negative, :func:`optimizer.default_fmu.lift_off_levels`), drawn as a dashed line and
    labelled. Dense traces are layered: the first design wide and light underneath, the
    others thinner on top, so that no curve hides another."""
    from .units import display_label
    plt = _figure()
    fig, axes = plt.subplots(len(outputs), 1, figsize=(7, 2.6 * len(outputs) + 0.5),
                             sharex=True, squeeze=False)
    shown = window(series, outputs[0][0]) if outputs else None
    dense = max((len(s["time"]) for s in series.values()), default=0) > 4000
    for ax, (name, label) in zip(axes[:, 0], outputs):
        for k, (design, s) in enumerate(series.items()):
            if name not in s:
                continue
            t, y = np.asarray(s["time"], float), np.asarray(s[name], float)
            if shown is not None:
                inside = (t >= shown[0]) & (t <= shown[1])
                t, y = t[inside], y[inside]
            style = ({"linewidth": 1.8, "alpha": 0.45} if k == 0 else
                     {"linewidth": 0.8, "alpha": 0.9}) if dense else {"linewidth": 1.5, "alpha": 1.0}
            ax.plot(t, y, label=design, color=f"C{k % 10}", zorder=2 + k, **style)
        for level, text in lift_off_lines((levels or {}).get(name, {})):
            ax.axhline(level, color="black", linestyle="--", linewidth=1, zorder=1)
            ax.annotate(text, (0.01, level), xycoords=("axes fraction", "data"),
                        xytext=(0, 3), textcoords="offset points", fontsize=7, va="bottom",
                        zorder=20, bbox={"facecolor": "white", "edgecolor": "none",
                                         "alpha": 0.8, "pad": 1})
        ax.set_ylabel(display_label(label))
        ax.grid(True, alpha=0.3)
    if shown is not None:
        axes[-1, 0].set_xlim(*shown)
        start, end = record_span(series)
        title = (f"{title}\n{shown[1] - shown[0]:g} s of {end - start:g} s: "
                 f"t = {shown[0]:.4g} to {shown[1]:.4g} s, around the largest excursion of "
                 f"{display_label(outputs[0][1])}")
    axes[-1, 0].set_xlabel("time (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.suptitle(title, **({} if shown is None else {"fontsize": 10}))
    height = 2.6 * len(outputs) + 0.5
    top = 1 - (0.4 if shown is None else 0.6) / height
    if handles:
        fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 3), fontsize=8,
                   bbox_to_anchor=(0.5, top), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, top - 0.3 / height))
    _save(fig, path)
    plt.close(fig)
