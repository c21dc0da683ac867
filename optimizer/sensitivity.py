"""Global sensitivity: Sobol first-order and total indices with SALib (Saltelli sampling).

:class:`SobolSampler` samples the box once (SALib's Sobol sequence, scrambled with the
seed), hands the samples out in batches through the same ask/tell protocol as the other
algorithms, so that one loop, one checkpoint and any executor serve it, and analyses each
measure when all are told. A failed evaluation (``inf``/``NaN``) makes the indices of
that measure undefined: they are reported as NaN with the count of failures, never
computed from a silently shortened sample. Nothing here knows about FMUs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# SALib is imported where it is used: a config that names no sensitivity study never loads it.


@dataclass(frozen=True)
class SobolSettings:
    """``base`` samples N (a power of 2; N (d + 2) evaluations) and the batch size told at once."""
    base: int = 256
    batch: int = 256

    def __post_init__(self):
        if int(self.base) != self.base or self.base < 2 or self.base & (self.base - 1):
            raise ValueError(f"sensitivity.base = {self.base!r} must be a power of 2 >= 2")
        if int(self.batch) != self.batch or self.batch < 1:
            raise ValueError(f"sensitivity.batch = {self.batch!r} must be an integer >= 1")


@dataclass
class Indices:
    """Sobol indices of one measure: per variable, with 95 % confidence half-widths."""
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    failures: int = 0


class SobolSampler:
    """Sobol indices of ``n_out`` measures to the variables ``names`` over ``[lower, upper]``."""

    def __init__(self, names, lower, upper, settings: SobolSettings = SobolSettings(), seed: int = 0):
        from SALib.sample import sobol as sobol_sample
        self.names = list(names)
        self.problem = {"num_vars": len(self.names), "names": self.names,
                        "bounds": [[float(a), float(b)] for a, b in zip(lower, upper)]}
        self.settings = settings
        self.X = sobol_sample.sample(self.problem, settings.base, calc_second_order=False,
                                     scramble=True, seed=seed)
        self.seed = seed
        self.Y: list[np.ndarray] = []
        self._next = 0

    @property
    def size(self) -> int:
        """Evaluations the study needs: N (d + 2)."""
        return len(self.X)

    @property
    def done(self) -> bool:
        return sum(len(y) for y in self.Y) == self.size

    def ask(self) -> np.ndarray:
        """The next batch of samples (the same batch again until it is told)."""
        told = sum(len(y) for y in self.Y)
        if told == self.size:
            raise RuntimeError("the study has all its evaluations")
        return self.X[told:told + self.settings.batch].copy()

    def tell(self, Y) -> None:
        """Measures of the last batch: an array (n,) or (n, n_out)."""
        Y = np.asarray(Y, dtype=float)
        told = sum(len(y) for y in self.Y)
        n = min(self.settings.batch, self.size - told)
        if len(Y) != n:
            raise ValueError(f"expected {n} rows, got {len(Y)}")
        self.Y.append(Y.reshape(n, -1))

    def analyze(self) -> list[Indices]:
        """Indices of every measure (call when :attr:`done`)."""
        from SALib.analyze import sobol as sobol_analyze
        if not self.done:
            raise RuntimeError("analyze() needs every evaluation told")
        Y = np.vstack(self.Y)
        out = []
        for j in range(Y.shape[1]):
            y = Y[:, j]
            bad = int(np.sum(~np.isfinite(y)))
            if bad:
                nan = np.full(len(self.names), np.nan)
                out.append(Indices(nan, nan, nan, nan, bad))
                continue
            r = sobol_analyze.analyze(self.problem, y, calc_second_order=False,
                                      print_to_console=False,
                                      # SALib seeds its bootstrap only for a truthy seed
                                      # (0 draws from numpy's global state): never pass 0.
                                      seed=self.seed + 1)
            out.append(Indices(np.asarray(r["S1"]), np.asarray(r["S1_conf"]),
                               np.asarray(r["ST"]), np.asarray(r["ST_conf"])))
        return out
