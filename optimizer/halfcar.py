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


def check_ride_measures(cfg: CampaignConfig) -> None:
    """:class:`ConfigError` if a setting of ``cfg`` (``[fmu.parameters]``, or a scenario's
    parameters over them) has ``ride_measures = 0`` and a measure of the config reads one of the
    outputs that the FMU then does not compute (they read 0, not a value to optimize)."""
    from fmu_src.model import RIDE_MEASURE_NAMES
    skipped = set(RIDE_MEASURE_NAMES)
    read = [m.name for m in cfg.measures if m.output in skipped or m.running_output in skipped]
    if not read:
        return
    settings = [(f"scenarios.{sc.name}.parameters" if "ride_measures" in sc.parameters
                 else "fmu.parameters", {**cfg.fmu.parameters, **sc.parameters})
                for sc in cfg.scenarios] or [("fmu.parameters", cfg.fmu.parameters)]
    for where, params in settings:
        value = params.get("ride_measures", 1)
        if not isinstance(value, str) and value == 0:
            raise ConfigError(f"{where}.ride_measures = 0 leaves {', '.join(read)} uncomputed "
                              f"(the FMU reads 0 there): set ride_measures = 1 or drop them")
