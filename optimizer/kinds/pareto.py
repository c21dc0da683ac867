"""Pareto fronts: 2 or 3 objectives (the weighted terms) and the constraints, NSGA-II
(:mod:`optimizer.pareto`); the result is the front, an archive over every generation."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..objective import metric_name
from ..pareto import ParetoSettings
from ..problem import Problem
from ..trial import Trial
from ..units import labelled
from .base import Damaged, StudyKind, canonical, replay


def objective_labels(problem: Problem, units: dict[str, str] | None = None) -> list[str]:
    """The Pareto objectives' names: each term's value, with its weight if it is not 1 (and
    with its unit, given ``units``)."""
    labels = []
    for t in problem.objective.terms:
        name = t.label if problem.scenarios else t.measure.name
        name = labelled(name, units) if units else name
        labels.append(name if t.weight == 1 else f"{t.weight:g} {name}")
    return labels


class ParetoStudy(StudyKind):
    """NSGA-II's search; the result is the feasible front, its knee and hypervolume."""
    name = "pareto"
    settings_type = ParetoSettings
    budget = {"swarm_size": "population", "iterations": "generations"}
    needs = ("pymoo",)
    step_name, member_name = "generation", "individual"
    history_columns = ("generation", "evaluations", "front", "hypervolume", "failed")
    progress_keys = ("front", "hypervolume")
    handover_stem = "knee"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        from ..pareto import ParetoSearch
        o = self.problem.objective
        self.search = ParetoSearch(self.lower, self.upper, len(o.terms), len(o.constraints),
                                   self.settings, seed=self.seed)
        self.reference = tuple(self.settings.reference)
        #: The result (:meth:`conclude`): the front's re-simulated designs and the knee.
        self.front: list = []
        self.knee: int | None = None

    @classmethod
    def check(cls, settings: ParetoSettings, objective) -> None:
        from ..config import ConfigError
        n = len(objective.terms)
        if n not in (2, 3):
            raise ConfigError(f"objective.terms: a pareto study takes 2 or 3 objectives (one "
                              f"per term), got {n}")
        if settings.reference and len(settings.reference) != n:
            raise ConfigError(f"pareto.reference has {len(settings.reference)} values for "
                              f"{n} objectives")

    @property
    def done(self) -> bool:
        return self.search.done

    @property
    def step(self) -> int:
        return self.search.generation

    @property
    def total(self) -> int:
        return self.settings.generations

    @property
    def batch_size(self) -> int:
        return self.settings.population

    def ask(self) -> np.ndarray:
        return self.search.ask()

    def tell(self, scored: list[Trial], evaluations: int) -> dict:
        from ..pareto import hypervolume
        F = np.array([s.objectives for s in scored], dtype=float)
        G = np.array([s.constraints for s in scored], dtype=float).reshape(len(scored), -1)
        self.search.tell(F, G if G.shape[1] else None)
        _, front = self.search.front()
        if not self.reference and len(front):
            self.reference = _reference(front)
        hv = hypervolume(front, self.reference) if self.reference else 0.0
        return {"generation": self.search.generation - 1, "evaluations": evaluations,
                "front": len(front), "hypervolume": hv,
                "failed": int(sum(not s.ok for s in scored))}

    def state(self) -> dict | None:
        """What a checkpoint holds: data only (pymoo's algorithm is rebuilt by replaying the
        records, :meth:`restore`)."""
        return {"generations": self.search.generation, "reference": list(self.reference),
                "front": len(self.search.front()[0])}

    def restore(self, records: Iterable[dict], history: Sequence[dict] | None = None) -> None:
        """Replay NSGA-II from its seed: each generation asked again, checked against the
        records and told their recorded scores (pymoo's randomness is its seeded Generator,
        so the replayed search is the one that ran)."""
        replay(self, records, self.problem, self.names, history)
        if canonical(self.state()) != canonical(self._stored or self.state()):
            raise Damaged("the search's state is not what its records give")

    def noted(self) -> list[list[float]]:
        return [list(x) for x in self.search.front()[0]]

    def conclude(self, result, noted: list) -> None:
        from ..pareto import knee
        self.front = noted
        self.knee = knee([d.objectives for d in noted]) if noted else None

    # -- the result ----------------------------------------------------------------------

    def own(self, result, report, mine: str = "") -> list:
        return [(f"knee{mine}", self.front[self.knee])] if self.knee is not None else []

    def result_fields(self) -> dict:
        return {"front": [x.to_dict() for x in self.front], "knee": self.knee,
                "hypervolume_reference": list(self.reference)}

    def describe(self) -> str:
        return (f"NSGA-II (pymoo): population {self.settings.population}, "
                f"{self.settings.generations} generations")

    def write_tables(self, result, run_dir: Path) -> None:
        """pareto.csv: the front's variables, objectives ``f1 ...``, constraint values
        ``g1 ...``, every measure, the knee marked."""
        from ..atomic import write_csv
        problem, names = self.problem, result.design_names
        labels = [f"f{i} {label}" for i, label in enumerate(objective_labels(problem), start=1)]
        g = [f"g{i} {c.label if problem.scenarios else c.measure.name}"
             for i, c in enumerate(problem.objective.constraints, start=1)]
        metric_names = list(dict.fromkeys(n for d in self.front for n in d.metrics))
        rows = []
        for i, d in enumerate(self.front):
            gs = problem.objective.constraint_values(d.metrics, problem.scenarios)
            rows.append([i, int(i == self.knee), *[d.design[n] for n in names], *d.objectives,
                         *gs, *[d.metrics.get(n, "") for n in metric_names], d.objective])
        write_csv(run_dir / "pareto.csv",
                  ["index", "knee", *names, *labels, *g, *map(metric_name, metric_names),
                   "objective"], rows)

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """pareto.png (the baseline and references marked) and hypervolume.png."""
        from .. import plots
        labels = objective_labels(self.problem, result.units)
        marks = {label: d.objectives for label, d in result.others(cfg.report)}
        plots.plot_pareto(np.array([d.objectives for d in self.front]).reshape(-1, len(labels)),
                          labels, run_dir / "pareto.png", marks, self.knee,
                          f"{cfg.name}: non-dominated designs")
        plots.plot_hypervolume([h["generation"] for h in result.history],
                               [h["hypervolume"] for h in result.history],
                               run_dir / "hypervolume.png", f"{cfg.name}: hypervolume")

    def report_section(self, result, cfg, trials) -> list[str]:
        problem = self.problem
        labels = objective_labels(problem)
        lines = ["## Pareto front", "",
                 f"{len(self.front)} non-dominated feasible designs (`pareto.csv`, `pareto.png`)."
                 + (" No design of the run met every constraint." if not self.front
                    and problem.objective.constraints else "")]
        if result.history:
            h = result.history[-1]
            ref = ", ".join(f"{r:.6g}" for r in self.reference)
            lines.append(f"Hypervolume after generation {h['generation']}: {h['hypervolume']:.6g} "
                         f"(reference point {ref}; per generation in `history.csv`, "
                         f"`hypervolume.png`).")
        if self.knee is not None:
            k = self.front[self.knee]
            values = ", ".join(f"{lab} = {v:.6g}" for lab, v in zip(labels, k.objectives))
            design = ", ".join(f"`{n}` = {k.design[n]:.6g}" for n in result.design_names)
            lines += ["", f"**Knee** (front index {self.knee}; nearest the ideal point after "
                      f"normalizing each objective over the front): {values}; {design}."]
        return lines + [""]

    def plot_files(self, result) -> list[tuple[str, str]]:
        return [("pareto.png", "the non-dominated designs"),
                ("hypervolume.png", "hypervolume per generation")]

    page_heading = "Pareto front"

    def page_section(self, page, result, cfg, trials) -> None:
        _page_section(self, page, result, cfg)

    def own_src(self) -> tuple:
        return ("front", self.knee)

    def noted_from(self, data: dict) -> list[dict]:
        return list(data["front"])

    def summary_lines(self, result) -> list[str]:
        return [f"\n{len(self.front)} non-dominated designs (pareto.csv); hypervolume "
                f"{result.history[-1]['hypervolume']:.6g}"]

    def feasibility_lines(self, result) -> list[str]:
        return ([] if self.front else
                ["  no design of the run meets every constraint: the front is empty"])


