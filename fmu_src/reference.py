"""The model's reference numbers (``reference.toml``): one place, read by tests and the validator."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

PATH = Path(__file__).with_name("reference.toml")


@dataclass(frozen=True)
class Reference:
    """Designs, the numbers a correct implementation gives for them, and the tolerance."""
    tolerance: float
    designs: dict[str, dict[str, float]]
    printed: dict[str, dict[str, str]]   # design -> measure -> value as printed

    def numbers(self, design: str) -> dict[str, float]:
        """The numbers of ``design`` as floats."""
        return {k: float(v) for k, v in self.printed[design].items()}

    def digits(self, design: str, name: str) -> int:
        """Decimal places of a printed number."""
        return len(self.printed[design][name].partition(".")[2])


def load(path: Path = PATH) -> Reference:
    """Read ``reference.toml``."""
    data = tomllib.loads(path.read_text())
    return Reference(tolerance=float(data["tolerance"]),
                     designs={k: {n: float(x) for n, x in v.items()} for k, v in data["designs"].items()},
                     printed={k: dict(v) for k, v in data["numbers"].items()})
