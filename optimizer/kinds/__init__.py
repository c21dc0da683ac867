"""The study kinds, one class each (:class:`~optimizer.kinds.base.StudyKind`), registered
here: a new kind is its module and one line in :data:`KINDS`.

The config reads ``[study] kind`` and the kind's own table (``[pareto]``) through its
class; the loop, the run store, the outputs and the command line call its methods and
never ask which kind it is.
"""
from __future__ import annotations

from ..errors import ConfigError
from .base import INFEASIBLE_LABEL, Damaged, StudyKind, replay
from .calibrate import CalibrateStudy
from .pareto import ParetoStudy
from .pso import PsoStudy
from .sensitivity import SensitivityStudy
from .sweep import SweepStudy

#: Every kind by its ``[study] kind`` name; the first is the default (a config without
#: ``[study]``), whose settings table every config holds (the run folder's format 2).
KINDS: dict[str, type[StudyKind]] = {k.name: k for k in (
    PsoStudy, ParetoStudy, SensitivityStudy, SweepStudy, CalibrateStudy)}
DEFAULT = next(iter(KINDS))


def get(kind: str) -> type[StudyKind]:
    """The class of study ``kind`` (ConfigError, one line, for an unknown one)."""
    if kind not in KINDS:
        raise ConfigError(f"study.kind = {kind!r} must be one of {', '.join(KINDS)}")
    return KINDS[kind]


def scores_itself(study_table) -> bool:
    """Whether the ``[study]`` table (as TOML gives it) names a kind that needs no
    ``[objective]``."""
    kind = study_table.get("kind") if isinstance(study_table, dict) else None
    return isinstance(kind, str) and kind in KINDS and KINDS[kind].own_objective


def make(cfg, state: dict | None = None) -> StudyKind:
    """The study of ``cfg`` (a CampaignConfig: its kind, settings and seed), fresh or from a
    checkpoint's ``state`` (then :meth:`~StudyKind.restore` it with the committed records)."""
    return get(cfg.study.kind)(cfg.design_names, [d.lower for d in cfg.design],
                               [d.upper for d in cfg.design], cfg.settings, cfg.run.seed,
                               cfg.problem(), state)


__all__ = ["CalibrateStudy", "DEFAULT", "INFEASIBLE_LABEL", "KINDS", "Damaged", "ParetoStudy", "PsoStudy",
           "SensitivityStudy", "StudyKind", "SweepStudy", "get", "make", "replay"]
