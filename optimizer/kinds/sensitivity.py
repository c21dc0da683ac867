"""Global sensitivity: Sobol indices (SALib, :mod:`optimizer.sensitivity`) of every column
of the problem to every design variable."""
from __future__ import annotations

from pathlib import Path

from .. import schema
from ..objective import metric_name
from ..sensitivity import SobolSettings
from .batched import Batched


#: ``[sensitivity]``: integers; SobolSettings checks their ranges.
schema.describe(SobolSettings, base=schema.key(read=schema.integer),
                batch=schema.key(read=schema.integer))


class SensitivityStudy(Batched):
    """Saltelli's sample of the box; the result is each measure's S1 and ST."""
    name = "sensitivity"
    settings_type = SobolSettings
    budget = {"swarm_size": "base"}
    needs = ("SALib", "scipy")

    def sample(self):
        from ..sensitivity import SobolSampler
        return SobolSampler(self.names, self.lower, self.upper, self.settings, seed=self.seed)

    def conclude(self, result, noted: list) -> None:
        #: Sobol indices per column (:class:`~optimizer.sensitivity.Indices`).
        self.indices = dict(zip(self.problem.columns, self.algorithm.analyze()))

    def result_fields(self) -> dict:
        return {"sensitivity": {metric_name(k): {"S1": list(v.S1), "S1_conf": list(v.S1_conf),
                                    "ST": list(v.ST), "ST_conf": list(v.ST_conf),
                                    "failures": v.failures}
                                for k, v in self.indices.items()}}

    def describe(self) -> str:
        return f"Sobol sensitivity (SALib, Saltelli sampling): N = {self.settings.base}"

    def write_tables(self, result, run_dir: Path) -> None:
        """sobol.csv: S1, ST and their confidence half-widths, every measure and variable."""
        from ..atomic import write_csv
        write_csv(run_dir / "sobol.csv",
                  ["measure", "variable", "S1", "S1_conf", "ST", "ST_conf", "failures"],
                  ([metric_name(m), v, float(ix.S1[j]), float(ix.S1_conf[j]), float(ix.ST[j]),
                    float(ix.ST_conf[j]), ix.failures]
                   for m, ix in self.indices.items() for j, v in enumerate(result.design_names)))

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """sobol.png: the indices of the objective's measures."""
        from .. import plots
        shown = {k: self.indices[k] for k in self.problem.headline}
        plots.plot_sobol(result.design_names, shown, run_dir / "sobol.png",
                         f"{cfg.name}: Sobol indices")

    def report_section(self, result, cfg, trials) -> list[str]:
        """A ranking of the variables by ST, for each measure the objective reads."""
        from ..plots import ranking
        lines = ["## Sensitivity", ""]
        if result.feasible_evaluations is not None:
            lines += [f"Every constraint holds at {result.feasible_evaluations} of "
                      f"{result.evaluations} samples.", ""]
        lines += ["Sobol first-order (S1) and total (ST) indices with 95 % confidence "
                  "half-widths (SALib); every measure's in `sobol.csv`, the objective's in "
                  "`sobol.png`. Variables ranked by ST:", ""]
        for measure in self.problem.headline:
            ix = self.indices[measure]
            lines.append(f"`{measure}`:")
            lines.append("")
            ranked = ranking(result.design_names, ix)
            if not ranked:
                lines += [f"undefined ({ix.failures} failed evaluations)", ""]
                continue
            j = {n: i for i, n in enumerate(result.design_names)}
            lines += ["| rank | variable | ST | S1 |", "|---|---|---|---|"]
            for r, (name, st, s1) in enumerate(ranked, start=1):
                lines.append(f"| {r} | `{name}` | {st:.3f} ± {ix.ST_conf[j[name]]:.3f} | "
                             f"{s1:.3f} ± {ix.S1_conf[j[name]]:.3f} |")
            lines.append("")
            runs = overlapping(ranked, [abs(float(ix.ST_conf[j[n]])) for n, _, _ in ranked])
            if runs:
                lines += ["Ranks whose ST intervals overlap, so that their order is not "
                          "significant: " + ", ".join(f"{a}-{b}" for a, b in runs) + ".", ""]
        return lines

    def summary_lines(self, result) -> list[str]:
        from ..plots import ranking
        lines = []
        for m in self.problem.headline:
            ranked = ranking(result.design_names, self.indices[m])
            order = ", ".join(f"{v} {st:.2f}" for v, st, _ in ranked) or "undefined"
            lines.append(f"\nST of {m}: {order}")
        return lines

    def plot_files(self, result) -> list[tuple[str, str]]:
        return [("sobol.png", "Sobol indices of the objective's measures, 95 % intervals")]

    page_heading = "Sensitivity"

    def page_section(self, page, result, cfg, trials) -> None:
        """S1 and ST bars with their 95 % intervals for each measure the objective reads;
        every measure's indices in a table."""
        import plotly.graph_objects as go
        from plotly.subplots import make_subplots
        from ..html_report import cell
        from ..plots import ranking
        names = list(result.design_names)
        page.heading(self.page_heading)
        page.text("Sobol first-order (S1) and total (ST) indices (SALib); the error bars are "
                  "95 % confidence intervals (bootstrap). Where two variables' intervals "
                  "overlap, their order is not significant.")
        shown = list(self.problem.headline)
        cols = min(3, len(shown)) or 1
        rows = -(-len(shown) // cols) or 1
        fig = make_subplots(rows=rows, cols=cols, subplot_titles=shown,
                            horizontal_spacing=0.07, vertical_spacing=0.2)
        for n, m in enumerate(shown):
            ix = self.indices[m]
            r, c = n // cols + 1, n % cols + 1
            for what, colour in (("S1", "#1f77b4"), ("ST", "#ff7f0e")):
                v, e = getattr(ix, what), getattr(ix, f"{what}_conf")
                fig.add_trace(go.Bar(
                    x=names, y=list(v),
                    name=f"{what} ({'first order' if what == 'S1' else 'total'})",
                    legendgroup=what, showlegend=n == 0, marker_color=colour,
                    error_y=dict(type="data", array=[abs(x) for x in e], visible=True),
                    hovertemplate=f"{m}<br>%{{x}}: {what} = %{{y:.3f}} ± %{{error_y.array:.3f}}"
                                  "<extra></extra>"), row=r, col=c)
            fig.update_yaxes(title_text="Sobol index" if c == 1 else None, row=r, col=c)
        fig.update_layout(barmode="group", height=330 * rows + 80,
                          title="Sobol indices with 95 % confidence intervals")
        page.figure("sobol", fig)
        for m in shown:
            ranked = ranking(names, self.indices[m])
            if not ranked:
                page.text(f"`{m}`: undefined ({self.indices[m].failures} failed evaluations).")
        table = []
        for m, ix in self.indices.items():
            mn = metric_name(m)
            for j, v in enumerate(names):
                src = ("sensitivity", mn)
                table.append([cell(mn, text=f"`{mn}`"), cell(v, text=f"`{v}`"),
                              cell(float(ix.S1[j]), (*src, "S1", j)),
                              cell(float(ix.S1_conf[j]), (*src, "S1_conf", j)),
                              cell(float(ix.ST[j]), (*src, "ST", j)),
                              cell(float(ix.ST_conf[j]), (*src, "ST_conf", j))])
        page.table("sobol", ["measure", "variable", "S1", "S1 ± (95 %)", "ST", "ST ± (95 %)"],
                   table, caption="Every measure's indices (as `sobol.csv`)")


def overlapping(ranked, conf) -> list[tuple[int, int]]:
    """Runs of consecutive ranks (1-based, first and last) whose ST intervals
    ``ST ± conf`` overlap their neighbour's: an order the sample cannot tell apart."""
    runs, start = [], None
    for r in range(1, len(ranked)):
        hi, lo = ranked[r - 1][1] - conf[r - 1], ranked[r][1] + conf[r]
        if lo >= hi:
            start = r if start is None else start
        elif start is not None:
            runs.append((start, r))
            start = None
    if start is not None:
        runs.append((start, len(ranked)))
    return runs
