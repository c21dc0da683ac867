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
