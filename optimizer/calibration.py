"""What a calibration compares and concludes: weighted residuals of simulated against
measured signals, and the statistics of the least-squares estimate.

:class:`CalibrationProblem` scores a design from its simulations (one per experiment, the
outputs read at the record's own times): its residuals ``(simulated - measured) / sigma``
for every experiment and signal, in that order, their sum of squares per signal and
experiment (``bump.a_p_ssr``) and in all (the objective). :func:`fit` gives the
estimate's covariance ``s^2 (J^T J)^-1`` with ``s^2 = SSR / (m - n)`` from the Jacobian at
the estimate, its intervals, the correlation matrix and a verdict per parameter;
:func:`agreement` the NRMSE and R^2 of each signal in each experiment. Nothing here knows
about FMUs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np

from .measured import Signal
from .objective import MetricKey, scenario_key
from .plant import Evaluation
from .problem import Problem
from .trial import Trial, TrialState

#: A parameter whose correlation with another exceeds this is not identifiable apart.
MAX_CORRELATION = 0.95
CONFIDENCE = 0.95


@dataclass(frozen=True, eq=False)
class Experiment:
    """One experiment's record: the measured times and, per signal of the calibration,
    its measured values (``None`` where the record has no such column, if allowed)."""
    name: str
    times: np.ndarray
    measured: tuple[np.ndarray | None, ...]
    #: The sha256 of the record's file (a resume refuses a changed one).
    sha256: str = ""


def ssr_name(output: str) -> str:
    """The metric of one signal's weighted sum of squares (``a_p_ssr``)."""
    return f"{output}_ssr"


@dataclass(frozen=True, eq=False)
class CalibrationProblem(Problem):
    """Scores designs by their weighted residuals; one scenario per experiment (the
    scenarios and ``experiments`` in one order)."""
    signals: tuple[Signal, ...] = ()
    experiments: tuple[Experiment, ...] = ()

    @cached_property
    def blocks(self) -> tuple[tuple[int, int, slice], ...]:
        """``(experiment, signal, slice of the residual vector)`` of every measured signal."""
        out, at = [], 0
        for e, ex in enumerate(self.experiments):
            for j, values in enumerate(ex.measured):
                if values is not None:
                    out.append((e, j, slice(at, at + len(values))))
                    at += len(values)
        return tuple(out)

    @property
    def size(self) -> int:
        """m: the residuals of one design."""
        return self.blocks[-1][2].stop if self.blocks else 0

    @cached_property
    def metric_keys(self) -> tuple[MetricKey, ...]:
        return tuple(scenario_key(self.experiments[e].name, ssr_name(self.signals[j].output))
                     for e, j, _ in self.blocks)

    @property
    def columns(self) -> tuple[MetricKey, ...]:
        return self.metric_keys + ("F",)

    @property
    def headline(self) -> tuple[str, ...]:
        return ("F",)

    def score(self, X: Sequence[Sequence[float]], evaluations: list[Evaluation]) -> list[Trial]:
        n, m = self.simulations_per_design, len(X)
        if len(evaluations) != n * m:
            raise ValueError(f"{len(evaluations)} evaluations for {m} designs x {n}")
        return [self._scored(evaluations[i::m]) for i in range(m)]

    def _scored(self, evs: list[Evaluation]) -> Trial:
        design = evs[0].design
        warnings = tuple(tuple(ev.warnings) for ev in evs)
        for ex, ev in zip(self.experiments, evs):
            if not ev.ok:
                return self.rescore(design, {}, ev.status, f"{ex.name}: {ev.reason}", warnings)
        r = np.empty(self.size)
        for e, j, where in self.blocks:
            sim = evs[e].series[:, j]
            r[where] = (sim - self.experiments[e].measured[j]) / self.signals[j].sigma
        return self.rescore(design, {}, "ok", "", warnings, tuple(map(float, r)))

    def rescore(self, design: dict[str, float], metrics: dict[str, float], status: str,
                reason: str, warnings: tuple[tuple[str, ...], ...] = (),
                residuals: tuple[float, ...] = ()) -> Trial:
        """A design scored from its residuals (its metrics follow from them)."""
        state = TrialState(status)
        if state is not TrialState.OK:
            return Trial(design, {}, state, reason, math.inf, warnings=warnings)
        if len(residuals) != self.size:
            raise ValueError(f"{len(residuals)} residuals for the calibration's {self.size}")
        r = np.asarray(residuals, float)
        metrics = {k: float(np.dot(r[w], r[w])) for k, (_, _, w) in zip(self.metric_keys,
                                                                         self.blocks)}
        return Trial(design, metrics, state, reason, float(np.dot(r, r)), warnings=warnings,
                     residuals=tuple(residuals))

    def simulated(self, trial: Trial) -> list[list[np.ndarray | None]]:
        """Per experiment and signal, the simulated values at the measured times (from
        the trial's residuals: ``measured + sigma r``); ``None`` where nothing was measured."""
        out = [[None] * len(self.signals) for _ in self.experiments]
        r = np.asarray(trial.residuals, float)
        for e, j, w in self.blocks:
            out[e][j] = self.experiments[e].measured[j] + self.signals[j].sigma * r[w]
        return out


