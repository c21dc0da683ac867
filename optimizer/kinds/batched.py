"""Kinds that evaluate a fixed sample, told in batches: every column of the problem."""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from ..trial import Trial
from .base import Damaged, StudyKind, replay


class Batched(StudyKind):
    """A fixed sample (``self.algorithm``: its points ``X``, told rows ``Y``), told in
    batches of ``settings.batch``; each design told as the :attr:`Problem.columns` vector."""
    history_columns = ("batch", "evaluations", "failed")
    #: Its members' plural in the command line's lines ("samples", "points").
    members = "samples"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.algorithm = self.sample()
        self.columns = len(self.problem.columns)
        self._step = 0

    def sample(self):
        """The algorithm that holds the sample (ask/tell in batches)."""
        raise NotImplementedError

    @property
    def done(self) -> bool:
        return self.algorithm.done

    @property
    def step(self) -> int:
        return self._step

    @property
    def total(self) -> int:
        return math.ceil(len(self.algorithm.X) / self.algorithm.settings.batch)

    @property
    def batch_size(self) -> int:
        return min(self.algorithm.settings.batch, len(self.algorithm.X))

    def ask(self) -> np.ndarray:
        return self.algorithm.ask()

    def tell(self, scored: list[Trial], evaluations: int) -> dict:
        rows = np.array([self.problem.vector(s.metrics, s.objective) for s in scored])
        self.algorithm.tell(rows.reshape(len(rows), self.columns))
        self._step += 1
        return {"batch": self._step - 1, "evaluations": evaluations,
                "failed": int(sum(not s.ok for s in scored))}

    def state(self) -> dict | None:
        return {"told": int(sum(len(y) for y in self.algorithm.Y))}

    def restore(self, records: Iterable[dict], history: Sequence[dict] | None = None) -> None:
        """Tell the committed records again, batch by batch, as they were told (each
        checked against the sample's point)."""
        told = replay(self, records, self.problem, self.names, history)
        if told != (self._stored or {}).get("told", told):
            raise Damaged(f"{told} records, but the checkpoint counts "
                          f"{self._stored.get('told')!r}")

    def feasibility_lines(self, result) -> list[str]:
        return [f"  {result.feasible_evaluations} of {result.evaluations} {self.members} "
                f"meet every constraint"]
