"""The half-car layer: the one place the optimizer knows this project's own FMU.

The optimizer drives any FMU; a config whose ``fmu.path`` is empty means "the project's
HalfCarSeat FMU", which lives at ``build/HalfCarSeat.fmu`` and is built from ``fmu_src``
when it is missing. The paper's study itself is the embedded ``paper.toml``.
"""
from __future__ import annotations

from pathlib import Path

from .config import CampaignConfig, ConfigError
from .config import paper as paper_config
from .objective import Objective

#: Where the default FMU is looked for (and built), relative to the working directory.
DEFAULT_FMU = Path("build") / "HalfCarSeat.fmu"


def resolve_fmu(cfg: CampaignConfig) -> Path:
    """The FMU file ``cfg`` names, as an absolute path; the default FMU is built if missing."""
    if cfg.fmu.path:
        path = Path(cfg.fmu.path)
        if not path.exists():
            raise ConfigError(f"fmu.path = {cfg.fmu.path!r} does not exist")
        return path.resolve()
    if DEFAULT_FMU.exists():
        return DEFAULT_FMU.resolve()
    from fmu_src.build import build
    return Path(build(DEFAULT_FMU.parent)).resolve()


def paper_objective() -> Objective:
    """Paper eq. 12 with the squared-penalty approach, as ``paper.toml`` declares it."""
    return paper_config().objective