@dataclass(frozen=True)
class Fit:
    """The estimate's statistics. Per parameter: the estimate, its standard error and
    ``confidence`` interval (Student's t with ``dof`` degrees of freedom), its verdict and
    why; the covariance and correlation matrices; ``s2`` = SSR / (m - n)."""
    names: tuple[str, ...]
    estimate: tuple[float, ...]
    stderr: tuple[float, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]
    correlation: tuple[tuple[float, ...], ...]
    identified: tuple[bool, ...]
    why: tuple[str, ...]
    ssr: float
    s2: float
    dof: int
    confidence: float = CONFIDENCE

    def verdict(self, i: int) -> str:
        return ("identified" if self.identified[i]
                else f"not identifiable from these data ({self.why[i]})")

    def to_dict(self) -> dict:
        return {"parameters": {n: {"estimate": self.estimate[i], "stderr": self.stderr[i],
                                   "low": self.low[i], "high": self.high[i],
                                   "verdict": self.verdict(i)}
                               for i, n in enumerate(self.names)},
                "confidence": self.confidence, "ssr": self.ssr, "s2": self.s2,
                "dof": self.dof, "covariance": [list(r) for r in self.covariance],
                "correlation": [list(r) for r in self.correlation]}


def fit(names: Sequence[str], x: np.ndarray, J: np.ndarray, r: np.ndarray, lower: np.ndarray,
        upper: np.ndarray, confidence: float = CONFIDENCE,
        max_correlation: float = MAX_CORRELATION) -> Fit:
    """The statistics of estimate ``x`` from the weighted residuals ``r`` and their Jacobian
    ``J`` (m x n, per unit of each parameter) at ``x``. A parameter is identified when its
    interval lies inside ``[lower, upper]`` and it correlates at most ``max_correlation``
    with every other; a singular ``J^T J`` leaves the directions it lacks infinitely
    uncertain."""
    from scipy.stats import t as student
    m, n = J.shape
    dof = m - n
    ssr = float(np.dot(r, r))
    s2 = ssr / dof if dof > 0 else math.inf
    # The pseudo-inverse through the SVD of J: directions J does not see have infinite
    # variance instead of a numerically arbitrary one.
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    keep = sv > (sv[0] * max(m, n) * np.finfo(float).eps if sv.size else 0.0)
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    cov = s2 * inv
    lost = vt[~keep]
    var = np.diag(cov).copy()
    if lost.size:
        var[np.any(np.abs(lost) > 1e-12, axis=0)] = math.inf
    se = np.sqrt(np.maximum(var, 0.0))
    q = float(student.ppf(0.5 + confidence / 2, dof)) if dof > 0 else math.inf
    low, high = x - q * se, x + q * se
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr[~np.isfinite(corr)] = math.nan
    np.fill_diagonal(corr, 1.0)
    identified, why = [], []
    for i in range(n):
        reasons = []
        if not (low[i] >= lower[i] and high[i] <= upper[i]):
            reasons.append(f"its {confidence * 100:g} % interval leaves the bounds")
        others = [(abs(corr[i, k]), names[k]) for k in range(n) if k != i
                  and math.isfinite(corr[i, k])]
        worst = max(others, default=(0.0, ""))
        if worst[0] > max_correlation:
            reasons.append(f"correlation {worst[0]:.3f} with {worst[1]}")
        identified.append(not reasons)
        why.append("; ".join(reasons))
    as_rows = lambda a: tuple(tuple(float(v) for v in row) for row in a)  # noqa: E731
    return Fit(tuple(names), tuple(map(float, x)), tuple(map(float, se)), tuple(map(float, low)),
               tuple(map(float, high)), as_rows(cov), as_rows(corr), tuple(identified),
               tuple(why), ssr, s2, dof, confidence)


@dataclass(frozen=True)
class Agreement:
    """One signal in one experiment: NRMSE (the r.m.s. error over the measured range,
    max - min) and R^2 (1 - SS_res / SS_tot about the measured mean)."""
    experiment: str
    output: str
    nrmse: float
    r2: float
    samples: int


def agreement(experiment: str, output: str, measured: np.ndarray,
              simulated: np.ndarray) -> Agreement:
    e = simulated - measured
    span = float(np.max(measured) - np.min(measured))
    rmse = float(np.sqrt(np.mean(e ** 2)))
    tot = float(np.sum((measured - np.mean(measured)) ** 2))
    return Agreement(experiment, output, rmse / span if span > 0 else math.inf,
                     1.0 - float(np.sum(e ** 2)) / tot if tot > 0 else math.nan, len(measured))


__all__ = ["Agreement", "CalibrationProblem", "Experiment", "Fit", "agreement", "fit",
           "ssr_name"]
