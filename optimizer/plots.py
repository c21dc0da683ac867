"""Plots of the study kinds: Pareto fronts, hypervolume, Sobol indices, sweeps.

Every function renders one PNG to ``path``. Figures are built as plain
:class:`matplotlib.figure.Figure` objects, not through ``pyplot``: such a figure is
never registered in pyplot's global figure list, so nothing leaks however many plots a
study writes, it is safe from worker threads, and it does not switch the caller's
backend. PNG output goes through matplotlib's Agg renderer as in :mod:`.report`. The
bytes are rendered into memory and written with :func:`~optimizer.atomic.atomic_write`,
so a run folder never holds half a PNG.

Inputs may be plain lists or arrays. Non-finite values (failed evaluations) are
left out and noted on the plot, never a crash; malformed arguments (wrong shapes or
lengths) raise :class:`ValueError` naming the argument.
"""
from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from .atomic import atomic_write
from .units import display, display_label

if TYPE_CHECKING:
    # Only for the hints: importing sensitivity pulls in SALib, which a Pareto or sweep
    # plot does not need. Any object with S1, S1_conf, ST, ST_conf, failures will do.
    from matplotlib.figure import Figure

    from .sensitivity import Indices

_DPI = 110          # as report.py
_MAX_COLS = 3       # panels per row in grids of measures


# ---------------------------------------------------------------- shared helpers

def _figure(**kw) -> "Figure":
    """A new figure; matplotlib is imported on first use, so that commands that plot
    nothing (``simulate``, ``studies``, ``config``) do not pay its 0.4 s import."""
    from matplotlib.figure import Figure
    return Figure(**kw)


def _grid(n_panels: int, width: float = 4.2, height: float = 3.4) -> tuple[Figure, list]:
    """A figure with ``n_panels`` axes (at least one, for a message) in rows of at most
    ``_MAX_COLS``; spare axes hidden."""
    n = max(n_panels, 1)
    cols = min(n, _MAX_COLS)
    rows = math.ceil(n / cols)
    fig = _figure(figsize=(width * cols, height * rows))
    axes = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def _save(fig: Figure, path: Path, title: str) -> None:
    """Title, lay out, render to memory and write atomically."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    atomic_write(Path(path), buf.getvalue())


def _note(ax, text: str, y: float = 0.5) -> None:
    """A message across a panel (empty data, undefined indices), at height ``y`` in axes
    units; boxed so that it stays readable over any marker drawn under it."""
    ax.text(0.5, y, text, transform=ax.transAxes, ha="center", va="center",
            fontsize=10, color="dimgray", wrap=True,
            bbox={"facecolor": "white", "edgecolor": "lightgray", "alpha": 0.9})


def _legend(ax) -> None:
    """A legend only when something is labelled (an empty legend warns)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)


# ---------------------------------------------------------------- Pareto front

def _front_array(F, labels: Sequence[str]) -> np.ndarray:
    """``F`` as an (n, k) float array; an empty ``F`` of any shape takes k from ``labels``."""
    F = np.asarray(F, dtype=float)
    if F.size == 0:
        # An empty front often arrives as [] (shape (0,)), which carries no k.
        k = F.shape[1] if F.ndim == 2 and F.shape[1] else len(labels)
        F = F.reshape(0, k)
    if F.ndim != 2:
        raise ValueError(f"F must be a 2-D array (n, k), got shape {F.shape}")
    k = F.shape[1]
    if k not in (2, 3):
        raise ValueError(f"F must have k = 2 or 3 objectives (columns), got k = {k}")
    if len(labels) != k:
        raise ValueError(f"labels has {len(labels)} entries, F has k = {k} objectives")
    return F


def _mark_arrays(marks: Mapping[str, Sequence[float]], k: int) -> dict[str, np.ndarray]:
    """Each mark as a float k-vector (a wrong length is a caller's bug: ValueError)."""
    out = {}
    for name, v in marks.items():
        v = np.asarray(v, dtype=float).ravel()
        if len(v) != k:
            raise ValueError(f"marks[{name!r}] has {len(v)} values, F has k = {k} objectives")
        out[name] = v
    return out


