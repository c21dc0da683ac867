"""The paper's study: one objective F, the paper's PSO (:mod:`optimizer.pso`)."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .. import schema
from ..errors import ConfigError
from ..trial import Trial
from ..pso import CONSTRAINT_HANDLING, ParticleSwarm, PSOSettings
from .base import Damaged, StudyKind, canonical, finite_mean, replay


def _number(value, where, context):
    """A number, kept as given (an integer ``swarm_size`` is written back as one)."""
    schema.number(value, where)
    return value


def _handling(value, where, context):
    if not isinstance(value, str):
        raise ConfigError(f"{where} = {value!r} must be one of {', '.join(CONSTRAINT_HANDLING)}")
    return value


#: ``[pso]``: numbers, and ``constraint_handling`` by name; PSOSettings checks their ranges.
schema.describe(PSOSettings, **{f.name: schema.key(read=_number)
                                for f in dataclasses.fields(PSOSettings)
                                if f.name != "constraint_handling"},
                constraint_handling=schema.key(read=_handling))


class PsoStudy(StudyKind):
    """The paper's PSO over the design box; its result is the best design found."""
    name = "pso"
    settings_type = PSOSettings
    budget = {"swarm_size": "swarm_size", "iterations": "iterations"}
    step_name, member_name = "iteration", "particle"
    history_columns = ("iteration", "evaluations", "best", "mean", "spread", "failed")
    progress_keys = ("best",)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.swarm = ParticleSwarm(self.lower, self.upper, self.settings, seed=self.seed)

    @property
    def done(self) -> bool:
        return self.swarm.done

    @property
    def step(self) -> int:
        s = self.swarm.state
        return 0 if s is None else s.k + int(s.evaluated)

    @property
    def total(self) -> int:
        return self.settings.iterations + 1

    @property
    def batch_size(self) -> int:
        return self.settings.swarm_size

    def ask(self) -> np.ndarray:
        self._x = self.swarm.ask()
        return self._x

    def tell(self, scored: list[Trial], evaluations: int) -> dict:
        f = np.array([s.objective for s in scored])
        k = self.swarm.state.k
        if self.settings.constraint_handling == "feasibility":
            self.swarm.tell(f, np.array([s.violation for s in scored]))
        else:
            self.swarm.tell(f)
        return {"iteration": k, "evaluations": evaluations, "best": self.swarm.state.gbest_f,
                "mean": finite_mean(f),
                "spread": float(np.mean(np.std(self._x, axis=0) / (self.upper - self.lower))),
                "failed": int(np.sum(~np.isfinite(f)))}

    def state(self) -> dict | None:
        return self.swarm.state.to_json() if self.swarm.state else None

    def restore(self, records: Iterable[dict], history: Sequence[dict] | None = None) -> None:
        """Replay the swarm from its seed (positions asked, objectives from the recorded
        metrics); its state must then be the checkpoint's."""
        replay(self, records, self.problem, self.names, history)
        if canonical(self.state() or {}) != canonical(self._stored or {}):
            raise Damaged("the swarm's state is not what its records give")

    def noted(self) -> list[list[float]]:
        return [list(self.swarm.state.gbest_x)]

    def conclude(self, result, noted: list) -> None:
        result.best = noted[0]

    def describe(self) -> str:
        return f"PSO: {self.settings.swarm_size} particles, {self.settings.iterations} iterations"

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """convergence.png: best and mean F per iteration, the baseline's and the references'
        F beside."""
        from ..report import plot_convergence
        refs = {label: v.objective for label, v in result.others(cfg.report)
                if math.isfinite(v.objective)}
        plot_convergence(result.history, run_dir / "convergence.png", refs)

    def plot_files(self, result) -> list[tuple[str, str]]:
        return [("convergence.png", "best and mean F per iteration")]

    page_heading = "Convergence"

    def page_section(self, page, result, cfg, trials) -> None:
        """Best and mean F per iteration, the baseline's and the references' F beside; the
        history as a table."""
        import plotly.graph_objects as go
        page.heading(self.page_heading)
        h = result.history
        k = [r["iteration"] for r in h]
        fig = go.Figure()
        fig.add_trace(go.Scatter(x=k, y=[r["best"] for r in h], mode="lines+markers",
                                 name="best F", hovertemplate="iteration %{x}<br>best F = "
                                 "%{y:.6g}<extra></extra>"))
        fig.add_trace(go.Scatter(x=k, y=[r["mean"] for r in h], mode="lines", name="swarm "
                                 "mean F (finite)", opacity=0.7,
                                 hovertemplate="iteration %{x}<br>mean F = %{y:.6g}"
                                 "<extra></extra>"))
        best = [r["best"] for r in h if math.isfinite(r["best"])]
        top = max(best) if best else 1.0
        far = []
        for label, d in result.others(cfg.report):
            if not math.isfinite(d.objective):
                continue
            if d.objective > 3 * top:  # drawn, it would squeeze the swarm's curve flat
                far.append(f"{label}: F = {d.objective:.6g}")
                continue
            fig.add_trace(go.Scatter(x=[k[0], k[-1]], y=[d.objective] * 2, mode="lines",
                                     name=f"{label}: F = {d.objective:.4g}",
                                     line=dict(dash="dash", width=1),
                                     hovertemplate=f"{label}<br>F = %{{y:.6g}}<extra></extra>"))
        fig.update_layout(xaxis_title="iteration", yaxis_title="objective F", height=420,
                          title="Best and mean F per iteration")
        page.figure("convergence", fig)
        if far:
            page.text("Beyond the plotted range (not drawn): " + "; ".join(far) + ".")
        from ..html_report import cell
        page.table("history", list(self.history_columns),
                   [[cell(r[c], ("history", i, c)) for c in self.history_columns]
                    for i, r in enumerate(h)])
