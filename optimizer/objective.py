"""Ride-comfort objective: weighted reductions of output signals plus squared penalties.

    F = sum(weight * measure) + penalty * sum(max(0, g)^2)

with ``g = measure - limit`` for an upper limit (``max = L``, or ``limit = L``) and
``g = limit - measure`` for a lower one (``min = L``): ``g <= 0`` where the constraint holds

(the paper's eq. 12 is one such objective, declared in ``paper.toml``). A *measure* is an
output signal and a reduction over the simulated time, keyed ``{output}_{reduction}`` in
the results (``a_p_absmax``). Whether the FMU computes it itself is *declared*
(``running_output``, the FMU output that holds the running reduction at the end of the
simulation), never guessed from output names: an output called ``x_max`` may be anything.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from .scenarios import Combine, Scenario

REDUCTIONS = ("max", "min", "absmax", "rms", "final")  # final: the value at the end of the run


@dataclass(frozen=True)
class Measure:
    """An output signal reduced over time: ``max``, ``min``, ``absmax``, ``rms`` or ``final``
    (its value at the end of the run: an FMU's own running measure is ``final`` of itself).

    ``running_output``: the FMU output that already holds this reduction of ``output`` at the
    end of the simulation (read after one ``doStep`` over the horizon); empty: the plant
    samples ``output`` every output interval and reduces it itself.
    """
    output: str
    reduction: str
    running_output: str = ""

    def __post_init__(self):
        if self.reduction not in REDUCTIONS:
            raise ValueError(f"reduction = {self.reduction!r} for output {self.output!r} must be "
                             f"one of {', '.join(REDUCTIONS)}")

    @property
    def name(self) -> str:
        return f"{self.output}_{self.reduction}"


#: A metric's key in a design's metrics: the measure's name, or ``(scenario, measure name)``
#: in a study with scenarios (:func:`metric_name` gives its name in files and tables).
MetricKey = str | tuple[str, str]


def scenario_key(scenario: str, measure: str) -> tuple[str, str]:
    """The metric key of ``measure`` in ``scenario``."""
    return (scenario, measure)


def metric_name(key: MetricKey) -> str:
    """A metric key as files and tables name it: ``C20.a_p_w_rms`` in scenario ``C20``."""
    return key if isinstance(key, str) else f"{key[0]}.{key[1]}"


def named_metrics(metrics: dict) -> dict[str, float]:
    """``metrics`` keyed by :func:`metric_name` (for a file)."""
    return {metric_name(k): v for k, v in metrics.items()}


class _Combined:
    """A measure that scenarios combine by a rule: a term's or a constraint's value."""
    measure: Measure
    combine: Combine

    def value(self, metrics: dict[str, float], scenarios: Sequence[Scenario] = ()) -> float:
        """The measure's value (combined over ``scenarios`` if there are any; NaN if absent)."""
        if not scenarios:
            return metrics.get(self.measure.name, math.nan)
        name = self.measure.name
        return self.combine.apply({s.name: metrics.get(scenario_key(s.name, name), math.nan)
                                   for s in scenarios}, list(scenarios))

    @property
    def label(self) -> str:
        """The value's name in tables: the measure, with its rule when scenarios combine."""
        return f"{self.measure.name}[{self.combine.rule}]"


@dataclass(frozen=True)
class Term(_Combined):
    """``weight * measure`` in the objective; across scenarios combined by ``combine``."""
    measure: Measure
    weight: float
    combine: Combine = field(default_factory=Combine)


#: A constraint's sense: ``max``, the measure at most its limit; ``min``, at least.
SENSES = ("max", "min")


@dataclass(frozen=True)
class Constraint(_Combined):
    """``measure <= limit`` (``sense = "max"``) or ``measure >= limit`` (``"min"``), as
    ``g <= 0`` (:meth:`g`), enforced by the squared penalty ``penalty * max(0, g)^2``;
    across scenarios combined by ``combine``."""
    measure: Measure
    limit: float
    combine: Combine = field(default_factory=Combine)
    sense: str = "max"

    def __post_init__(self):
        if self.sense not in SENSES:
            raise ValueError(f"sense = {self.sense!r} must be one of {', '.join(SENSES)}")

    def g(self, value: float) -> float:
        """``value - limit`` for an upper limit, ``limit - value`` for a lower one."""
        return value - self.limit if self.sense == "max" else self.limit - value

    @property
    def relation(self) -> str:
        return "<=" if self.sense == "max" else ">="

    def text(self, scenarios: bool) -> str:
        """The constraint as the outputs write it: ``DLC_r[max] <= 0.35``."""
        name = self.label if scenarios else self.measure.name
        return f"{name} {self.relation} {self.limit:g}"


@dataclass(frozen=True)
class Objective:
    """Weighted terms plus squared-penalty constraints (paper eq. 12 by default)."""
    terms: tuple[Term, ...]
    constraints: tuple[Constraint, ...]
    penalty: float = 1.0

    @property
    def measures(self) -> tuple[Measure, ...]:
        """Every measure the objective reads, each once, in order of first use."""
        seen: dict[str, Measure] = {}
        for m in [t.measure for t in self.terms] + [c.measure for c in self.constraints]:
            seen.setdefault(m.name, m)
        return tuple(seen.values())

    def term_values(self, metrics: dict[str, float],
                    scenarios: Sequence[Scenario] = ()) -> tuple[float, ...]:
        """Each term's measure, unweighted (combined over ``scenarios``)."""
        return tuple(t.value(metrics, scenarios) for t in self.terms)

    def constraint_values(self, metrics: dict[str, float],
                          scenarios: Sequence[Scenario] = ()) -> tuple[float, ...]:
        """``g_i`` for each constraint (negative = satisfied; combined over ``scenarios``)."""
        return tuple(c.g(c.value(metrics, scenarios)) for c in self.constraints)

    def violations(self, metrics: dict[str, float],
                   scenarios: Sequence[Scenario] = ()) -> list[dict]:
        """Each constraint that does not hold for ``metrics`` (a non-finite value does not):
        ``{measure, relation, limit, value, by}`` (``by`` = g > 0, inf if not finite)."""
        return self.violated([c.value(metrics, scenarios) for c in self.constraints],
                             bool(scenarios))

    def violated(self, values: Sequence[float], scenarios: bool) -> list[dict]:
        """:meth:`violations` from each constraint's (combined) value."""
        out = []
        for c, v in zip(self.constraints, values):
            g = c.g(v)
            if not g <= 0.0:
                out.append({"measure": c.label if scenarios else c.measure.name,
                            "relation": c.relation, "limit": c.limit, "value": v,
                            "by": g if math.isfinite(g) else math.inf})
        return out

    def __call__(self, metrics: dict[str, float], scenarios: Sequence[Scenario] = ()) -> float:
        """F for one design's metrics (per scenario if there are ``scenarios``); ``inf`` if
        any value it needs is not finite."""
        return self.of(self.term_values(metrics, scenarios),
                       self.constraint_values(metrics, scenarios))

    def of(self, terms: Sequence[float], gs: Sequence[float]) -> float:
        """F from the terms' values and the constraints' ``g`` (as :meth:`term_values` and
        :meth:`constraint_values` give them); ``inf`` if any is not finite."""
        if not all(math.isfinite(v) for v in tuple(terms) + tuple(gs)):
            return math.inf
        f = sum(t.weight * x for t, x in zip(self.terms, terms))
        f += self.penalty * sum(max(0.0, g) ** 2 for g in gs)
        return f