def _pareto_panel(fig, ax, F: np.ndarray, i: int, j: int, labels: Sequence[str],
                  marks: dict[str, np.ndarray], knee: int | None, third: int | None) -> None:
    """Objectives ``i`` and ``j`` of the front (coloured by objective ``third``, so that a
    point that looks dominated in this projection shows why it is not), the marked designs
    and the knee. The axes fit the front; a mark far outside them is named in a note."""
    if len(F):
        colour = {} if third is None else {"c": F[:, third], "cmap": "viridis"}
        sc = ax.scatter(F[:, i], F[:, j], s=16, alpha=0.85, label=f"non-dominated ({len(F)})",
                        **({"color": "tab:blue"} if third is None else colour))
        if third is not None:
            fig.colorbar(sc, ax=ax, label=labels[third])
    else:
        _note(ax, "no feasible design", y=0.9)  # high: marks may sit in the middle
    if knee is not None:
        ax.scatter([F[knee, i]], [F[knee, j]], s=140, marker="*", color="tab:red",
                   edgecolor="black", zorder=5, label="knee")
    symbols = "sD^vP<>Xph"
    limits = [_fit(F[:, q], [v[q] for v in marks.values()]) if len(F) else None
              for q in (i, j)]
    for n, (name, v) in enumerate(marks.items()):
        if not np.all(np.isfinite(v)):
            # Keep the design in the legend so its absence is visible, not silent.
            ax.plot([], [], " ", label=f"{name} (not finite, not shown)")
            continue
        if limits[0] and not all(lim[0] <= v[q] <= lim[1] for lim, q in zip(limits, (i, j))):
            out = [f"{labels[q].split(' (')[0]} = {v[q]:.4g}" for lim, q in
                   zip(limits, (i, j)) if not lim[0] <= v[q] <= lim[1]]
            ax.plot([], [], " ", label=f"{name}: off the axes ({', '.join(out)})")
            continue
        ax.scatter([v[i]], [v[j]], s=60, marker=symbols[n % len(symbols)],
                   edgecolor="black", zorder=4, label=name)
    if limits[0]:
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
    ax.set_xlabel(labels[i])
    ax.set_ylabel(labels[j])
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _fit(values: np.ndarray, marks: Sequence[float]) -> tuple[float, float]:
    """Axis limits around ``values`` (a front's objective), widened to take in a mark
    unless that would make the front a sliver (more than 4 times its span)."""
    lo, hi = float(np.min(values)), float(np.max(values))
    span = hi - lo or abs(hi) or 1.0
    for m in marks:
        if np.isfinite(m) and min(lo, m) >= lo - 1.5 * span and max(hi, m) <= hi + 1.5 * span:
            lo, hi = min(lo, m), max(hi, m)
    pad = 0.08 * (hi - lo or span)
    return lo - pad, hi + pad


def plot_pareto(F: np.ndarray, labels: Sequence[str], path: Path,
                marks: Mapping[str, Sequence[float]] = {}, knee: int | None = None,
                title: str = "") -> None:
    """Scatter of a non-dominated set ``F`` (n, k), k = 2 or 3 objectives, minimized.

    k = 2 gives one panel; k = 3 gives the pairwise panels (0, 1), (0, 2), (1, 2), each
    coloured by the third objective. ``marks`` maps a label (e.g. "un-optimized") to a
    k-vector of objectives of another design; a mark with any non-finite value is not
    drawn but listed in the legend as "not finite", one far outside the front is named in a
    note. ``knee`` is an index into ``F`` drawn as a star. An empty ``F`` (n = 0, also
    ``[]``) writes a figure saying "no feasible design".

    Raises ValueError if k is not 2 or 3, ``len(labels) != k``, a mark is not a
    k-vector, or ``knee`` is not an index into ``F``.
    """
    F = _front_array(F, labels)
    labels = [display_label(label) for label in labels]
    k = F.shape[1]
    mk = _mark_arrays(marks, k)
    if knee is not None and not 0 <= int(knee) < len(F):
        raise ValueError(f"knee = {knee!r} is not an index into F with {len(F)} rows")
    pairs = [(0, 1)] if k == 2 else [(0, 1), (0, 2), (1, 2)]
    fig = _figure(figsize=(6.2 * len(pairs), 4.8))
    axes = fig.subplots(1, len(pairs), squeeze=False)[0]
    for ax, (i, j) in zip(axes, pairs):
        third = ({0, 1, 2} - {i, j}).pop() if k == 3 else None
        _pareto_panel(fig, ax, F, i, j, labels, mk, None if knee is None else int(knee),
                      third)
    _save(fig, path, title)


# ---------------------------------------------------------------- hypervolume

