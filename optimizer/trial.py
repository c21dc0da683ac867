"""One evaluated design, as every part of a study sees it (optuna's ``FrozenTrial``), and
the one way designs are evaluated (pymoo's ``Evaluator``).

A :class:`Trial` is frozen: the study is told it, the run store appends it
(:meth:`Trial.to_record` is its line in ``evaluations.jsonl``, :meth:`Trial.from_record`
reads one back), the outputs tabulate it and ``result.json`` holds the designs of note as
:meth:`Trial.to_dict`. :func:`evaluate` lays a batch of designs out as design x scenario
simulations (:meth:`~optimizer.problem.Problem.tasks`), maps them on an executor and
scores each design from its simulations (:meth:`~optimizer.problem.Problem.score`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Callable, Sequence

from .objective import named_metrics


class TrialState(StrEnum):
    """How a design's evaluation ended (its first failing simulation's outcome)."""
    OK = "ok"
    FMU_ERROR = "fmu_error"       # the FMU refused a value or failed a step
    NONFINITE = "nonfinite"       # a measure came out NaN or infinite
    WORKER_DIED = "worker_died"   # the worker process died (twice) running it
    TIMEOUT = "timeout"           # it ran past its time limit (twice, if derived)

    @property
    def transient(self) -> bool:
        """An outcome that says nothing about the design (the machine's, not the FMU's)."""
        return self in (TrialState.WORKER_DIED, TrialState.TIMEOUT)


@dataclass(frozen=True)
class Trial:
    """One design, evaluated in every scenario and scored. ``metrics`` are keyed
    ``(scenario, measure)`` with scenarios, ``measure`` without (strings only in files:
    :func:`~optimizer.objective.metric_name`); ``objective`` is F (inf if any
    simulation failed), ``objectives`` the weighted terms (a Pareto study's objectives),
    ``constraints`` the g values (<= 0 where one holds); ``violations`` what the design
    violates (:meth:`Objective.violations`; ``None`` without constraints). ``index``,
    ``step``, ``member``: its place in the study (record number, batch, place in the batch);
    ``None`` for a design the study did not ask (the baseline, a reference)."""
    design: dict[str, float]
    metrics: dict[str, float]
    status: TrialState
    reason: str
    objective: float
    objectives: tuple[float, ...] = ()
    constraints: tuple[float, ...] = ()
    violations: list[dict] | None = None
    index: int | None = None
    step: int | None = None
    member: int | None = None
    #: The FMU's warnings, one tuple per simulation (scenario order); not recorded.
    warnings: tuple[tuple[str, ...], ...] = ()
    #: The FMI setter that refused a value of the failed simulation, if one did
    #: (:class:`~optimizer.plant.Refusal`); not recorded.
    refusal: object = None
    #: A calibration's weighted residuals (simulated - measured) / sigma, every experiment
    #: and signal in order; empty for every other kind (and for a failed design).
    residuals: tuple[float, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status is TrialState.OK

    @property
    def violation(self) -> float:
        """The total violation ``sum(max(0, g))``: 0 for a feasible design, inf for a failed
        one (Deb's feasibility rules compare it)."""
        if not self.ok or not all(math.isfinite(g) for g in self.constraints):
            return math.inf
        return float(sum(max(0.0, g) for g in self.constraints))

    @property
    def feasible(self) -> bool | None:
        """Whether every constraint holds (``None`` without constraints)."""
        return None if self.violations is None else not self.violations

    def placed(self, index: int, step: int, member: int) -> "Trial":
        """This trial at its place in the study."""
        return Trial(self.design, self.metrics, self.status, self.reason, self.objective,
                     self.objectives, self.constraints, self.violations, index, step, member,
                     warnings=self.warnings, refusal=self.refusal, residuals=self.residuals)

    # -- the file boundary -----------------------------------------------------------------

    def to_record(self) -> dict:
        """Its line in ``evaluations.jsonl`` (the batch and member under the keys format 2
        of the run folder names them for every kind)."""
        r = {"index": self.index, "iteration": self.step, "particle": self.member,
             "design": self.design, "metrics": named_metrics(self.metrics),
             "objective": self.objective, "status": self.status.value,
             "reason": self.reason}
        if self.residuals:
            r["residuals"] = list(self.residuals)
        return r

    @classmethod
    def from_record(cls, r: dict, key: Callable[[str], object] = str) -> "Trial":
        """A committed line of ``evaluations.jsonl`` (checked when its folder was opened:
        :func:`optimizer.kinds.replay`); ``key``: a metric's key from its name in the file
        (:meth:`Problem.metric_key`). Not scored again, so it has no objectives, constraint
        values or violations."""
        return cls({n: float(v) for n, v in r["design"].items()},
                   {key(k): float(v) for k, v in r["metrics"].items()}, TrialState(r["status"]),
                   r["reason"], float(r["objective"]), index=r["index"], step=r["iteration"],
                   member=r["particle"],
                   residuals=tuple(map(float, r.get("residuals", ()))))

    def to_dict(self) -> dict:
        """As ``result.json`` holds a design of note."""
        d = {"design": self.design, "objective": self.objective,
             "metrics": named_metrics(self.metrics)}
        if self.violations is not None:
            d["feasible"] = not self.violations
            d["violations"] = self.violations
        if self.objectives:
            d["objectives"] = list(self.objectives)
        if self.residuals:  # a calibration's: its figures and statistics are read from them
            d["residuals"] = list(self.residuals)
        if not self.ok:
            d.update(status=self.status.value, reason=self.reason)
        return d

    def failure(self) -> dict:
        """As ``result.json``'s ``failed`` list names a failed evaluation."""
        return {"index": self.index, "iteration": self.step, "particle": self.member,
                "design": self.design, "status": self.status.value, "reason": self.reason}


def evaluate(executor, problem, X: Sequence[Sequence[float]], first: int | None = None,
             step: int | None = None) -> list[Trial]:
    """Each design of ``X`` simulated in every scenario of ``problem`` on ``executor`` (one
    map) and scored; with ``first`` and ``step``, placed as records ``first, first + 1, ...``
    of batch ``step``."""
    if not len(X):
        return []
    designs, conditions = problem.tasks(X)
    trials = problem.score(X, executor.map(designs, conditions))
    if first is None:
        return trials
    return [t.placed(first + i, step, i) for i, t in enumerate(trials)]
