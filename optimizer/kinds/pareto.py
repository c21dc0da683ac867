"""Pareto fronts: 2 or 3 objectives (the weighted terms) and the constraints, NSGA-II
(:mod:`optimizer.pareto`); the result is the front, an archive over every generation."""
from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .. import schema
from ..errors import ConfigError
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


def _reference(value, where, context) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where} = {value!r} must be a list of numbers, one per objective")
    return tuple(schema.number(x, where) for x in value)


#: ``[pareto]``: integers and the hypervolume's ``reference`` (written only if given);
#: ParetoSettings checks their ranges.
schema.describe(ParetoSettings, population=schema.key(read=schema.integer),
                generations=schema.key(read=schema.integer),
                reference=schema.key(read=_reference, keep=bool))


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
        #: The front's time histories (:meth:`record_histories`, :meth:`load_histories`).
        self.histories = None

    @classmethod
    def check(cls, settings: ParetoSettings, objective) -> None:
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

    def record_histories(self, result, cfg, pool, run_dir: Path) -> None:
        """front_signals.json: the objectives' outputs over time for every front design
        (thinned to :data:`HISTORY_POINTS` per output) and, with every sample, the knee
        and the baseline, in the first scenario; simulated on ``pool``'s workers, a
        design that fails there recorded as having none."""
        from ..histories import FrontHistories, thinned
        if not self.front:
            return
        outputs = list(dict.fromkeys(t.measure.output for t in self.problem.objective.terms))
        # A front design is sampled about twice as finely as its envelope keeps: each FMI
        # step is a communication point, and a 200-design front at every output interval
        # would cost minutes; the knee and the baseline keep every sample.
        scenario = cfg.scenarios[0].name if cfg.scenarios else ""
        samples = int(round(cfg.stop_time_of(scenario) / cfg.fmu.output_interval))
        every = max(1, samples // (2 * HISTORY_POINTS))
        front = pool.signals_each([(d.design, outputs, 0) for d in self.front], every)
        full = pool.signals_each([(self.front[self.knee].design, outputs, 0)]
                                 + ([(result.baseline.design, outputs, 0)]
                                    if result.baseline is not None else []))
        FrontHistories(
            scenario, tuple(outputs), HISTORY_POINTS,
            every * cfg.fmu.output_interval,
            tuple(None if s is None else thinned(s, HISTORY_POINTS) for s in front),
            full[0], full[1] if result.baseline is not None else None,
        ).write(run_dir)
        self.load_histories(run_dir)  # the page is drawn from the file, as report draws it

    def load_histories(self, run_dir: Path) -> None:
        from ..histories import FrontHistories, HistoriesError
        h = FrontHistories.read(run_dir)
        if h is not None and len(h.front) != len(self.front):
            raise HistoriesError(f"front_signals.json holds {len(h.front)} designs, the "
                                 f"front {len(self.front)}")
        self.histories = h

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


#: Samples per output of a front design's recorded time history (an envelope: peaks kept).
HISTORY_POINTS = 300
#: Significant digits of a front design's time-history values on the page (time: 6).
PAGE_DIGITS = 4

_PAIRS = {2: [(0, 1)], 3: [(0, 1), (0, 2), (1, 2)]}
#: Space between the panels (a fraction of the page's width): room for a colour bar.
_GAP = 0.16
_SYMBOLS = ("square", "diamond", "triangle-up", "cross", "x")
_MARKS = ("#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _page_section(study: ParetoStudy, page, result, cfg) -> None:
    """The front in pairwise panels (k = 3: each coloured by the third objective), the
    knee, the baseline and the references marked; hovering a point shows its design and
    measures, clicking one selects its row of the front's table; the hypervolume."""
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
              + ". Hover a point for its design and measures; click it (or its row in the "
                "table below) to select it: its values, its row and its time histories "
                "beside the knee's are shown; drag to zoom, double-click to zoom out.")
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
    hid = _histories_figure(study, page, result, cfg)
    from ..units import suffix
    header = ["index", "knee", *[f"`{n}`{suffix(n, units)}" for n in names], *labels, "F"]
    rows = [[cell(i), cell(int(i == study.knee)),
             *[cell(d.design[n], ("front", i, "design", n)) for n in names],
             *[cell(v, ("front", i, "objectives", q)) for q, v in enumerate(d.objectives)],
             cell(d.objective, ("front", i, "objective"))]
            for i, d in enumerate(study.front)]
    tid = page.table("front", header, rows, caption="The front (`pareto.csv` has every "
                     "measure and constraint value)", row_ids=range(len(rows)))
    page.on_load(_SELECT.replace("FIG", fid).replace("TABLE", tid)
                 .replace("HIST", hid or ""))
    h = result.history
    hv = go.Figure(go.Scatter(x=[r["generation"] for r in h], y=[r["hypervolume"] for r in h],
                              mode="lines+markers", name="hypervolume",
                              hovertemplate="generation %{x}<br>hypervolume %{y:.6g}"
                                            "<extra></extra>"))
    ref = ", ".join(f"{r:.6g}" for r in study.reference)
    hv.update_layout(xaxis_title="generation", yaxis_title="hypervolume", height=360,
                     title=f"Hypervolume per generation (reference point {ref})")
    page.figure("hypervolume", hv)


def _histories_figure(study: ParetoStudy, page, result, cfg) -> str | None:
    """The objectives' outputs over time: the knee's and the baseline's (every sample up
    to the page's envelope) and a third trace per panel that the glue fills with the
    selected design's (front_signals.json's thinned samples, rounded); returns the
    figure's id (``None``: the run recorded none)."""
    import json
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    from ..histories import FRONT_FILE, envelope
    from ..html_report import TRACE_POINTS
    from ..units import unit_of
    h = study.histories
    page.heading("Time histories of a selected design", level=3)
    if h is None:
        page.text(f"This run folder records no front time histories (`{FRONT_FILE}`).")
        return None
    units = result.units
    unit = {t.measure.output: unit_of(t.measure.name, units)
            for t in reversed(study.problem.objective.terms)}
    label = {o: f"{o} ({unit[o]})" if unit[o] else o for o in h.outputs}
    where = f" in scenario `{h.scenario}`" if h.scenario else ""
    baseline = cfg.report.baseline_label
    page.text(f"The objectives' outputs over time{where}, simulated at the end of the run "
              f"and recorded in `{FRONT_FILE}`: the knee's"
              + (f" and the {baseline} design's" if h.baseline is not None else "")
              + f" with every sample (drawn as an envelope of at most {TRACE_POINTS}), every "
              f"front design's sampled every {h.interval * 1e3:g} ms and kept as an envelope "
              f"of at most {h.points} samples per output "
              f"(minimum and maximum per bucket, so its peaks stay), shown with its values "
              f"rounded to {PAGE_DIGITS} significant digits.")
    fig = make_subplots(rows=len(h.outputs), cols=1, shared_xaxes=True, vertical_spacing=0.06)
    shown = [(f"{baseline}", h.baseline, _MARKS[0], "solid"),
             (f"knee (front index {study.knee})", h.knee, "red", "solid")]
    selected = []
    for r, o in enumerate(h.outputs, start=1):
        for name, sig, colour, dash in shown:
            if sig is None:
                continue
            t, y = envelope(sig["time"], sig[o], TRACE_POINTS)
            fig.add_trace(go.Scatter(x=t, y=y, mode="lines", name=name, legendgroup=name,
                                     showlegend=r == 1, line=dict(width=1, color=colour,
                                                                  dash=dash),
                                     hovertemplate=f"{html.escape(name)}<br>t = %{{x:.4g}} s"
                                                   f"<br>{html.escape(o)} = %{{y:.6g}}"
                                                   "<extra></extra>"), row=r, col=1)
        selected.append(len(fig.data))
        fig.add_trace(go.Scatter(x=[], y=[], mode="lines", name="selected (click a point)",
                                 legendgroup="selected", showlegend=r == 1,
                                 visible="legendonly", line=dict(width=1.5, color="#1f77b4"),
                                 hovertemplate="%{fullData.name}<br>t = %{x:.4g} s<br>"
                                               f"{html.escape(o)} = %{{y:.4g}}<extra></extra>"),
                      row=r, col=1)
        fig.update_yaxes(title_text=label[o], row=r, col=1)
    fig.update_xaxes(title_text="time (s)", row=len(h.outputs), col=1)
    fig.update_layout(title="Time histories: the knee, the selected design"
                            + (f", {baseline}" if h.baseline is not None else ""),
                      height=200 * len(h.outputs) + 120, hovermode="closest",
                      legend=dict(orientation="h", y=1.02, yanchor="bottom", x=0,
                                  xanchor="left"), margin=dict(t=90))
    hid = page.figure("pareto-histories", fig)

    def rounded(values, digits):
        return [float(f"{v:.{digits}g}") if math.isfinite(v) else None for v in values]
    def traces(s):  # each output its own envelope of the recorded samples
        pairs = [envelope(s["time"], s[o], h.points) for o in h.outputs]
        return {"t": [rounded(t, 6) for t, _ in pairs],
                "y": [rounded(y, PAGE_DIGITS) for _, y in pairs]}
    data = {"traces": selected, "front": [None if s is None else traces(s) for s in h.front]}
    page.raw(f'<script type="application/json" id="{hid}-data">'
             + json.dumps(data, separators=(",", ":")).replace("</", "<\\/") + "</script>")
    return hid


#: Selecting a front design (a click on its point or on its row): its row marked, its
#: values shown above the table, its time histories drawn beside the knee's.
_SELECT = """
(function(){var gd=document.getElementById('FIG'),table=document.getElementById('TABLE'),
 hist=document.getElementById('HIST'),data=hist&&JSON.parse(
  document.getElementById('HIST-data').textContent);
 function select(i){table.querySelectorAll('tr.selected').forEach(function(r){
   r.classList.remove('selected');});
  var row=table.tBodies[0].querySelector('tr[data-index="'+i+'"]');
  if(row){row.classList.add('selected');}
  var box=document.getElementById('pareto-selected');box.className='selected-design';
  box.innerHTML='<b>Selected:</b><br>'+gd.data[0].hovertext[i];
  if(!data)return;var d=data.front[i],n=data.traces.map(function(){return null;});
  Plotly.restyle(hist,{x:n.map(function(_,r){return d?d.t[r]:[];}),y:n.map(function(_,r){
   return d?d.y[r]:[];}),visible:n.map(function(){return true;}),name:n.map(function(){
   return 'front index '+i+(d?'':': its simulation failed');})},data.traces);}
 gd.on('plotly_click',function(ev){var p=ev.points[0];if(p.customdata!==undefined)
  select(p.customdata);});
 table.tBodies[0].addEventListener('click',function(ev){var r=ev.target.closest('tr');
  if(r&&r.dataset.index!==undefined)select(parseInt(r.dataset.index,10));});})();
"""
