"""What every study kind is: its settings, its algorithm behind ask/tell, its result and
its outputs, in one class (pymoo's ``Algorithm`` owns its result and its display).

A kind wraps an algorithm that asks and tells on its own (:mod:`optimizer.pso`,
:mod:`optimizer.pareto`, :mod:`optimizer.sensitivity`, :mod:`optimizer.sweep`):
``ask()`` gives the next batch of designs, ``tell(scored)`` takes them scored by the
:class:`~optimizer.problem.Problem` and returns the batch's history row, ``state()`` is the
JSON a checkpoint stores, and ``restore`` continues a run by replaying the study from its
seed with the committed records (:func:`replay`: every record checked against what the
study asks): a run folder is data, and no algorithm is ever unpickled from it. After the
run, ``conclude`` keeps the kind's result, which its tables, plots, report section and
summary lines show. The loop in :mod:`optimizer.campaign` knows nothing else about kinds.
"""
from __future__ import annotations

import dataclasses
import json
import math
from itertools import islice
from pathlib import Path
from typing import Any, ClassVar, Iterable, Sequence

import numpy as np

from .. import schema
from ..errors import ConfigError
from ..objective import metric_name
from ..problem import Problem
from ..trial import Trial, TrialState


class Damaged(ValueError):
    """The committed records are not what the study, replayed from its seed, asks and
    scores: a record was edited, forged, or belongs to another run."""


#: The label of a study's best design where it violates a constraint (instead of the
#: config's ``best_label``).
INFEASIBLE_LABEL = "best found (infeasible)"


