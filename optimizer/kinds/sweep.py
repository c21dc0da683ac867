"""Designs of experiments (:mod:`optimizer.sweep`): every column of the problem at every
point; the result is the table, and its best point."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import schema
from ..sweep import SweepSettings
from .batched import Batched


#: ``[sweep]``: the design's ``kind`` by name and integers; SweepSettings checks them.
schema.describe(SweepSettings, kind=schema.key(), points=schema.key(read=schema.integer),
                batch=schema.key(read=schema.integer))


class SweepStudy(Batched):
    """A grid, a Latin hypercube or Sobol points; the best point where the constraints hold."""
    name = "sweep"
    settings_type = SweepSettings
    budget = {"swarm_size": "points"}
    needs = ("scipy",)
    member_name = "point"
    members = "points"

    def sample(self):
        from ..sweep import Sweep
        return Sweep(self.lower, self.upper, self.settings, seed=self.seed)

    def noted(self) -> list[list[float]]:
        """The best point: the lowest F among the points where every constraint holds
        (among all points if none does); none if every point failed."""
        table = self.algorithm.table()
        if not len(table):
            return []
        d = self.algorithm.X.shape[1]
        X, Y = table[:, :d], table[:, d:]
        F = Y[:, -1]
        holds = np.array([self.problem.holds(dict(zip(self.problem.metric_keys, y)))
                          for y in Y], dtype=bool)
        pool = np.flatnonzero(holds & np.isfinite(F))
        if not len(pool):
            pool = np.flatnonzero(np.isfinite(F))
        if not len(pool):
            return []
        return [list(X[pool[np.argmin(F[pool])]])]  # argmin: the first of equal values

    def conclude(self, result, noted: list) -> None:
        result.best = noted[0] if noted else None

    def describe(self) -> str:
        s = self.settings
        if s.kind == "grid":
            return f"Sweep: a grid of {' x '.join([str(s.points)] * len(self.names))} points"
        return f"Sweep: {s.kind}, {s.points} points"

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """sweep.png for one or two variables, each constraint's limit drawn."""
        from .. import plots
        from ..units import labelled
        if len(result.design_names) > 2:
            return
        problem = self.problem
        x, y = self.table(result, trials)
        limits = {c.label if problem.scenarios else c.measure.name: c.limit
                  for c in problem.objective.constraints}

        def named(key: str) -> str:
            return labelled(key, result.units)
        senses = {named(c.label if problem.scenarios else c.measure.name): c.sense
                  for c in problem.objective.constraints}
        shown = [(label, d) for label, d in reversed(result.compared(cfg.report, " (this run)"))]
        marks = {label: [d.design[n] for n in result.design_names] for label, d in shown}
        plots.plot_sweep(x, [named(n) for n in result.design_names],
                         {named(k): v for k, v in y.items()}, run_dir / "sweep.png",
                         f"{cfg.name}: sweep", {named(k): v for k, v in limits.items()},
                         marks, senses)

    def table(self, result, trials) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The points and their headline measures (:attr:`Problem.headline`)."""
        problem = self.problem
        x = np.array([[t.design[n] for n in result.design_names] for t in trials])
        columns = {c: j for j, c in enumerate(problem.columns)}
        v = np.array([problem.vector(t.metrics, t.objective)
                      for t in trials]).reshape(len(trials), -1)
        return x.reshape(len(trials), -1), {h: v[:, columns[h]] for h in problem.headline}

    def report_section(self, result, cfg, trials) -> list[str]:
        """Where the constraints hold, the best point, and where the table and plot are."""
        from ..report import fmt, violated
        problem = self.problem
        plotted = len(result.design_names) <= 2
        lines = ["## Sweep", "", f"{result.evaluations} points; every measure of every point is "
                 "in `evaluations.csv`" + ("; `sweep.png` plots the objective's measures"
                                           + (" with each constraint's limit" if
                                              problem.objective.constraints else "") + "."
                                           if plotted else "."), ""]
        ok = [t for t in trials if t.ok]
        for c in problem.objective.constraints:
            n = sum(c.g(c.value(t.metrics, problem.scenarios)) <= 0.0 for t in ok)
            name = c.label if problem.scenarios else c.measure.name
            lines.append(f"- `{name}` {c.relation} {c.limit:g} holds at {n} of {len(trials)} "
                         f"points.")
        if problem.objective.constraints:
            lines.append(f"- Every constraint holds at {result.feasible_evaluations} of "
                         f"{len(trials)} points.")
        if len(ok) < len(trials):
            lines.append(f"- {len(trials) - len(ok)} points failed (see `evaluations.csv`).")
        if result.best is not None:
            where = ", ".join(f"`{n}` = {result.best.design[n]:.6g}" for n in result.design_names)
            if result.best.feasible is False:
                lines.append(f"- No point meets every constraint: none is an optimum. The lowest "
                             f"F is at {where}; F = {fmt(result.best.objective)}, "
                             f"{violated(result.best.violations)}.")
            else:
                rule = " where every constraint holds" if problem.objective.constraints else ""
                lines.append(f"- Best point (lowest F{rule}): {where}; "
                             f"F = {fmt(result.best.objective)}.")
        return lines + [""]

    def plot_files(self, result) -> list[tuple[str, str]]:
        return [("sweep.png", "the objective's measures over the sweep")] \
            if len(result.design_names) <= 2 else []

    page_heading = "Sweep"

    def page_section(self, page, result, cfg, trials) -> None:
        """The map of each measure the objective reads over one or two variables, each
        constraint's limit and its feasible side, the best point and the baseline marked;
        every point in a table."""
        import plotly.graph_objects as go
        from plotly.subplots import make_subplots
        from ..html_report import cell, design_text
        from ..units import labelled
        problem, names, units = self.problem, list(result.design_names), result.units
        trials = list(trials)
        page.heading(self.page_heading)
        x, y = self.table(result, trials)
        limits = {c.label if problem.scenarios else c.measure.name: c
                  for c in problem.objective.constraints}
        marks = [(label, d) for label, d in result.compared(cfg.report, " (this run)")]
        if len(names) <= 2 and len(trials):
            shown = list(y)
            cols = min(2, len(shown))
            rows = -(-len(shown) // cols)
            fig = make_subplots(rows=rows, cols=cols, subplot_titles=[
                labelled(s, units) for s in shown], horizontal_spacing=0.2,
                vertical_spacing=0.16)
            hover = [design_text(t.design, names, units) for t in trials]
            for n, s in enumerate(shown):
                r, c = n // cols + 1, n % cols + 1
                v = y[s]
                text = [f"{h}<br>{s} = {val:.6g}" for h, val in zip(hover, v)]
                if len(names) == 1:
                    order = np.argsort(x[:, 0], kind="stable")
                    fig.add_trace(go.Scatter(x=x[order, 0], y=v[order], mode="lines+markers",
                                             name=s, showlegend=False,
                                             hovertext=[text[i] for i in order],
                                             hoverinfo="text"), row=r, col=c)
                    if s in limits:
                        side = "below" if limits[s].sense == "max" else "above"
                        fig.add_hline(y=limits[s].limit, line_dash="dash", line_color="red",
                                      annotation_text=f"limit {limits[s].limit:g} (feasible "
                                                      f"{side})", row=r, col=c)
                else:
                    fig.add_trace(go.Scatter(
                        x=x[:, 0], y=x[:, 1], mode="markers", showlegend=False,
                        marker=dict(size=14, symbol="square", color=v, colorscale="Viridis",
                                    colorbar=dict(len=0.8 / rows, y=1 - (r - 0.5) / rows,
                                                  x=_right(fig, n) + 0.005, xanchor="left",
                                                  thickness=12)),
                        hovertext=text, hoverinfo="text", name=s), row=r, col=c)
                    if s in limits:  # feasible points ringed: the side where it holds
                        lim = limits[s]
                        ok = np.array([lim.g(val) <= 0.0 for val in v])
                        fig.add_trace(go.Scatter(
                            x=x[ok, 0], y=x[ok, 1], mode="markers", showlegend=False,
                            marker=dict(size=20, symbol="square-open", color="red"),
                            name=f"{s} {lim.relation} {lim.limit:g}", hoverinfo="skip"),
                            row=r, col=c)
                    for m, (label, d) in enumerate(marks):
                        fig.add_trace(go.Scatter(
                            x=[d.design[names[0]]], y=[d.design[names[1]]], mode="markers",
                            name=label, legendgroup=label, showlegend=n == 0,
                            marker=dict(symbol="star" if m == len(marks) - 1 else "x",
                                        size=16, color="red" if m == len(marks) - 1
                                        else "black"),
                            hovertext=[f"<b>{label}</b><br>"
                                       + design_text(d.design, names, units)],
                            hoverinfo="text"), row=r, col=c)
                    fig.update_yaxes(title_text=labelled(names[1], units), row=r, col=c)
                fig.update_xaxes(title_text=labelled(names[0], units), row=r, col=c)
            fig.update_layout(height=380 * rows + 80, title="The sweep" + (
                "; red squares: where the constraint holds" if limits and len(names) == 2
                else ""), legend=dict(orientation="h", y=-0.12))
            page.figure("sweep", fig)
        for c in problem.objective.constraints:
            name = c.label if problem.scenarios else c.measure.name
            held = sum(t.ok and c.g(c.value(t.metrics, problem.scenarios)) <= 0.0
                       for t in trials)
            if not held:
                page.text(f"`{name}` {c.relation} {c.limit:g} holds at no point of the sweep.")
        header = ["index", *[labelled(n, units) for n in names],
                  *[labelled(s, units) for s in y], "status"]
        rows_ = [[cell(t.index), *[cell(t.design[n]) for n in names],
                  *[cell(float(y[s][i])) for s in y], t.status.value]
                 for i, t in enumerate(trials)]
        page.table("points", header, rows_, caption="Every point (`evaluations.csv` has "
                   "every measure)")


def _right(fig, n: int) -> float:
    """The right edge of subplot ``n`` (0-based) on the page, where its colour bar goes."""
    return fig.layout["xaxis" if n == 0 else f"xaxis{n + 1}"].domain[1]