def plot_hypervolume(generations: Sequence[int], hypervolume: Sequence[float], path: Path,
                     title: str = "") -> None:
    """Hypervolume of the front per generation, a line with markers.

    Non-finite values leave a gap. Raises ValueError if the two sequences differ in length.
    """
    g = np.asarray(generations, dtype=float).ravel()
    hv = np.asarray(hypervolume, dtype=float).ravel()
    if len(g) != len(hv):
        raise ValueError(f"hypervolume has {len(hv)} values, generations has {len(g)}")
    fig = _figure(figsize=(6, 4))
    ax = fig.subplots()
    if len(g):
        ax.plot(g, hv, marker="o", markersize=4)
    else:
        _note(ax, "no generations")
    ax.set_xlabel("generation")
    ax.set_ylabel("hypervolume")
    ax.grid(True, alpha=0.3)
    _save(fig, path, title)


# ---------------------------------------------------------------- Sobol indices

def _defined(ix: Indices) -> bool:
    """Indices are usable only without failures and with finite S1 and ST."""
    return (ix.failures == 0 and bool(np.all(np.isfinite(np.asarray(ix.S1, float))))
            and bool(np.all(np.isfinite(np.asarray(ix.ST, float)))))


def _check_lengths(variables: Sequence[str], name: str, ix: Indices) -> None:
    """Every index array has one entry per variable."""
    for field in ("S1", "S1_conf", "ST", "ST_conf"):
        n = np.asarray(getattr(ix, field), dtype=float).ravel().size
        if n != len(variables):
            raise ValueError(f"indices[{name!r}].{field} has {n} values, "
                             f"variables has {len(variables)}")


def _conf(c) -> np.ndarray:
    """Confidence half-widths for error bars; a non-finite one is drawn as none."""
    c = np.asarray(c, dtype=float).ravel()
    return np.where(np.isfinite(c), np.abs(c), 0.0)


def _undefined_text(ix: Indices) -> str:
    """Why a measure's indices are missing."""
    if ix.failures:
        return f"undefined: {ix.failures} failed evaluations"
    return "undefined: indices not finite"


def _sobol_panel(ax, variables: Sequence[str], name: str, ix: Indices) -> None:
    """Grouped bars S1 | ST per variable with 95 % confidence error bars."""
    ax.set_title(name, fontsize=10)
    pos = np.arange(len(variables))
    ax.set_xticks(pos, list(variables), rotation=30, ha="right", fontsize=8)
    if not _defined(ix):
        _note(ax, _undefined_text(ix))
        return
    w = 0.38
    ax.bar(pos - w / 2, np.asarray(ix.S1, float).ravel(), w, yerr=_conf(ix.S1_conf),
           capsize=2, label="S1 (first order) ± 95 % interval")
    ax.bar(pos + w / 2, np.asarray(ix.ST, float).ravel(), w, yerr=_conf(ix.ST_conf),
           capsize=2, label="ST (total) ± 95 % interval")
    # Estimated S1 can dip below 0; the zero line shows that is noise, not a value.
    ax.axhline(0.0, color="black", linewidth=0.6)
    ax.set_ylabel("Sobol index")
    ax.grid(True, axis="y", alpha=0.3)
    _legend(ax)


def plot_sobol(variables: Sequence[str], indices: Mapping[str, Indices], path: Path,
               title: str = "") -> None:
    """Sobol indices: one panel per measure (``indices``' keys in order, rows of 3).

    Each panel has grouped bars S1 and ST per variable with error bars from
    ``S1_conf`` / ``ST_conf``. A measure with failures (or non-finite indices) gets a
    panel saying "undefined: N failed evaluations". An empty mapping writes a figure
    saying "no measures". Raises ValueError if an index array's length differs from
    ``len(variables)``.
    """
    for name, ix in indices.items():
        if _defined(ix):
            _check_lengths(variables, name, ix)
    width = max(4.2, 0.55 * len(variables) + 1.5)  # room for the variable names
    fig, axes = _grid(len(indices), width=width, height=3.6)
    if not indices:
        _note(axes[0], "no measures")
    for ax, (name, ix) in zip(axes, indices.items()):
        _sobol_panel(ax, variables, name, ix)
    _save(fig, path, title)


