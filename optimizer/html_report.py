"""report.html: one self-contained page per run folder that an engineer can explore.

The page is built in order by a :class:`Page`: headings, paragraphs, sortable tables and
plotly figures. The parts every study has (the designs of note beside the baseline and
the references, the scenarios, the figures' time histories) are written here; each study
kind adds its own section through :meth:`~optimizer.kinds.base.StudyKind.page_section`
(convergence, the Pareto front, Sobol bars, the sweep's map), so a new kind adds its part
of the page in its own class.

plotly was chosen over bokeh because its figures are plain JSON handed to one library
file, hover and selection come with every trace, and ``plotly.io.to_html`` writes a figure
without a server; its JavaScript (about 4.8 MB) is embedded once in the page, so the file
opens offline from ``file://`` and stays whole when it is e-mailed alone. Every number a
table shows carries its exact value (``data-value``) and, where it comes from
``result.json``, the path to it there (``data-src``), which the browser test compares.

The page is a function of the run folder alone: no time stamps, no random ids, so that
``python -m optimizer report`` on a copy of a folder writes the same bytes.
"""
from __future__ import annotations

import html
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .atomic import atomic_write
from .units import display
from .units import display_label, labelled, suffix, unit_of

FILE = "report.html"
#: The most samples a time-history trace holds on the page (an envelope keeps its peaks).
TRACE_POINTS = 2000


@dataclass(frozen=True)
class Cell:
    """One table cell: ``value`` (sorted on, exact in ``data-value``), shown as ``text``;
    ``src``: its place in result.json, as a list of keys."""
    value: Any
    text: str | None = None
    src: tuple | None = None


def fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.6g}"


def cell(value, src: Sequence | None = None, text: str | None = None) -> Cell:
    return Cell(value, text, tuple(src) if src is not None else None)


_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def inline(text: str) -> str:
    """``text`` escaped, with markdown's `code` and **bold** as HTML."""
    return _BOLD.sub(r"<b>\1</b>", _CODE.sub(r"<code>\1</code>", html.escape(text)))


class Page:
    """An HTML page built in order. Figures are plotly figures, tables are sortable (a
    click on a header sorts by that column), text takes markdown's `code` and **bold**."""

    def __init__(self, title: str):
        self.title = title
        self.parts: list[str] = []
        self.ids: set[str] = set()
        self.script: list[str] = []

    def _id(self, name: str) -> str:
        base = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-") or "part"
        i, out = 1, base
        while out in self.ids:
            i += 1
            out = f"{base}-{i}"
        self.ids.add(out)
        return out

    def heading(self, text: str, level: int = 2) -> None:
        self.parts.append(f'<h{level} id="{self._id(text)}">{inline(text)}</h{level}>')

    def text(self, text: str) -> None:
        self.parts.append(f"<p>{inline(text)}</p>")

    def items(self, lines: Sequence[str]) -> None:
        if lines:
            self.parts.append("<ul>" + "".join(f"<li>{inline(x)}</li>" for x in lines)
                              + "</ul>")

    def table(self, name: str, header: Sequence[str], rows: Sequence[Sequence[Cell | Any]],
              caption: str = "", row_ids: Sequence | None = None) -> str:
        """A sortable table; ``rows`` of :class:`Cell` (or plain values); ``row_ids``: each
        row's ``data-index`` (for glue that selects a row). Returns the table's id."""
        tid = self._id(f"table-{name}")
        out = [f'<table class="sortable" id="{tid}">']
        if caption:
            out.append(f"<caption>{inline(caption)}</caption>")
        out.append("<thead><tr>" + "".join(f"<th>{inline(h)}</th>" for h in header)
                   + "</tr></thead><tbody>")
        ids = list(row_ids) if row_ids is not None else [None] * len(rows)
        for row, rid in zip(rows, ids):
            attr = "" if rid is None else f' data-index="{html.escape(str(rid))}"'
            out.append(f"<tr{attr}>" + "".join(_td(c) for c in row) + "</tr>")
        out.append("</tbody></table>")
        self.parts.append("".join(out))
        return tid

    def figure(self, name: str, fig, height: int | None = None) -> str:
        """A plotly figure; returns its div's id (deterministic: the page's bytes are a
        function of its content)."""
        import plotly.io as pio
        fid = self._id(f"fig-{name}")
        if height:
            fig.update_layout(height=height)
        fig.update_layout(template="plotly_white")
        fig.update_layout(margin={**dict(l=60, r=20, t=50, b=50),
                                  **{k: v for k, v in (fig.layout.margin.to_plotly_json()
                                                       or {}).items() if v is not None}})
        self.parts.append('<div class="figure">' + pio.to_html(
            fig, full_html=False, include_plotlyjs=False, div_id=fid,
            config={"displaylogo": False, "responsive": True}) + "</div>")
        return fid

    def raw(self, markup: str) -> None:
        self.parts.append(markup)

    def on_load(self, js: str) -> None:
        """Glue run once the page has loaded (a few lines: selection panels)."""
        self.script.append(js)

    def html(self) -> str:
        from plotly.offline import get_plotlyjs
        glue = "\n".join(self.script)
        return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style>"
                f"<script>{get_plotlyjs()}</script></head><body>"
                f"<h1>{inline(self.title)}</h1>\n" + "\n".join(self.parts)
                + f"\n<script>{_SORT}\n{glue}</script></body></html>\n")


