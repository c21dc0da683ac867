"""The problem a study solves: designs in, the values its algorithm needs out.

A design is simulated once per scenario (or once, without scenarios); :class:`Problem`
lays a batch of designs out as design x scenario simulations, and scores each design from
its simulations: its metrics (keyed ``scenario.measure`` with scenarios, ``measure``
without), the single objective F of eq. 12, the per-term objectives and the constraint
values (combined across scenarios by each term's rule), and the vector of every measure
(for sensitivity and sweeps). Nothing here knows about FMUs or about any algorithm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Sequence

import numpy as np

from .objective import Measure, MetricKey, Objective, metric_name, scenario_key
from .plant import Evaluation
from .scenarios import Scenario
from .trial import Trial, TrialState


@dataclass(frozen=True)
class Problem:
    """A study's objective and measures over its scenarios (none: one simulation per design)."""
    objective: Objective
    measures: tuple[Measure, ...]
    scenarios: tuple[Scenario, ...] = ()

    @property
    def simulations_per_design(self) -> int:
        return max(1, len(self.scenarios))

    def tasks(self, X: Sequence[Sequence[float]]) -> tuple[list[list[float]], list[int]]:
        """Designs and condition indices, scenario-major: every design in scenario 0, then
        in scenario 1, ... (the plant's condition ``i`` is scenario ``i``). A worker's chunk
        then stays in few scenarios, so the FMU's per-road tables are reused."""
        n = self.simulations_per_design
        designs = [list(map(float, x)) for _ in range(n) for x in X]
        return designs, [s for s in range(n) for _ in X]

    def score(self, X: Sequence[Sequence[float]], evaluations: list[Evaluation]) -> list[Trial]:
        """Score each design of ``X`` from its simulations (in :meth:`tasks` order)."""
        n, m = self.simulations_per_design, len(X)
        if len(evaluations) != n * m:
            raise ValueError(f"{len(evaluations)} evaluations for {m} designs x {n}")
        return [self._one(evaluations[i::m]) for i in range(m)]

    def _one(self, evs: list[Evaluation]) -> Trial:
        if not self.scenarios:
            [ev] = evs
            metrics, status, reason = dict(ev.metrics), ev.status, ev.reason
            refusal = ev.refusal
        else:
            metrics, status, reason, refusal = {}, "ok", "", None
            for s, ev in zip(self.scenarios, evs):
                metrics.update((scenario_key(s.name, k), v) for k, v in ev.metrics.items())
                if not ev.ok and status == "ok":
                    status, reason = ev.status, f"{s.name}: {ev.reason}"
                    refusal = ev.refusal and replace(ev.refusal, scenario=s.name)
        trial = self.rescore(evs[0].design, metrics, status, reason,
                             tuple(tuple(ev.warnings) for ev in evs))
        return trial if refusal is None else replace(trial, refusal=refusal)

    def rescore(self, design: dict[str, float], metrics: dict[str, float], status: str,
                reason: str, warnings: tuple[tuple[str, ...], ...] = (),
                residuals: tuple[float, ...] = ()) -> Trial:
        """A design scored from its (flat) metrics, e.g. as a run folder recorded them
        (``residuals``: read by a problem that scores by them)."""
        state = TrialState(status)
        o = self.objective
        terms = o.term_values(metrics, self.scenarios)
        values = [c.value(metrics, self.scenarios) for c in o.constraints]
        gs = tuple(c.g(v) for c, v in zip(o.constraints, values))
        violations = o.violated(values, bool(self.scenarios)) if o.constraints else None
        if state is not TrialState.OK:
            return Trial(design, metrics, state, reason, math.inf, (math.inf,) * len(terms),
                         (math.inf,) * len(gs), violations, warnings=warnings)
        objectives = tuple(t.weight * v for t, v in zip(self.objective.terms, terms))
        return Trial(design, metrics, state, reason, self.objective.of(terms, gs), objectives,
                     gs, violations, warnings=warnings)

    # -- measures as columns (sensitivity, sweeps, tables) ---------------------------------

    @cached_property
    def metric_keys(self) -> tuple[MetricKey, ...]:
        """Every metric a scored design has: each measure, in each scenario."""
        names = [m.name for m in self.measures]
        if not self.scenarios:
            return tuple(names)
        return tuple(scenario_key(s.name, n) for s in self.scenarios for n in names)

    @cached_property
    def _keys_by_name(self) -> dict[str, MetricKey]:
        return {metric_name(k): k for k in self.metric_keys}

    def metric_key(self, name: str) -> MetricKey:
        """The key of the metric a file names ``name`` (an unknown name is its own key)."""
        return self._keys_by_name.get(name, name)

    @property
    def combined_labels(self) -> tuple[str, ...]:
        """The terms' and constraints' values across scenarios (``measure[rule]``); none
        without scenarios (the metric is the value)."""
        if not self.scenarios:
            return ()
        items = list(self.objective.terms) + list(self.objective.constraints)
        return tuple(dict.fromkeys(x.label for x in items))

    @property
    def columns(self) -> tuple[MetricKey, ...]:
        """What :meth:`vector` holds: every metric, the combined values, then ``F``."""
        return self.metric_keys + self.combined_labels + ("F",)

    @property
    def headline(self) -> tuple[str, ...]:
        """The columns a plot shows: the terms' and constraints' values, then ``F``."""
        if self.scenarios:
            return self.combined_labels + ("F",)
        items = list(self.objective.terms) + list(self.objective.constraints)
        return tuple(dict.fromkeys(x.measure.name for x in items)) + ("F",)

    def holds(self, metrics: dict[str, float]) -> bool:
        """Whether every constraint holds (``g <= 0``) for one design's metrics."""
        return all(g <= 0.0 for g in self.objective.constraint_values(metrics, self.scenarios))

    def violations(self, metrics: dict[str, float]) -> list[dict]:
        """The constraints one design's metrics violate, with the value and by how much
        (:meth:`Objective.violations`)."""
        return self.objective.violations(metrics, self.scenarios)

    def combined(self, metrics: dict[str, float]) -> dict[str, float]:
        """Each combined label's value for one design's metrics."""
        items = list(self.objective.terms) + list(self.objective.constraints)
        return {x.label: x.value(metrics, self.scenarios) for x in items} if self.scenarios else {}

    def vector(self, metrics: dict[str, float], objective: float) -> np.ndarray:
        """The :attr:`columns` of one design (NaN for a metric it lacks)."""
        combined = self.combined(metrics)
        values = [metrics.get(k, math.nan) for k in self.metric_keys]
        values += [combined[k] for k in self.combined_labels]
        return np.array([float(v) for v in values] + [float(objective)], dtype=float)
