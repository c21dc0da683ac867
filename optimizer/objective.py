"""Ride-comfort objective: weighted reductions of output signals plus squared penalties.

    F = sum(weight * measure) + penalty * sum(max(0, measure - limit)^2)

(the paper's eq. 12 is one such objective, declared in ``paper.toml``). A *measure* is an
output signal and a reduction over the simulated time, keyed ``{output}_{reduction}`` in
the results (``a_p_absmax``). Whether the FMU computes it itself is *declared*
(``running_output``, the FMU output that holds the running reduction at the end of the
simulation), never guessed from output names: an output called ``x_max`` may be anything.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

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