class StudyKind:
    """One study kind. Class attributes say what the config and the files call it; an
    instance is one run's study, fresh from its seed or restored from a checkpoint's
    ``state`` (then :meth:`restore` it with the committed records)."""

    #: ``[study] kind`` and the name of the kind's settings table (``[pareto]``).
    name: ClassVar[str]
    #: The frozen dataclass of the kind's settings (constructor arguments, checked there).
    settings_type: ClassVar[type]
    #: What ``--swarm-size`` and ``--iterations`` set in the settings (flag: field).
    budget: ClassVar[dict[str, str]]
    #: Libraries the kind needs beyond the paper's study's (the ``studies`` extra).
    needs: ClassVar[tuple[str, ...]] = ()
    #: The batch's and its member's names in records and tables.
    step_name: ClassVar[str] = "batch"
    member_name: ClassVar[str] = "sample"
    history_columns: ClassVar[tuple[str, ...]]
    #: History values the progress bar shows.
    progress_keys: ClassVar[tuple[str, ...]] = ()
    #: Whether the kind scores designs without a config's ``[objective]`` (a calibration's
    #: residuals).
    own_objective: ClassVar[bool] = False

    def __init__(self, names: Sequence[str], lower, upper, settings, seed: int,
                 problem: Problem, state: dict | None = None):
        self.names = tuple(names)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.settings = settings
        self.seed = seed
        self.problem = problem
        self._stored = state

    # -- settings ----------------------------------------------------------------------------

    @classmethod
    def parse_settings(cls, d: Any, section: str):
        """The kind's settings table as TOML gives it, read by the keys of
        :attr:`settings_type` (:func:`schema.describe` beside the kind) in the order the
        table gives them, then checked by the settings themselves (one-line ConfigErrors)."""
        return schema.load(cls.settings_type, d, section, given_order=True)

    @classmethod
    def settings_dict(cls, settings) -> dict:
        """The settings as the config's plain data holds them (what :meth:`parse_settings`
        reads back)."""
        return schema.dump(settings)

    @classmethod
    def check(cls, settings, objective) -> None:
        """Refuse (ConfigError) settings that do not fit the config's objective."""

    @classmethod
    def with_budget(cls, settings, budget: dict[str, int]):
        """``settings`` with the ``--swarm-size`` / ``--iterations`` values ``budget``."""
        flags = ", ".join("--" + f.replace("_", "-") for f in cls.budget)
        for flag in budget:
            if flag not in cls.budget:
                raise ConfigError(f"--{flag.replace('_', '-')} does not apply to a {cls.name} "
                                  f"study (it takes {flags})")
        try:
            return dataclasses.replace(settings, **{cls.budget[k]: v for k, v in budget.items()})
        except ValueError as e:
            raise ConfigError(str(e)) from None

    @classmethod
    def problem(cls, cfg) -> Problem:
        """How the study scores designs: the config's objective and measures over its
        scenarios (``cfg``: a CampaignConfig)."""
        return Problem(cfg.objective, cfg.measures, cfg.scenarios)

    @classmethod
    def plant_spec(cls, cfg, spec):
        """The plant spec the workers get for ``cfg`` (``spec``: the config's own)."""
        return spec

    @classmethod
    def require(cls) -> None:
        """Raise ConfigError (one line) if a library the kind needs is not installed."""
        import importlib.util
        for module in cls.needs:
            if importlib.util.find_spec(module) is None:
                raise ConfigError(f"study.kind = {cls.name!r} needs {module}, which is not "
                                  f"installed: pip install 'halfcar-pso[studies]' (or "
                                  f"\".[studies]\" in a clone)")

    # -- the algorithm -----------------------------------------------------------------------

    @property
    def done(self) -> bool:
        raise NotImplementedError

    @property
    def step(self) -> int:
        """The batch :meth:`ask` gives (its number in records and history)."""
        raise NotImplementedError

    @property
    def total(self) -> int:
        raise NotImplementedError

    @property
    def batch_size(self) -> int:
        """The most designs one :meth:`ask` gives (more workers than that would idle)."""
        raise NotImplementedError

    def ask(self) -> np.ndarray:
        raise NotImplementedError

    def tell(self, scored: list[Trial], evaluations: int) -> dict:
        """Tell the batch's scores; returns its history row."""
        raise NotImplementedError

    def state(self) -> dict | None:
        """What a checkpoint holds: data only."""
        raise NotImplementedError

    def restore(self, records: Iterable[dict], history: Sequence[dict] | None = None) -> None:
        """Continue from the committed records: the study is replayed from its seed, each
        recorded batch checked against what it asks and told again (:func:`replay`), and
        the result checked against the state given at construction."""
        raise NotImplementedError

    def noted(self) -> list[list[float]]:
        """The designs the result names (the optimum, the front), re-simulated at the end."""
        return []

    def conclude(self, result, noted: list) -> None:
        """Keep the kind's result from the re-simulated ``noted`` designs (Trials);
        ``result``: the CampaignResult, whose ``best`` a single-optimum kind sets."""

    # -- the result and its outputs ----------------------------------------------------------

    def own(self, result, report, mine: str = "") -> list[tuple[str, Any]]:
        """This study's designs of note beside the baseline and the references: its optimum
        (labelled ``best_label``, or :data:`INFEASIBLE_LABEL` if it breaks a constraint),
        the label ending with ``mine``."""
        if result.best is None:
            return []
        # A design that breaks a constraint is no optimum, whatever the config calls one.
        label = report.best_label if result.best.feasible is not False else INFEASIBLE_LABEL
        return [(f"{label}{mine}", result.best)]

    #: The file stem of the kind's designs of note in the run folder's SSP parameter sets
    #: and system packages (``best.ssv``, ``best.ssp``).
    handover_stem: ClassVar[str] = "best"

    def handed_over(self, result, report) -> list[tuple[str, str, Any]]:
        """The designs of note as the run folder hands them to other tools (SSP files):
        ``(file stem, label, Trial)`` for each of :meth:`own`'s."""
        return [(self.handover_stem, label, t) for label, t in self.own(result, report)]

    def result_fields(self) -> dict:
        """The kind's keys in result.json (after the common ones)."""
        return {}

    def describe(self) -> str:
        """The algorithm and its budget, one line of the report."""
        raise NotImplementedError

    def write_tables(self, result, run_dir: Path) -> None:
        """The kind's own tables beside evaluations.csv and history.csv."""

    def record_histories(self, result, cfg, pool, run_dir: Path) -> None:
        """At the end of a run, before the report: time histories the kind's page shows
        beyond the figures', simulated on ``pool`` (a
        :class:`~optimizer.executor.WorkerPool`) and written to ``run_dir`` as data, so
        that ``python -m optimizer report`` redraws the page from the folder alone."""

    def load_histories(self, run_dir: Path) -> None:
        """Read what :meth:`record_histories` wrote, for the page (a damaged file:
        :class:`~optimizer.histories.HistoriesError`, one line)."""

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """The kind's own plots."""

    def plot_files(self, result) -> list[tuple[str, str]]:
        """The PNGs :meth:`plot` writes, as ``(file, title)``: report.md shows each."""
        return []

    def report_section(self, result, cfg, trials) -> list[str]:
        """The kind's section of report.md."""
        return []

    def summary_lines(self, result) -> list[str]:
        """Lines the command line prints after the designs' table."""
        return []

    # -- the page (report.html, :mod:`optimizer.html_report`) --------------------------------

    #: The heading of the kind's section of the page (``None``: it has none).
    page_heading: ClassVar[str | None] = None

    def page_title(self) -> str | None:
        return self.page_heading

    def page_section(self, page, result, cfg, trials) -> None:
        """The kind's section of report.html: headings, tables and plotly figures added to
        ``page`` (:class:`~optimizer.html_report.Page`); the common sections (the designs
        of note, the scenarios, the time histories) are the page's own."""

    def own_src(self) -> tuple:
        """Where in result.json this study's own design of note is (:meth:`own`)."""
        return ("best",)

    def noted_from(self, data: dict) -> list[dict]:
        """The designs of note as result.json holds them, in the order of :meth:`noted`
        (``python -m optimizer report`` rebuilds the result from them)."""
        return [data["best"]] if data.get("best") is not None else []

    def feasibility_lines(self, result) -> list[str]:
        """Lines after each compared design's feasibility (constraints only)."""
        return []


