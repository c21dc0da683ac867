"""Design of experiments: Latin hypercube or Sobol points (``scipy.stats.qmc``), or a grid.

:class:`Sweep` holds the points and hands them out in batches through the same ask/tell
protocol as the other algorithms; every told row is kept (failures as ``inf``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("lhs", "sobol", "grid")


@dataclass(frozen=True)
class SweepSettings:
    """``kind`` of design, ``points`` (grid: per variable), batch size told at once."""
    kind: str = "lhs"
    points: int = 64
    batch: int = 256

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"sweep.kind = {self.kind!r} must be one of {', '.join(KINDS)}")
        if int(self.points) != self.points or self.points < 2:
            raise ValueError(f"sweep.points = {self.points!r} must be an integer >= 2")
        if int(self.batch) != self.batch or self.batch < 1:
            raise ValueError(f"sweep.batch = {self.batch!r} must be an integer >= 1")


def design(lower, upper, settings: SweepSettings, seed: int = 0) -> np.ndarray:
    """The sweep's points in the box: (n, d)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    d = lower.size
    if settings.kind == "grid":
        if d > 2:
            raise ValueError(f"sweep.kind = 'grid' takes 1 or 2 variables, got {d}")
        axes = [np.linspace(a, b, settings.points) for a, b in zip(lower, upper)]
        return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    from scipy.stats import qmc  # here: scipy.stats takes 0.6 s to import, every command paid it
    sampler = (qmc.LatinHypercube(d=d, seed=seed) if settings.kind == "lhs"
               else qmc.Sobol(d=d, scramble=True, seed=seed))
    unit = sampler.random(settings.points)
    return qmc.scale(unit, lower, upper)


class Sweep:
    """The points of :func:`design`, asked and told in batches."""

    def __init__(self, lower, upper, settings: SweepSettings = SweepSettings(), seed: int = 0):
        self.settings = settings
        self.X = design(lower, upper, settings, seed)
        self.Y: list[np.ndarray] = []

    @property
    def told(self) -> int:
        return sum(len(y) for y in self.Y)

    @property
    def done(self) -> bool:
        return self.told == len(self.X)

    def ask(self) -> np.ndarray:
        if self.done:
            raise RuntimeError("the sweep has all its evaluations")
        return self.X[self.told:self.told + self.settings.batch].copy()

    def tell(self, Y) -> None:
        n = min(self.settings.batch, len(self.X) - self.told)
        Y = np.asarray(Y, dtype=float)
        if len(Y) != n:
            raise ValueError(f"expected {n} rows, got {len(Y)}")
        self.Y.append(Y.reshape(n, -1))

    def table(self) -> np.ndarray:
        """Points and their measures side by side: (n, d + n_out)."""
        return np.hstack([self.X[:self.told], np.vstack(self.Y)]) if self.Y else self.X[:0]