def _reference(F: np.ndarray) -> tuple[float, ...]:
    """The worst value of each objective plus a tenth of its spread (or of its size, if the
    front is one point in it): every front point then adds volume."""
    worst, best = F.max(axis=0), F.min(axis=0)
    pad = np.where(worst > best, 0.1 * (worst - best), 0.1 * np.maximum(np.abs(worst), 1e-12))
    return tuple(float(x) for x in worst + pad)


_PAIRS = {2: [(0, 1)], 3: [(0, 1), (0, 2), (1, 2)]}
#: Space between the panels (a fraction of the page's width): room for a colour bar.
_GAP = 0.16
_SYMBOLS = ("square", "diamond", "triangle-up", "cross", "x")
_MARKS = ("#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _page_section(study: ParetoStudy, page, result, cfg) -> None:
    """The front in pairwise panels (k = 3: each coloured by the third objective), the
    knee, the baseline and the references marked; hovering a point shows its design and
    measures, clicking one selects its row of the front's table; the hypervolume."""
    import html
    import math
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    from ..html_report import cell, design_text
    from ..objective import metric_name
    from ..units import unit_of
    problem, names, units = study.problem, result.design_names, result.units
    page.heading(study.page_heading)
    labels = objective_labels(problem, units)
    k = len(labels)
    F = np.array([d.objectives for d in study.front], dtype=float).reshape(-1, k)
    page.text(f"{len(study.front)} non-dominated feasible designs"
              + (f"; the knee is front index {study.knee}" if study.knee is not None else "")
              + ". Hover a point for its design and measures; click it to select its row "
                "in the table below; drag to zoom, double-click to zoom out.")
    pairs = _PAIRS[k]
    fig = make_subplots(rows=1, cols=len(pairs), horizontal_spacing=_GAP)
    hover = []
    for i, d in enumerate(study.front):
        measures = "<br>".join(f"{metric_name(m)} = {v:.6g} {unit_of(metric_name(m), units)}"
                               .rstrip() for m, v in d.metrics.items())
        hover.append(f"<b>front index {i}</b>{' (knee)' if i == study.knee else ''}<br>"
                     + "<br>".join(f"{lab} = {v:.6g}" for lab, v in zip(labels, d.objectives))
                     + "<br>" + design_text(d.design, names, units) + "<br>" + measures)
    marks = [(label, d) for label, d in result.others(cfg.report)]
    off = []
    for c, (i, j) in enumerate(pairs, start=1):
        third = ({0, 1, 2} - {i, j}).pop() if k == 3 else None
        marker = dict(size=8, line=dict(width=0.5, color="black"))
        if third is not None:  # each panel its own colour bar, at its right edge
            right = fig.layout["xaxis" if c == 1 else f"xaxis{c}"].domain[1]
            marker.update(color=F[:, third], colorscale="Viridis", showscale=True,
                          colorbar=dict(title=dict(text=labels[third], side="right"),
                                        len=0.85, thickness=10, x=right + 0.005,
                                        xanchor="left"))
        fig.add_trace(go.Scatter(x=F[:, i], y=F[:, j], mode="markers", marker=marker,
                                 name=f"non-dominated ({len(F)})", legendgroup="front",
                                 showlegend=c == 1, customdata=list(range(len(F))),
                                 hovertext=hover, hoverinfo="text"), row=1, col=c)
        if study.knee is not None:
            fig.add_trace(go.Scatter(x=[F[study.knee, i]], y=[F[study.knee, j]], mode="markers",
                                     marker=dict(symbol="star", size=18, color="red",
                                                 line=dict(width=1, color="black")),
                                     name="knee", legendgroup="knee", showlegend=c == 1,
                                     customdata=[study.knee], hovertext=[hover[study.knee]],
                                     hoverinfo="text"), row=1, col=c)
        for m, (label, d) in enumerate(marks):
            v = d.objectives
            if not v or not all(math.isfinite(x) for x in v):
                continue
            fig.add_trace(go.Scatter(
                x=[v[i]], y=[v[j]], mode="markers", name=label, legendgroup=label,
                showlegend=c == 1, marker=dict(symbol=_SYMBOLS[m % len(_SYMBOLS)],
                                               color=_MARKS[m % len(_MARKS)], size=12,
                                               line=dict(width=1, color="black")),
                hovertext=[f"<b>{html.escape(label)}</b><br>" + "<br>".join(
                    f"{lab} = {x:.6g}" for lab, x in zip(labels, v)) + "<br>"
                    + design_text(d.design, names, units)], hoverinfo="text"), row=1, col=c)
        if len(F):  # the axes fit the front; a far mark is listed, zoom out to see it
            for axis, q in (("x", i), ("y", j)):
                lo, hi = float(F[:, q].min()), float(F[:, q].max())
                pad = 0.08 * (hi - lo or abs(hi) or 1.0)
                rng = [lo - pad, hi + pad]
                for label, d in marks:
                    v = d.objectives
                    if v and math.isfinite(v[q]) and not rng[0] <= v[q] <= rng[1]:
                        lo2, hi2 = min(rng[0], v[q]), max(rng[1], v[q])
                        if hi2 - lo2 > 4 * (rng[1] - rng[0]):
                            off.append(f"{label} ({labels[q]} = {v[q]:.4g})")
                        else:
                            rng = [lo2 - pad, hi2 + pad]
                getattr(fig, f"update_{axis}axes")(range=rng, row=1, col=c)
        fig.update_xaxes(title_text=labels[i], row=1, col=c)
        fig.update_yaxes(title_text=labels[j], row=1, col=c)
    fig.update_layout(height=460, title="Non-dominated designs", hovermode="closest",
                      legend=dict(orientation="h", y=-0.2))
    fid = page.figure("pareto", fig)
    if off:
        page.text("Outside the axes (double-click a panel to see everything): "
                  + "; ".join(dict.fromkeys(off)) + ".")
    page.raw('<div id="pareto-selected" class="note">No design selected: click a point.</div>')
    from ..units import suffix
    header = ["index", "knee", *[f"`{n}`{suffix(n, units)}" for n in names], *labels, "F"]
    rows = [[cell(i), cell(int(i == study.knee)),
             *[cell(d.design[n], ("front", i, "design", n)) for n in names],
             *[cell(v, ("front", i, "objectives", q)) for q, v in enumerate(d.objectives)],
             cell(d.objective, ("front", i, "objective"))]
            for i, d in enumerate(study.front)]
    tid = page.table("front", header, rows, caption="The front (`pareto.csv` has every "
                     "measure and constraint value)", row_ids=range(len(rows)))
    page.on_load(_SELECT.replace("FIG", fid).replace("TABLE", tid))
    h = result.history
    hv = go.Figure(go.Scatter(x=[r["generation"] for r in h], y=[r["hypervolume"] for r in h],
                              mode="lines+markers", name="hypervolume",
                              hovertemplate="generation %{x}<br>hypervolume %{y:.6g}"
                                            "<extra></extra>"))
    ref = ", ".join(f"{r:.6g}" for r in study.reference)
    hv.update_layout(xaxis_title="generation", yaxis_title="hypervolume", height=360,
                     title=f"Hypervolume per generation (reference point {ref})")
    page.figure("hypervolume", hv)


#: Clicking a front point selects its table row and shows its values above the table.
_SELECT = """
(function(){var gd=document.getElementById('FIG'),table=document.getElementById('TABLE');
 gd.on('plotly_click',function(ev){var p=ev.points[0];if(p.customdata===undefined)return;
  var i=p.customdata;table.querySelectorAll('tr.selected').forEach(function(r){
   r.classList.remove('selected');});
  var row=table.tBodies[0].querySelector('tr[data-index="'+i+'"]');
  if(row){row.classList.add('selected');}
  var box=document.getElementById('pareto-selected');box.className='selected-design';
  box.innerHTML='<b>Selected:</b><br>'+(Array.isArray(p.hovertext)?p.hovertext[0]:
   (p.hovertext||p.data.hovertext[p.pointNumber]));});})();
"""