def _td(c) -> str:
    if not isinstance(c, Cell):
        c = Cell(c)
    v = c.value
    attrs = ""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        attrs += f' data-value="{html.escape(repr(float(v)))}"'
    if c.src is not None:
        attrs += f" data-src='{html.escape(json.dumps(list(c.src)), quote=True)}'"
    text = c.text if c.text is not None else fmt(v)
    return f"<td{attrs}>{inline(text)}</td>"


_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;padding:0 1em;
color:#222}
table{border-collapse:collapse;margin:.8em 0;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}
th{background:#f2f2f2;cursor:pointer;user-select:none}
th.asc::after{content:" \\25B2"}th.desc::after{content:" \\25BC"}
td:first-child,th:first-child{text-align:left}
caption{text-align:left;font-weight:bold;padding:.3em 0}
code{background:#f4f4f4;padding:0 3px}
.figure{margin:1em 0}.note{color:#666}
.selected td{background:#fff3c4}
.status{padding:.4em .8em;background:#eef6ee;border-left:4px solid #3a3}
.status.bad{background:#fdeeee;border-left-color:#c33}
"""

#: Sort a table by the clicked header: numbers by data-value, else by text.
_SORT = """
document.querySelectorAll('table.sortable th').forEach(function(th){
 th.addEventListener('click',function(){
  var table=th.closest('table'),body=table.tBodies[0],i=Array.prototype.indexOf.call(
   th.parentNode.children,th),asc=!th.classList.contains('asc');
  table.querySelectorAll('th').forEach(function(h){h.classList.remove('asc','desc');});
  th.classList.add(asc?'asc':'desc');
  var key=function(tr){var td=tr.children[i];if(!td)return '';var v=td.dataset.value;
   return v===undefined?td.textContent:parseFloat(v);};
  var rows=Array.prototype.slice.call(body.rows);
  rows.sort(function(a,b){var x=key(a),y=key(b);
   if(typeof x==='number'&&typeof y==='number'){if(isNaN(x))return 1;if(isNaN(y))return -1;
    return asc?x-y:y-x;}
   x=String(x);y=String(y);return asc?x.localeCompare(y):y.localeCompare(x);});
  rows.forEach(function(r){body.appendChild(r);});});});
"""


# -- the common sections --------------------------------------------------------------------

def src_of(result, label: str, report) -> tuple:
    """Where in result.json the design of note shown as ``label`` is."""
    if result.baseline is not None and label == report.baseline_label:
        return ("baseline",)
    for k in result.references:
        if label == report.label(k):
            return ("references", k)
    return result.study.own_src()


def build(result, cfg, problem, trials, series, complete: bool = True) -> Page:
    """The page of a run (``series``: the figures' time histories, as signals.json holds
    them; ``None``: the folder recorded none)."""
    import dataclasses
    from .report import describe_line
    result = dataclasses.replace(result, units={k: display(u) for k, u in
                                                result.units.items()})
    page = Page(f"Study {result.config['name']} ({result.kind}), seed {result.seed}")
    page.raw('<p class="status">Complete run: every batch committed, the designs of note '
             're-simulated; the numbers here are result.json\'s.</p>' if complete else
             '<p class="status bad">Unfinished run.</p>')
    page.text(describe_line(result, problem))
    sections = ["Designs of note", "Scenarios" if problem.scenarios else None,
                "Every measure per scenario" if problem.scenarios and problem.measures else None,
                result.study.page_title(), "Time histories" if cfg.report.figures else None]
    page.raw("<p>" + " · ".join(f'<a href="#{re.sub(r"[^A-Za-z0-9_-]+", "-", s)}">'
                                f"{html.escape(s)}</a>" for s in sections if s) + "</p>")
    cols = result.compared(cfg.report, " (this run)")
    if cols:
        designs_section(page, result, cfg, problem, cols)
    if problem.scenarios:
        scenarios_section(page, problem, cfg.fmu.stop_time)
        if cols and problem.measures:  # a calibration has residuals, no measures
            per_scenario_section(page, result, cfg, problem, cols)
    result.study.page_section(page, result, cfg, trials)
    if cfg.report.figures:
        histories_section(page, result, cfg, series)
    files_section(page, Path(result.run_dir))
    return page


#: What a run folder holds for a reader, in the order the page lists it (the resumable
#: state, the lock and the page itself left out).
_LISTED = ("report.md", "result.json", "evaluations.csv", "history.csv", "*.csv",
           "signals.json", "front_signals.json", "*.png", "*.ssv", "*.ssp")


def files_section(page: Page, run_dir: Path) -> None:
    """Links to the folder's other files (relative: they open beside the page)."""
    seen: dict[str, None] = {}
    for pattern in _LISTED:
        for f in sorted(run_dir.glob(pattern)):
            if f.is_file() and not f.is_symlink() and not f.name.startswith("."):
                seen.setdefault(f.name)
    if seen:
        page.heading("Files")
        page.raw("<p>" + " · ".join(f'<a href="{html.escape(n)}">{html.escape(n)}</a>'
                                    for n in seen) + "</p>")


def write(result, cfg, problem, trials, series, run_dir: Path) -> None:
    """report.html in ``run_dir``."""
    atomic_write(Path(run_dir) / FILE, build(result, cfg, problem, trials, series).html())


def designs_section(page: Page, result, cfg, problem, cols) -> None:
    """The designs of note side by side: variables, the values the objective reads, the
    constraints, F; hovering a row's name tells nothing new, so the table is the view."""
    from .report import bounds_lines
    page.heading("Designs of note")
    report = cfg.report
    srcs = [src_of(result, label, report) for label, _ in cols]
    header = ["quantity", "unit", *[label for label, _ in cols]]
    rows = []
    for name in result.design_names:
        rows.append([cell(name, text=f"`{name}`"), unit_of(name, result.units),
                     *[cell(d.design.get(name), (*s, "design", name)) for (_, d), s in
                       zip(cols, srcs)]])
    sc = problem.scenarios
    if sc:
        for t in problem.objective.terms:
            rows.append([cell(t.label, text=f"`{t.label}`"), unit_of(t.label, result.units),
                         *[cell(t.value(d.metrics, sc)) for _, d in cols]])
    else:
        from .objective import metric_name
        names = list(dict.fromkeys(n for _, d in cols for n in d.metrics))
        for n in names:
            rows.append([cell(n, text=f"`{metric_name(n)}`"), unit_of(n, result.units),
                         *[cell(d.metrics.get(n), (*s, "metrics", metric_name(n))
                                if n in d.metrics else None) for (_, d), s in zip(cols, srcs)]])
    for i, c in enumerate(problem.objective.constraints, start=1):
        name = c.label if sc else c.measure.name
        g = f"`{name}` - {c.limit:g}" if c.sense == "max" else f"{c.limit:g} - `{name}`"
        rows.append([cell(f"g{i}", text=f"g{i} = {g}"), unit_of(name, result.units),
                     *[cell(c.g(c.value(d.metrics, sc)) if d.metrics else None)
                       for _, d in cols]])
    if problem.objective.constraints:
        rows.append([cell("feasible", text="**feasible** (every g <= 0)"), "",
                     *[cell(d.feasible, (*s, "feasible")) for (_, d), s in zip(cols, srcs)]])
    rows.append([cell("F", text="**F** (objective)"), "",
                 *[cell(d.objective, (*s, "objective")) for (_, d), s in zip(cols, srcs)]])
    page.table("designs", header, rows)
    page.items(bounds_lines(result, cfg, cols))


def scenarios_section(page: Page, problem, stop_time: float) -> None:
    page.heading("Scenarios")
    rows = [[cell(s.name, text=f"`{s.name}`"), s.weight,
             stop_time if s.stop_time is None else s.stop_time,
             ", ".join(f"`{k}` = {v}" for k, v in s.parameters.items())]
            for s in problem.scenarios]
    page.table("scenarios", ["scenario", "weight", "stop time (s)", "parameters"], rows)


def per_scenario_section(page: Page, result, cfg, problem, cols) -> None:
    """Every measure in every scenario: a chart (one measure at a time, chosen from a
    menu) and the table of all of them."""
    import plotly.graph_objects as go
    from .objective import metric_name, scenario_key
    page.heading("Every measure per scenario")
    names = [s.name for s in problem.scenarios]
    srcs = [src_of(result, label, cfg.report) for label, _ in cols]
    fig = go.Figure()
    buttons = []
    n = len(cols)
    for i, m in enumerate(problem.measures):
        for label, d in cols:
            fig.add_trace(go.Scatter(
                x=names, y=[d.metrics.get(scenario_key(s, m.name), math.nan) for s in names],
                mode="lines+markers", name=label, visible=i == 0, legendgroup=label,
                hovertemplate=f"{label}<br>%{{x}}: %{{y:.6g}}{suffix(m.name, result.units)}"
                              "<extra></extra>"))
        vis = [j // n == i for j in range(n * len(problem.measures))]
        buttons.append(dict(label=labelled(m.name, result.units), method="update",
                            args=[{"visible": vis},
                                  {"yaxis": {"title": {"text": labelled(m.name, result.units)}}}]))
    first = problem.measures[0].name
    fig.update_layout(updatemenus=[dict(buttons=buttons, x=0, xanchor="left", y=1.18,
                                        yanchor="top")],
                      yaxis_title=labelled(first, result.units), xaxis_title="scenario",
                      height=420)
    page.figure("per-scenario", fig)
    rows = []
    for m in problem.measures:
        for s in names:
            key = scenario_key(s, m.name)
            rows.append([cell(s, text=f"`{s}`"), cell(m.name, text=f"`{m.name}`"),
                         unit_of(m.name, result.units),
                         *[cell(d.metrics.get(key), (*src, "metrics", metric_name(key))
                                if key in d.metrics else None)
                           for (_, d), src in zip(cols, srcs)]])
    page.table("per-scenario", ["scenario", "measure", "unit", *[label for label, _ in cols]],
               rows)


def histories_section(page: Page, result, cfg, series) -> None:
    """The configured figures as interactive time histories (zoom to read a window)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    from . import histories
    page.heading("Time histories")
    if series is None:
        page.text("This run folder records no time histories (signals.json): its figures "
                  "are the PNGs only.")
        return
    page.text(f"Each trace holds at most {TRACE_POINTS} samples (per bucket the minimum and "
              f"the maximum, so the peaks stay); drag to zoom into a window, double-click "
              f"to zoom out. Every sample is in `signals.json`.")
    from .default_fmu import lift_off_levels
    from .outputs import plotted_designs
    from .report import lift_off_lines
    for f in cfg.report.figures:
        shown = cfg.figure_scenario(f)
        designs = series.get(f.scenario, {})
        levels = lift_off_levels(cfg, shown, plotted_designs(result, cfg.report),
                                 [s.output for s in f.signals])
        fig = make_subplots(rows=len(f.signals), cols=1, shared_xaxes=True,
                            vertical_spacing=0.06)
        for r, s in enumerate(f.signals, start=1):
            for k, (label, sig) in enumerate(designs.items()):
                if s.output not in sig:
                    continue
                t, y = histories.envelope(sig["time"], sig[s.output], TRACE_POINTS)
                fig.add_trace(go.Scatter(x=t, y=y, mode="lines", name=label,
                                         legendgroup=label, showlegend=r == 1,
                                         line=dict(width=1, color=_COLOURS[k % len(_COLOURS)]),
                                         hovertemplate=f"{label}<br>t = %{{x:.4g}} s<br>"
                                                       f"{html.escape(display_label(s.label))}"
                                                       " = %{y:.6g}<extra></extra>"),
                              row=r, col=1)
            for level, text in lift_off_lines(levels.get(s.output, {})):
                fig.add_hline(y=level, line=dict(dash="dash", color="black", width=1),
                              annotation_text=text, annotation_position="bottom left",
                              annotation_bgcolor="rgba(255,255,255,0.8)", row=r, col=1)
            fig.update_yaxes(title_text=display_label(s.label), row=r, col=1)
        fig.update_xaxes(title_text="time (s)", row=len(f.signals), col=1)
        title = (f.title or f.file) + (f" (scenario {shown})" if shown else "")
        fig.update_layout(title=title, height=230 * len(f.signals) + 120,
                          legend=dict(orientation="h", y=1.02, yanchor="bottom", x=0,
                                      xanchor="left"), margin=dict(t=90))
        page.figure(f.file.rsplit(".", 1)[0], fig)


_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf")


def design_text(design: dict, names: Sequence[str], units: dict) -> str:
    """A design's variables as hover lines (``k_sf = 15000 N/m``)."""
    return "<br>".join(f"{n} = {design[n]:.6g} {unit_of(n, units)}".rstrip() for n in names)
