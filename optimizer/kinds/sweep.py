"""Designs of experiments (:mod:`optimizer.sweep`): every column of the problem at every
point; the result is the table, and its best point."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..sweep import SweepSettings
from .batched import Batched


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
        plots.plot_sweep(x, [named(n) for n in result.design_names],
                         {named(k): v for k, v in y.items()}, run_dir / "sweep.png",
                         f"{cfg.name}: sweep", {named(k): v for k, v in limits.items()})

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