def ranking(variables: Sequence[str], indices: Indices) -> list[tuple[str, float, float]]:
    """The variables by total index ST, largest first, as ``(name, ST, S1)``.

    Ties in ST are broken by S1 (larger first), then by name. Undefined indices
    (failures, or any non-finite S1 / ST) give an empty list: no order is better than a
    wrong one. Raises ValueError if the index arrays' lengths differ from ``variables``.
    """
    if not _defined(indices):
        return []
    _check_lengths(variables, "indices", indices)
    st = np.asarray(indices.ST, dtype=float).ravel()
    s1 = np.asarray(indices.S1, dtype=float).ravel()
    rows = [(str(v), float(a), float(b)) for v, a, b in zip(variables, st, s1)]
    return sorted(rows, key=lambda r: (-r[1], -r[2], r[0]))


# ---------------------------------------------------------------- sweeps

def _sweep_inputs(x, names: Sequence[str], y: Mapping[str, np.ndarray]
                  ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``x`` as (n, d) and each measure as (n,), or ValueError naming the argument."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x.reshape(-1, 1)   # a plain list of values is a 1-D sweep
    if x.ndim != 2 or x.shape[1] not in (1, 2):
        raise ValueError(f"x must be (n, d) with d = 1 or 2 variables, got shape {x.shape}")
    if len(names) != x.shape[1]:
        raise ValueError(f"names has {len(names)} entries, x has d = {x.shape[1]} columns")
    ys = {}
    for name, v in y.items():
        v = np.asarray(v, dtype=float).ravel()
        if len(v) != len(x):
            raise ValueError(f"y[{name!r}] has {len(v)} values, x has {len(x)} rows")
        ys[name] = v
    return x, ys


def _sweep_1d(ax, x: np.ndarray, v: np.ndarray, limit: float | None = None,
              sense: str = "max") -> None:
    """Measure against the variable, sorted by x, non-finite points dropped; a dashed
    line at ``limit`` (a constraint's), and a note where it holds nowhere or everywhere."""
    ok = np.isfinite(x) & np.isfinite(v)
    order = np.argsort(x[ok], kind="stable")
    if ok.any():
        ax.plot(x[ok][order], v[ok][order], marker="o", markersize=3)
    else:
        _note(ax, "no finite value")
    if limit is not None:
        ax.axhline(limit, color="red", linestyle="--", linewidth=1, label=f"limit {limit:g}")
        if ok.any():
            _limit_note(ax, _violated(v[ok], limit, sense), limit)
    if (~ok).any():
        ax.plot([], [], " ", label=f"{int((~ok).sum())} non-finite dropped")
    if limit is not None or (~ok).any():
        _legend(ax)


def _full_grid(x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The axis values (u, w) if the points are each (u_i, w_j) exactly once, else None."""
    if not np.all(np.isfinite(x)):
        return None
    u, w = np.unique(x[:, 0]), np.unique(x[:, 1])
    # A product of counts matching n is not enough: duplicates could hide a gap.
    if len(u) * len(w) != len(x) or len(np.unique(x, axis=0)) != len(x):
        return None
    return u, w


def _norm(v: np.ndarray):
    """A log colour scale for positive values spanning more than a factor 3 (one corner of
    the box would otherwise take the whole scale), else a linear one."""
    from matplotlib.colors import LogNorm
    finite = v[np.isfinite(v)]
    if finite.size and finite.min() > 0 and finite.max() / finite.min() > 3:
        return LogNorm(finite.min(), finite.max())
    return None


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted axis values: midway between neighbours, half a step beyond
    the ends (one value: a unit-wide cell), as ``shading="nearest"`` draws them."""
    if len(values) == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    mid = (values[1:] + values[:-1]) / 2
    return np.concatenate([[2 * values[0] - mid[0]], mid, [2 * values[-1] - mid[-1]]])


def _violated(v, limit: float, sense: str):
    """Where the limit does not hold (``sense`` ``"max"``: the value must stay below it);
    False where the value is masked or not finite."""
    bad = (v > limit) if sense == "max" else (v < limit)
    return np.ma.filled(bad, False) if np.ma.isMaskedArray(bad) else bad


def _limit_note(ax, bad: np.ndarray, limit: float) -> bool:
    """A note where the limit holds at every point or at none; whether it holds at some."""
    if not bad.any():
        _note(ax, f"limit {limit:g} holds at every point", y=0.1)
    elif bad.all():
        _note(ax, f"limit {limit:g} holds at no point", y=0.1)
    return bool(bad.any() and not bad.all())


def _feasible_outline(ax, ue: np.ndarray, we: np.ndarray, bad: np.ndarray,
                      good: np.ndarray) -> None:
    """The violated cells hatched, and the edges each shares with a cell where the limit
    holds drawn white: the boundary of the sampled cells themselves, which has no stray
    pieces an interpolated contour of a coarse grid would."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle
    for r, c in zip(*np.nonzero(bad)):
        ax.add_patch(Rectangle((ue[c], we[r]), ue[c + 1] - ue[c], we[r + 1] - we[r],
                               fill=False, hatch="//", edgecolor="black", linewidth=0,
                               zorder=3))
    rows, cols = bad.shape
    segments = []
    for r, c in zip(*np.nonzero(bad)):
        if c + 1 < cols and good[r, c + 1]:
            segments.append([(ue[c + 1], we[r]), (ue[c + 1], we[r + 1])])
        if c > 0 and good[r, c - 1]:
            segments.append([(ue[c], we[r]), (ue[c], we[r + 1])])
        if r + 1 < rows and good[r + 1, c]:
            segments.append([(ue[c], we[r + 1]), (ue[c + 1], we[r + 1])])
        if r > 0 and good[r - 1, c]:
            segments.append([(ue[c], we[r]), (ue[c + 1], we[r])])
    ax.add_collection(LineCollection(segments, colors="white", linewidths=2, zorder=4))


def _sweep_grid(fig, ax, x: np.ndarray, v: np.ndarray, u: np.ndarray, w: np.ndarray,
                limit: float | None = None, sense: str = "max") -> None:
    """A pcolormesh of the value on the full grid; non-finite cells stay blank. With a
    constraint's ``limit``: the cells where it does not hold hatched, their border with the
    cells where it holds white, and a note where it holds nowhere (or everywhere)."""
    z = np.full((len(w), len(u)), np.nan)
    z[np.searchsorted(w, x[:, 1]), np.searchsorted(u, x[:, 0])] = v
    z = np.ma.masked_invalid(z)
    if z.mask.all():
        _note(ax, "no finite value")
        return
    # "nearest" puts cell centres on the sampled points, so uneven grids are drawn right.
    mesh = ax.pcolormesh(u, w, z, shading="nearest", cmap="viridis", norm=_norm(v))
    _colorbar(fig, mesh, ax)
    if limit is None:
        return
    bad = _violated(z, limit, sense)
    finite = ~np.ma.getmaskarray(z)
    if _limit_note(ax, bad[finite], limit) or bad[finite].all():
        _feasible_outline(ax, _edges(u), _edges(w), bad, finite & ~bad)
        ax.plot([], [], color="white", label=f"limit {limit:g} (hatched: violated)")
        _legend(ax)


def _colorbar(fig, mappable, ax) -> None:
    """A colour bar with plain tick labels (``2``, not ``2 x 10^0``); on a log scale only
    the ticks at 1, 2 and 5 times a power of ten are labelled, so that none overlap."""
    from matplotlib.ticker import FuncFormatter
    bar = fig.colorbar(mappable, ax=ax)
    if mappable.norm.__class__.__name__ != "LogNorm":
        return

    def plain(value, _):
        if value <= 0:
            return ""
        mantissa = value / 10 ** math.floor(math.log10(value) + 1e-9)
        return f"{value:g}" if min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-6 else ""
    bar.ax.yaxis.set_major_formatter(FuncFormatter(plain))
    bar.ax.yaxis.set_minor_formatter(FuncFormatter(plain))


def _sweep_scatter(fig, ax, x: np.ndarray, v: np.ndarray, limit: float | None = None,
                   sense: str = "max") -> None:
    """Points coloured by the value; non-finite values as grey crosses; with a
    constraint's ``limit``, the points where it does not hold ringed (and a note where it
    holds nowhere or everywhere)."""
    ok = np.isfinite(v) & np.all(np.isfinite(x), axis=1)
    bad = ~np.isfinite(v) & np.all(np.isfinite(x), axis=1)
    if ok.any():
        sc = ax.scatter(x[ok, 0], x[ok, 1], c=v[ok], s=22, cmap="viridis", norm=_norm(v[ok]))
        _colorbar(fig, sc, ax)
        if limit is not None:
            out = _violated(v[ok], limit, sense)
            _limit_note(ax, out, limit)
            if out.any():
                ax.scatter(x[ok][out, 0], x[ok][out, 1], s=70, facecolors="none",
                           edgecolors="black", label=f"violates limit {limit:g}")
                _legend(ax)
    else:
        _note(ax, "no finite value")
    if bad.any():
        ax.scatter(x[bad, 0], x[bad, 1], marker="x", color="gray",
                   label=f"not finite ({int(bad.sum())})")
        _legend(ax)


def plot_sweep(x: np.ndarray, names: Sequence[str], y: Mapping[str, np.ndarray], path: Path,
               title: str = "", limits: Mapping[str, float] | None = None,
               marks: Mapping[str, Sequence[float]] | None = None,
               senses: Mapping[str, str] | None = None) -> None:
    """Measures over a sweep of one or two variables, one panel per measure in ``y``.

    ``x`` is (n, d), d = 1 or 2 (a flat list is taken as d = 1); ``names`` the d variable
    names; ``y`` maps a measure to its n values. d = 1: measure against the variable,
    sorted, line and points, non-finite values dropped. d = 2: a pcolormesh when the
    points form a full grid (each pair of the unique axis values exactly once), else a
    scatter coloured by the value, with a colorbar either way (a log scale for positive
    values over more than a factor 3). ``limits``: a constraint's limit per measure, drawn
    as a line (d = 1) or a contour on the grid with the violated side hatched (d = 2);
    ``senses``: ``"max"`` (the default: the measure must stay below) or ``"min"`` per
    measure. ``marks``: designs to mark (the best point, the baseline) by label, each a
    d-vector of the variables (d = 2).

    Raises ValueError if d is not 1 or 2, ``len(names) != d`` or a measure does not
    have n values.
    """
    x, ys = _sweep_inputs(x, names, y)
    names = [display_label(n) for n in names]
    fig, axes = _grid(len(ys))
    if not ys:
        _note(axes[0], "no measures")
    grid = _full_grid(x) if x.shape[1] == 2 else None
    for ax, (name, v) in zip(axes, ys.items()):
        ax.set_title(display_label(name), fontsize=10)
        ax.set_xlabel(names[0])
        if x.shape[1] == 1:
            _sweep_1d(ax, x[:, 0], v, (limits or {}).get(name),
                      (senses or {}).get(name, "max"))
            ax.set_ylabel(display_label(name))
            ax.grid(True, alpha=0.3)
        elif grid is not None:
            _sweep_grid(fig, ax, x, v, *grid, limit=(limits or {}).get(name),
                        sense=(senses or {}).get(name, "max"))
            ax.set_ylabel(names[1])
        else:
            _sweep_scatter(fig, ax, x, v, limit=(limits or {}).get(name),
                           sense=(senses or {}).get(name, "max"))
            ax.set_ylabel(names[1])
        if x.shape[1] == 2:
            ax.tick_params(axis="x", labelrotation=30)
            for n, (label, at) in enumerate((marks or {}).items()):
                ax.scatter([at[0]], [at[1]], s=120, marker="*XP"[n % 3], color="tab:red"
                           if n == 0 else "black", edgecolor="white", zorder=6, label=label)
            if marks:
                _legend(ax)
    _save(fig, path, title)


# ---------------------------------------------------------------- calibration

def plot_fit(time: np.ndarray, signals: Sequence[tuple[str, str, np.ndarray, Mapping[str,
             np.ndarray]]], path: Path, title: str) -> None:
    """One experiment of a calibration: per signal ``(output, unit, measured, {design
    label: simulated})`` a panel of the measured points and each design's simulation at the
    measured times, and under it a panel of the first design's residuals (simulated -
    measured)."""
    fig = _figure(figsize=(8, 2.4 * 2 * max(len(signals), 1)))
    axes = fig.subplots(2 * max(len(signals), 1), 1, sharex=True, squeeze=False)[:, 0]
    for k, (output, unit, measured, simulated) in enumerate(signals):
        ax, res = axes[2 * k], axes[2 * k + 1]
        label = f"{output} ({display(unit)})" if unit else output
        ax.plot(time, measured, ".", markersize=2, color="black", label="measured")
        for i, (name, sim) in enumerate(simulated.items()):
            ax.plot(time, sim, linewidth=1, label=name, linestyle="-" if i == 0 else "--")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        _legend(ax)
        first = next(iter(simulated), None)
        if first is not None:
            res.plot(time, simulated[first] - measured, linewidth=0.8)
            res.set_ylabel(f"residual, {first}" + (f" ({display(unit)})" if unit else ""),
                           fontsize=8)
        res.axhline(0.0, color="gray", linewidth=0.8)
        res.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    _save(fig, path, title)