def finite_mean(f: np.ndarray) -> float:
    finite = f[np.isfinite(f)]
    return float(finite.mean()) if finite.size else math.inf


_STATUSES = tuple(s.value for s in TrialState)


def _number(x, where: str) -> float:
    """A recorded value: a JSON number, or "inf"/"-inf"/"nan" as :func:`atomic.jsonable`
    writes them."""
    if isinstance(x, bool) or not isinstance(x, (int, float, str)):
        raise Damaged(f"{where} = {x!r} is not a number")
    if isinstance(x, str) and x not in ("inf", "-inf", "nan"):
        raise Damaged(f"{where} = {x!r} is not a number")
    return float(x)


def _rescored(r, x: np.ndarray, names: Sequence[str], problem: Problem, where: str) -> Trial:
    """Record ``r`` as the study was told it, checked: the design the study asked (``x``),
    a known status, numeric metrics, and the objective those metrics give."""
    if not isinstance(r, dict) or not isinstance(r.get("design"), dict) \
            or not isinstance(r.get("metrics"), dict):
        raise Damaged(f"{where} is not an evaluation record")
    design = r["design"]
    if list(design) != list(names) or any(_number(design[n], f"{where}.design.{n}") != float(v)
                                          for n, v in zip(names, x)):
        raise Damaged(f"{where}: its design is not the one the study asks there")
    if r.get("status") not in _STATUSES or not isinstance(r.get("reason"), str):
        raise Damaged(f"{where}: status {r.get('status')!r} is not one of {', '.join(_STATUSES)}")
    metrics = {problem.metric_key(str(k)): _number(v, f"{where}.metrics.{k}")
               for k, v in r["metrics"].items()}
    missing = {metric_name(k) for k in set(problem.metric_keys) - set(metrics)}
    if r["status"] == "ok" and missing:
        raise Damaged(f"{where}: an ok evaluation without {sorted(missing)[0]!r}")
    extra = {}
    if "residuals" in r:  # a calibration's: what its solver was told
        if not isinstance(r["residuals"], list):
            raise Damaged(f"{where}.residuals is not a list of numbers")
        extra["residuals"] = tuple(_number(v, f"{where}.residuals") for v in r["residuals"])
    s = problem.rescore({n: float(v) for n, v in zip(names, x)}, metrics, r["status"],
                        r["reason"], **extra)
    recorded = _number(r.get("objective"), f"{where}.objective")
    if not (recorded == s.objective or (math.isnan(recorded) and math.isnan(s.objective))):
        raise Damaged(f"{where}: objective {recorded!r} is not what its metrics give "
                      f"({s.objective!r})")
    return s


def canonical(row: dict) -> str:
    from ..atomic import jsonable
    return json.dumps(jsonable(row), sort_keys=True)


def replay(study: StudyKind, records: Iterable[dict], problem: Problem, names: Sequence[str],
           history: Sequence[dict] | None = None) -> int:
    """Tell ``study`` (fresh from its seed) the committed ``records`` again, batch by batch,
    as the run told them; every record is checked against the batch the study asks, and
    each batch's history row against ``history``. Returns the records told. Raises
    :class:`Damaged` where they disagree."""
    it = iter(records)
    told = step = 0
    while True:
        first = next(it, None)
        if first is None:
            break
        if study.done:
            raise Damaged(f"record {told}: the study was complete before it")
        x = study.ask()
        at = study.step
        batch = [first, *islice(it, len(x) - 1)]
        if len(batch) < len(x):
            raise Damaged(f"the last batch has {len(batch)} of its {len(x)} records")
        scored = []
        for j, (r, xj) in enumerate(zip(batch, x)):
            where = f"record {told + j}"
            if not isinstance(r, dict) or (r.get("index"), r.get("iteration"),
                                           r.get("particle")) != (told + j, at, j):
                raise Damaged(f"{where} is not record {told + j} of batch {at}")
            scored.append(_rescored(r, xj, names, problem, where))
        row = study.tell(scored, told + len(x))
        if history is not None:
            if step >= len(history) or canonical(row) != canonical(history[step]):
                raise Damaged(f"history row {step} is not what its records give")
        told += len(x)
        step += 1
    if history is not None and step != len(history):
        raise Damaged(f"{len(history)} history rows for {step} batches of records")
    return told
