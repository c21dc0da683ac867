"""Scenarios of a robust study: every design is evaluated in each, the measures combined.

A scenario is a name, a weight, FMU parameter values (road, speed, passenger mass, ...)
and a stop time. Each objective term and constraint says how its measure combines across
scenarios: the weighted ``mean``, the ``max``, or the value in one named scenario. A
failed evaluation in any scenario the rule reads makes the combined value ``inf`` (a
design that crashes on one road is not a robust design). Nothing here knows about FMUs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

RULES = ("mean", "max")


@dataclass(frozen=True)
class Scenario:
    """One operating condition: FMU parameter values and a stop time, with a weight."""
    name: str
    weight: float = 1.0
    parameters: Mapping[str, float | int | str] = field(default_factory=dict)
    stop_time: float | None = None  # None: the study's stop time
    #: A measured record of this condition (a calibration's experiment): a CSV path.
    data: str = ""

    def __post_init__(self):
        check_name(self.name)
        if not (math.isfinite(self.weight) and self.weight > 0):
            raise ValueError(f"scenarios.{self.name}.weight = {self.weight!r} must be > 0")
        if self.stop_time is not None and not (math.isfinite(self.stop_time) and self.stop_time > 0):
            raise ValueError(f"scenarios.{self.name}.stop_time = {self.stop_time!r} must be > 0")


def check_name(name: str) -> None:
    """Refuse a scenario name that is not letters, digits, ``_`` or ``-`` (it names files'
    columns: ``C20.a_p_w_rms``)."""
    if not name or not name.replace("_", "").replace("-", "").isalnum():
        raise ValueError(f"scenarios: name {name!r} must be letters, digits, '_' or '-'")


@dataclass(frozen=True)
class Combine:
    """How one measure combines across scenarios: ``mean`` (weighted), ``max``, or a scenario name."""
    rule: str = "mean"

    def check(self, scenarios: list[Scenario], where: str) -> None:
        """Refuse a rule that names no scenario of the study (one line, naming ``where``)."""
        names = [s.name for s in scenarios]
        if self.rule not in RULES and self.rule not in names:
            raise ValueError(f"{where}.combine = {self.rule!r} must be one of "
                             f"{', '.join(RULES + tuple(names))}")

    def apply(self, values: Mapping[str, float], scenarios: list[Scenario]) -> float:
        """The combined value of one measure given its value in each scenario (by name)."""
        if self.rule not in RULES:
            return _finite_or_inf(values[self.rule])
        xs = [_finite_or_inf(values[s.name]) for s in scenarios]
        if any(math.isinf(x) for x in xs):
            return math.inf
        if self.rule == "max":
            return max(xs)
        total = sum(s.weight for s in scenarios)
        return math.fsum(s.weight * x for s, x in zip(scenarios, xs)) / total


def _finite_or_inf(x: float) -> float:
    return float(x) if math.isfinite(x) else math.inf


def check_unique(scenarios: list[Scenario]) -> None:
    """Refuse two scenarios with one name."""
    seen = set()
    for s in scenarios:
        if s.name in seen:
            raise ValueError(f"scenarios: the name {s.name!r} is used twice")
        seen.add(s.name)
