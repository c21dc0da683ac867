"""Ride-comfort objective: weighted reductions of output signals plus squared penalties.

The default is paper eq. 12 (MODEL.md):

    F = 0.5 max|x_p''| + 0.5 max|x_v''| + sum max(0, g_i)^2
    g1 = max x_p'' - 4.5,  g2 = max|x_wf - u_f| - 0.06,  g3 = max|x_wr - u_r| - 0.06

A *measure* is an output signal and a reduction over the simulated time; its name is
``{output}_{reduction}`` (``a_p_absmax``), which is also how an FMU with running-peak
outputs (ours) names it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

REDUCTIONS = ("max", "min", "absmax", "rms")


@dataclass(frozen=True)
class Measure:
    """An output signal reduced over time: ``max``, ``min``, ``absmax`` or ``rms``."""
    output: str
    reduction: str

    def __post_init__(self):
        if self.reduction not in REDUCTIONS:
            raise ValueError(f"reduction = {self.reduction!r} for output {self.output!r} must be "
                             f"one of {', '.join(REDUCTIONS)}")

    @property
    def name(self) -> str:
        return f"{self.output}_{self.reduction}"


@dataclass(frozen=True)
class Term:
    """``weight * measure`` in the objective."""
    measure: Measure
    weight: float


@dataclass(frozen=True)
class Constraint:
    """``g = measure - limit <= 0``, enforced by the squared penalty ``penalty * max(0, g)^2``."""
    measure: Measure
    limit: float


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

    def constraint_values(self, metrics: dict[str, float]) -> tuple[float, ...]:
        """``g_i`` for each constraint (negative = satisfied)."""
        return tuple(metrics[c.measure.name] - c.limit for c in self.constraints)

    def __call__(self, metrics: dict[str, float]) -> float:
        """F for one evaluation's metrics; ``inf`` if any value it needs is not finite."""
        values = [metrics.get(m.name, math.nan) for m in self.measures]
        if not all(math.isfinite(v) for v in values):
            return math.inf
        f = sum(t.weight * metrics[t.measure.name] for t in self.terms)
        f += self.penalty * sum(max(0.0, g) ** 2 for g in self.constraint_values(metrics))
        return f


def paper_objective() -> Objective:
    """Paper eq. 12 with the squared-penalty approach."""
    return Objective(
        terms=(Term(Measure("a_p", "absmax"), 0.5), Term(Measure("a_v", "absmax"), 0.5)),
        constraints=(Constraint(Measure("a_p", "max"), 4.5),
                     Constraint(Measure("tire_defl_f", "absmax"), 0.06),
                     Constraint(Measure("tire_defl_r", "absmax"), 0.06)),
        penalty=1.0,
    )
