"""Multi-objective search: pymoo's NSGA-II driven ask/tell, like :class:`pso.ParticleSwarm`.

The caller evaluates each generation anywhere (any number of workers) and tells the
objective matrix ``F`` (minimized) and the constraint matrix ``G`` (``g <= 0`` feasible).
A failed evaluation (``inf``/``NaN`` in its row) is told as infeasible, never as a good
design: it gets finite stand-in objectives and a violation in an extra constraint column,
so NSGA-II's ranking stays well defined. The front is an archive: the feasible designs
that no feasible design evaluated so far dominates. NSGA-II's own population is not that
set: when its first rank outgrows the population, crowding drops members, and a later
offspring that one of them dominates can take their place (measured on the shipped study:
17 of 40 final members dominated by earlier designs, the hypervolume falling). All randomness is pymoo's ``numpy`` Generator
(seeded at setup), so the same seed gives the same run whatever evaluates it: a search is
continued by telling a fresh one (same seed) the recorded generations again, never from a
pickled algorithm (a run folder is data, and loading a pickle runs code).
Nothing here knows about FMUs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# pymoo is imported where it is used: a config that names no Pareto study never loads it.

#: Objective value a failed evaluation is told as (finite: ranking needs numbers).
FAILED_F = 1e30


@dataclass(frozen=True)
class ParetoSettings:
    """NSGA-II population size and number of generations (the initial one included).
    ``reference``: the hypervolume's reference point, one value per objective; empty: 1.1 x
    the worst feasible value of the first generation (fixed then, so that the hypervolume
    of every generation is measured against the same point)."""
    population: int = 40
    generations: int = 50
    reference: tuple[float, ...] = ()

    def __post_init__(self):
        for name, value, low in (("population", self.population, 4),
                                 ("generations", self.generations, 1)):
            if isinstance(value, bool) or int(value) != value or value < low:
                raise ValueError(f"pareto.{name} = {value!r} must be an integer >= {low}")


class ParetoSearch:
    """NSGA-II over the box ``[lower, upper]`` for ``n_obj`` objectives and ``n_constr`` constraints."""

    def __init__(self, lower, upper, n_obj: int, n_constr: int = 0,
                 settings: ParetoSettings = ParetoSettings(), seed: int = 0):
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.problem import Problem
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        if lower.shape != upper.shape or lower.ndim != 1 or np.any(lower >= upper):
            raise ValueError("lower and upper must be 1-D, same length, lower < upper")
        if n_obj < 2:
            raise ValueError(f"a Pareto search needs 2 or more objectives, got {n_obj}")
        self.n_obj, self.n_constr = n_obj, n_constr
        self.settings = settings
        # one extra constraint column marks failed evaluations infeasible
        self.problem = Problem(n_var=lower.size, n_obj=n_obj, n_ieq_constr=n_constr + 1,
                               xl=lower, xu=upper)
        self.algorithm = NSGA2(pop_size=settings.population, eliminate_duplicates=True)
        self.algorithm.setup(self.problem, termination=("n_gen", settings.generations),
                             seed=seed, verbose=False)
        self._asked = None
        self.history: list[dict] = []  # per generation: evaluations so far, front size
        # the feasible non-dominated designs told so far, in the order they were told
        self._front_X = np.zeros((0, lower.size))
        self._front_F = np.zeros((0, n_obj))

    @property
    def done(self) -> bool:
        """True once the last generation has been told."""
        return self._asked is None and not self.algorithm.has_next()

    @property
    def generation(self) -> int:
        """Generations told so far."""
        return len(self.history)

    def ask(self) -> np.ndarray:
        """Designs to evaluate next (the same ones again if asked twice before a tell)."""
        if self._asked is None:
            if not self.algorithm.has_next():
                raise RuntimeError("the search has done all its generations")
            self._asked = self.algorithm.ask()
        return np.array(self._asked.get("X"), dtype=float)

    def tell(self, F, G=None) -> None:
        """Objectives ``F`` (n x n_obj) and constraints ``G`` (n x n_constr) of the last ask."""
        from pymoo.core.evaluator import Evaluator
        from pymoo.problems.static import StaticProblem
        if self._asked is None:
            raise RuntimeError("tell() must follow ask()")
        n = len(self._asked)
        F = np.asarray(F, dtype=float).reshape(n, self.n_obj)
        G = (np.zeros((n, 0)) if G is None or self.n_constr == 0
             else np.asarray(G, dtype=float).reshape(n, self.n_constr))
        failed = ~(np.all(np.isfinite(F), axis=1) & np.all(np.isfinite(G), axis=1))
        feasible = ~failed & np.all(G <= 0.0, axis=1)
        self._archive(np.asarray(self._asked.get("X"), float)[feasible], F[feasible])
        F = np.where(failed[:, None], FAILED_F, F)
        G = np.where(failed[:, None], FAILED_F, G)
        G = np.hstack([G, np.where(failed, 1.0, -1.0)[:, None]])
        Evaluator().eval(StaticProblem(self.problem, F=F, G=G), self._asked)
        self.algorithm.tell(infills=self._asked)
        self._asked = None
        self.history.append({"generation": self.generation + 1,
                             "evaluations": int(self.algorithm.evaluator.n_eval),
                             "front": len(self.front()[0])})

    def front(self) -> tuple[np.ndarray, np.ndarray]:
        """The feasible designs told so far that no other feasible one dominates, and their
        objectives (in the order they were told; a design told twice appears once)."""
        return self._front_X.copy(), self._front_F.copy()

    def _archive(self, X: np.ndarray, F: np.ndarray) -> None:
        """Merge feasible designs ``X`` with objectives ``F`` into the front."""
        from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
        if not len(X):
            return
        X, F = np.vstack([self._front_X, X]), np.vstack([self._front_F, F])
        keep, seen = [], set()
        for i in sorted(NonDominatedSorting().do(F, only_non_dominated_front=True)):
            key = X[i].tobytes()
            if key not in seen:  # a design proposed again (pymoo only avoids duplicates
                seen.add(key)    # within its population)
                keep.append(i)
        self._front_X, self._front_F = X[keep], F[keep]


def hypervolume(F, reference) -> float:
    """Hypervolume of the points ``F`` (minimized) dominated up to ``reference``."""
    from pymoo.indicators.hv import HV
    F = np.asarray(F, dtype=float)
    if F.size == 0:
        return 0.0
    return float(HV(ref_point=np.asarray(reference, dtype=float))(F))


def knee(F) -> int:
    """Index of the knee of a front: the point nearest the ideal point after normalizing
    each objective to [0, 1] over the front (a common compromise choice)."""
    F = np.asarray(F, dtype=float)
    if len(F) == 0:
        raise ValueError("an empty front has no knee")
    low, high = F.min(axis=0), F.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    return int(np.argmin(np.linalg.norm((F - low) / span, axis=1)))
