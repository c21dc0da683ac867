"""Campaign configuration: TOML in, checked dataclasses out.

Every problem is reported as a one-line :class:`ConfigError` naming the field and what
it allows. The paper's study is the embedded default (``paper.toml`` in this package).
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from . import kinds
from .objective import Constraint, Measure, Objective, Term
from .problem import Problem
from .scenarios import Combine, Scenario, check_unique

EXECUTORS = ("local", "dask", "serial")


class ConfigError(ValueError):
    """A campaign configuration value is missing, unknown or out of range."""


@dataclass(frozen=True)
class DesignVariable:
    """One design variable: an FMU parameter searched over ``[lower, upper]``."""
    name: str
    lower: float
    upper: float


@dataclass(frozen=True)
class FmuConfig:
    """Which FMU, how long to simulate, fixed parameters. ``path = ""``: the default FMU
    (resolved by :mod:`optimizer.halfcar`, the project's half-car FMU)."""
    path: str = ""
    stop_time: float = 3.0
    output_interval: float = 1e-3
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)
    #: Relative tolerance handed to a variable-step FMU; 0: its DefaultExperiment's.
    tolerance: float = 0.0


@dataclass(frozen=True)
class RunConfig:
    """Seed, parallelism and where results go."""
    seed: int = 0
    workers: int = 0
    out: str = "runs"
    executor: str = "local"
    scheduler: str = ""
    #: Seconds one evaluation may take before its worker is killed; 0: derived from the
    #: measured cost of the first evaluations (see :mod:`optimizer.executor`).
    time_limit: float = 0.0
    #: TLS with a Dask cluster (distributed's ``Security``): the CA's certificate, this
    #: client's certificate and its key (PEM files; empty key: in the certificate). Empty:
    #: dask's own configuration, if any. With no scheduler, the LocalCluster uses them.
    tls_ca_file: str = ""
    tls_cert: str = ""
    tls_key: str = ""


@dataclass(frozen=True)
class Signal:
    """One plotted output and its axis label."""
    output: str
    label: str


@dataclass(frozen=True)
class Figure:
    """One plot file of output signals over time, one panel per signal, one line per design,
    simulated in scenario ``scenario`` (``""``: the first, or the only condition)."""
    file: str
    title: str
    signals: tuple[Signal, ...]
    scenario: str = ""


@dataclass(frozen=True)
class ReportConfig:
    """What the report shows besides the objective: extra measures, signal plots, labels."""
    #: Recorded for every evaluation and reported, not part of F.
    measures: tuple[Measure, ...] = ()
    figures: tuple[Figure, ...] = ()
    baseline_label: str = "baseline"
    best_label: str = "optimized"
    #: Display names of reference designs (``[report.labels] NAME = "text"``).
    labels: dict[str, str] = field(default_factory=dict)

    def label(self, reference: str) -> str:
        """The display name of reference design ``reference``."""
        return self.labels.get(reference, reference)


def _default_sections() -> dict[str, Any]:
    return {kinds.DEFAULT: kinds.get(kinds.DEFAULT).settings_type()}


@dataclass(frozen=True)
class StudyConfig:
    """Which study runs (``[study] kind``; :data:`kinds.DEFAULT`, the paper's PSO, if not
    given) and the settings tables read, by kind: the study's own (its kind's table, e.g.
    ``[pareto]``) and the default kind's, which every config holds (format 2 of the run
    folder writes it for any kind; a study of another kind ignores it)."""
    kind: str = kinds.DEFAULT
    sections: dict[str, Any] = field(default_factory=_default_sections)

    @property
    def settings(self):
        """The settings of the study's kind."""
        return self.sections[self.kind]


@dataclass(frozen=True)
class CampaignConfig:
    """A whole study: plant, design space, objective, scenarios, algorithm, run settings."""
    name: str
    fmu: FmuConfig
    design: tuple[DesignVariable, ...]
    objective: Objective
    run: RunConfig
    baseline: dict[str, float]
    references: dict[str, dict[str, float]]
    report: ReportConfig = field(default_factory=ReportConfig)
    study: StudyConfig = field(default_factory=StudyConfig)
    #: Every design is evaluated in each; empty: once, with ``[fmu]``'s parameters.
    scenarios: tuple[Scenario, ...] = ()

    @property
    def settings(self):
        """The settings of the study's kind."""
        return self.study.settings

    @property
    def measures(self) -> tuple[Measure, ...]:
        """Every measure an evaluation records: the objective's, then the report's."""
        seen = {m.name: m for m in self.objective.measures}
        for m in self.report.measures:
            seen.setdefault(m.name, m)
        return tuple(seen.values())

    @property
    def design_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.design)

    def figure_scenario(self, figure: Figure) -> str:
        """The scenario ``figure`` is simulated in: its own, else the first (``""`` without
        scenarios)."""
        return figure.scenario or (self.scenarios[0].name if self.scenarios else "")

    def problem(self) -> Problem:
        """The objective and measures over the scenarios, as the study scores designs (a
        kind may score them its own way: :meth:`StudyKind.problem`)."""
        return kinds.get(self.study.kind).problem(self)

    def with_overrides(self, **overrides: Any) -> "CampaignConfig":
        """Copy with CLI-style overrides: seed, workers, out, executor, scheduler, time_limit,
        swarm_size, iterations, fmu (path). ``None`` values are ignored."""
        o = {k: v for k, v in overrides.items() if v is not None}
        run = dataclasses.replace(self.run, **{k: o[k] for k in
                                               ("seed", "workers", "out", "executor", "scheduler",
                                                "time_limit", *TLS_FIELDS)
                                               if k in o})
        _check_run(run)
        study = self.study
        budget = {k: o[k] for k in ("swarm_size", "iterations") if k in o}
        if budget:  # --swarm-size / --iterations scale the budget of whichever kind runs
            settings = kinds.get(study.kind).with_budget(study.settings, budget)
            study = dataclasses.replace(study, sections={**study.sections, study.kind: settings})
        fmu = dataclasses.replace(self.fmu, path=str(o["fmu"])) if "fmu" in o else self.fmu
        return dataclasses.replace(self, run=run, fmu=fmu, study=study)

    def to_dict(self) -> dict:
        """The configuration as plain data that :func:`from_dict` reads back (result.json,
        checkpoints)."""
        r = self.report
        d = {
            "name": self.name,
            "fmu": dataclasses.asdict(self.fmu),
            "design": {d.name: [d.lower, d.upper] for d in self.design},
            **({} if not self.objective.terms else {"objective": {
                "penalty": self.objective.penalty,
                "terms": [{**_measure_dict(t.measure), "weight": t.weight,
                           **_combine_dict(t.combine)} for t in self.objective.terms],
                "constraints": [{**_measure_dict(c.measure),
                                 ("limit" if c.sense == "max" else "min"): c.limit,
                                 **_combine_dict(c.combine)}
                                for c in self.objective.constraints],
            }}),
            kinds.DEFAULT: _settings_dict(self.study, kinds.DEFAULT),
            "run": dataclasses.asdict(self.run),
            "references": {k: dict(v) for k, v in self.references.items()},
            "report": {"measures": [_measure_dict(m) for m in r.measures],
                       "figures": [{"file": f.file, "title": f.title,
                                    "signals": [dataclasses.asdict(s) for s in f.signals],
                                    **({"scenario": f.scenario} if f.scenario else {})}
                                   for f in r.figures],
                       "baseline_label": r.baseline_label, "best_label": r.best_label,
                       "labels": dict(r.labels)},
        }
        if self.baseline:  # no [baseline] table at all when the config has none
            d["baseline"] = dict(self.baseline)
        if self.study.kind != kinds.DEFAULT:
            d["study"] = {"kind": self.study.kind}
            d[self.study.kind] = _settings_dict(self.study, self.study.kind)
        if self.scenarios:
            d["scenarios"] = [{"name": s.name, "weight": s.weight,
                               "parameters": dict(s.parameters),
                               **({"stop_time": s.stop_time} if s.stop_time is not None else {}),
                               **({"data": s.data} if s.data else {})}
                              for s in self.scenarios]
        return d


def _settings_dict(study: StudyConfig, kind: str) -> dict:
    return kinds.get(kind).settings_dict(study.sections[kind])


def _combine_dict(c: Combine) -> dict:
    return {"combine": c.rule} if c.rule != "mean" else {}


def _measure_dict(m: Measure) -> dict:
    d = {"output": m.output, "reduction": m.reduction}
    if m.running_output:
        d["running_output"] = m.running_output
    return d


# -- parsing -------------------------------------------------------------------------------

def _number(value: Any, where: str, *, lo: float = -math.inf, hi: float = math.inf,
            open_lo: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r} must be a finite number")
    if value < lo or (open_lo and value <= lo) or value > hi:
        left = "(" if open_lo else "["
        raise ConfigError(f"{where} = {value!r} must be in {left}{lo:g}, {hi:g}]")
    return float(value)


def _parameter(value: Any, where: str) -> float | int | bool | str:
    """A fixed parameter's value as TOML gives it: a number (an integer stays one, for an
    FMU's integer and Enumeration parameters), a Boolean or a string (String, or Binary in
    hexadecimal digits); the FMU's type is checked later."""
    if isinstance(value, (str, bool)):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    return _number(value, where)


def _table(d: Any, where: str, allowed: set[str]) -> dict:
    if not isinstance(d, dict):
        raise ConfigError(f"{where} must be a table")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]} is not a known key; allowed: "
                          f"{', '.join(sorted(allowed))}")
    return d


def _design(d: dict) -> tuple[DesignVariable, ...]:
    if not isinstance(d, dict) or not d:
        raise ConfigError("design must be a table of name = [lower, upper] with at least one entry")
    out = []
    for name, pair in d.items():
        where = f"design.{name}"
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"{where} = {pair!r} must be [lower, upper]")
        lo, hi = (_number(x, where) for x in pair)
        if lo >= hi:
            raise ConfigError(f"{where}: lower {lo:g} must be < upper {hi:g}")
        out.append(DesignVariable(name, lo, hi))
    return tuple(out)


def _name(d: dict, key: str, where: str) -> str:
    if key not in d:
        raise ConfigError(f"{where}.{key} is missing")
    if not isinstance(d[key], str) or not d[key]:
        raise ConfigError(f"{where}.{key} = {d[key]!r} must be a variable name")
    return d[key]


def _measure(d: dict, where: str, extra: str | None,
             combine: bool = False) -> tuple[Measure, float]:
    _table(d, where, {"output", "reduction", "running_output"} | ({extra, "combine"} if extra
                                                                    else set())
           | ({"combine"} if combine else set()))
    for key in ("output", "reduction") + ((extra,) if extra else ()):
        if key not in d:
            raise ConfigError(f"{where}.{key} is missing")
    output = _name(d, "output", where)
    running = _name(d, "running_output", where) if "running_output" in d else ""
    try:
        m = Measure(output, d["reduction"], running)
    except ValueError as e:
        raise ConfigError(f"{where}.{e}") from None
    return m, (_number(d[extra], f"{where}.{extra}") if extra else 0.0)


def _text(d: dict, key: str, where: str, default: str) -> str:
    value = d.get(key, default)
    if not isinstance(value, str):
        raise ConfigError(f"{where}.{key} = {value!r} must be a string")
    return value


def _report(d: Any, scenarios: tuple[Scenario, ...] = ()) -> ReportConfig:
    _table(d, "report", {"measures", "figures", "baseline_label", "best_label", "labels"})
    if not isinstance(d.get("measures", []), list) or not isinstance(d.get("figures", []), list):
        raise ConfigError("report.measures and report.figures must be lists")
    measures = tuple(_measure(m, f"report.measures[{i}]", None)[0]
                     for i, m in enumerate(d.get("measures", [])))
    figures = []
    for i, f in enumerate(d.get("figures", [])):
        where = f"report.figures[{i}]"
        _table(f, where, {"file", "title", "signals", "scenario"})
        file = _text(f, "file", where, "")
        if not file.endswith(".png") or "/" in file or file.startswith("."):
            raise ConfigError(f"{where}.file = {file!r} must be a file name ending in .png")
        signals = f.get("signals", [])
        if not isinstance(signals, list) or not signals:
            raise ConfigError(f"{where}.signals must list at least one {{output, label}}")
        sigs = []
        for j, sig in enumerate(signals):
            w = f"{where}.signals[{j}]"
            _table(sig, w, {"output", "label"})
            out = _name(sig, "output", w)
            sigs.append(Signal(out, _text(sig, "label", w, out)))
        figures.append(Figure(file, _text(f, "title", where, ""), tuple(sigs),
                              _figure_scenario(f, where, scenarios)))
    labels = _table(d.get("labels", {}), "report.labels", set(d.get("labels", {})))
    return ReportConfig(measures, tuple(figures),
                        _text(d, "baseline_label", "report", "baseline"),
                        _text(d, "best_label", "report", "optimized"),
                        {k: _text(labels, k, "report.labels", k) for k in labels})


def _figure_scenario(f: dict, where: str, scenarios: tuple[Scenario, ...]) -> str:
    """A figure's ``scenario``: one of the config's scenario names, or ``""``."""
    if "scenario" not in f:
        return ""
    name = _text(f, "scenario", where, "")
    names = [s.name for s in scenarios]
    if not names:
        raise ConfigError(f"{where}.scenario needs [[scenarios]] (it names the one simulated)")
    if name not in names:
        raise ConfigError(f"{where}.scenario = {name!r} must be one of {', '.join(names)}")
    return name


def _combine(d: dict, where: str, scenarios: tuple[Scenario, ...]) -> Combine:
    if "combine" not in d:
        return Combine()
    if not scenarios:
        raise ConfigError(f"{where}.combine needs [[scenarios]] (it says how the scenarios' "
                          f"values combine)")
    if not isinstance(d["combine"], str):
        raise ConfigError(f"{where}.combine = {d['combine']!r} must be a string")
    c = Combine(d["combine"])
    try:
        c.check(list(scenarios), where)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return c


#: A constraint's bound: ``max`` (or ``limit``, the same) an upper limit, ``min`` a lower one.
_BOUNDS = {"limit": "max", "max": "max", "min": "min"}


def _constraint(d: dict, where: str, scenarios: tuple[Scenario, ...]) -> Constraint:
    """``{output, reduction, max = L}`` (``limit = L`` is the same), or ``min = L``: exactly one."""
    _table(d, where, {"output", "reduction", "running_output", "combine", *_BOUNDS})
    given = [k for k in _BOUNDS if k in d]
    if len(given) != 1:
        what = (f"gives {' and '.join(given)}" if given else "gives no bound")
        raise ConfigError(f"{where} {what}: give exactly one of max = L (measure <= L; "
                          f"limit = L is the same) or min = L (measure >= L)")
    key = given[0]
    rest = {k: v for k, v in d.items() if k != key}
    measure, _ = _measure(rest, where, None, combine=True)
    return Constraint(measure, _number(d[key], f"{where}.{key}"), _combine(d, where, scenarios),
                      _BOUNDS[key])


def _objective(d: dict, scenarios: tuple[Scenario, ...] = ()) -> Objective:
    _table(d, "objective", {"penalty", "terms", "constraints"})
    for key in ("terms", "constraints"):
        if not isinstance(d.get(key, []), list) or not all(isinstance(x, dict)
                                                           for x in d.get(key, [])):
            raise ConfigError(f"objective.{key} must be a list of tables")
    terms = tuple(Term(*_measure(t, f"objective.terms[{i}]", "weight"),
                       _combine(t, f"objective.terms[{i}]", scenarios))
                  for i, t in enumerate(d.get("terms", [])))
    if not terms:
        raise ConfigError("objective.terms must list at least one term")
    constraints = tuple(_constraint(c, f"objective.constraints[{i}]", scenarios)
                        for i, c in enumerate(d.get("constraints", [])))
    penalty = _number(d.get("penalty", 1.0), "objective.penalty", lo=0.0)
    return Objective(terms, constraints, penalty)


def _default_settings(d: dict):
    """The default kind's table (every config holds it, whatever its kind)."""
    return kinds.get(kinds.DEFAULT).parse_settings(d.get(kinds.DEFAULT, {}), kinds.DEFAULT)


def _study(d: dict, objective: Objective, default) -> StudyConfig:
    s = _table(d.get("study", {}), "study", {"kind"})
    kind = s.get("kind", kinds.DEFAULT)
    cls = kinds.get(kind)
    for other in kinds.KINDS:
        if other in d and other not in (kind, kinds.DEFAULT):
            raise ConfigError(f"[{other}] is given but study.kind = {kind!r}")
    sections = {kinds.DEFAULT: default}
    if kind != kinds.DEFAULT:
        sections[kind] = cls.parse_settings(d.get(kind, {}), kind)
    cls.check(sections[kind], objective)
    return StudyConfig(kind, sections)


def _scenarios(d: Any, names: tuple[str, ...]) -> tuple[Scenario, ...]:
    if not isinstance(d, list) or not d or not all(isinstance(x, dict) for x in d):
        raise ConfigError("scenarios must be a list of tables ([[scenarios]]), at least one")
    out = []
    for i, s in enumerate(d):
        where = f"scenarios[{i}]"
        _table(s, where, {"name", "weight", "parameters", "stop_time", "data"})
        name = _name(s, "name", where)
        where = f"scenarios.{name}"
        params = _table(s.get("parameters", {}), f"{where}.parameters",
                        set(s.get("parameters", {})))
        for p in params:
            if p in names:
                raise ConfigError(f"{where}.parameters.{p}: a design variable cannot be fixed "
                                  f"by a scenario")
        try:
            out.append(Scenario(
                name, _number(s.get("weight", 1.0), f"{where}.weight", lo=0.0, open_lo=True),
                {k: _parameter(v, f"{where}.parameters.{k}") for k, v in params.items()},
                (_number(s["stop_time"], f"{where}.stop_time", lo=0.0, open_lo=True)
                 if "stop_time" in s else None),
                _text(s, "data", where, "")))
        except ValueError as e:
            raise ConfigError(str(e)) from None
    try:
        check_unique(out)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return tuple(out)


def _check_run(r: RunConfig) -> None:
    if isinstance(r.seed, bool) or not isinstance(r.seed, int) or r.seed < 0:
        raise ConfigError(f"run.seed = {r.seed!r} must be an integer >= 0")
    if isinstance(r.workers, bool) or not isinstance(r.workers, int) or r.workers < 0:
        raise ConfigError(f"run.workers = {r.workers!r} must be an integer >= 0 (0: one per core)")
    if r.executor not in EXECUTORS:
        raise ConfigError(f"run.executor = {r.executor!r} must be one of {', '.join(EXECUTORS)}")
    if r.scheduler and not isinstance(r.scheduler, str):
        raise ConfigError(f"run.scheduler = {r.scheduler!r} must be an address like tcp://host:8786")
    _check_tls(r)
    limit = _number(r.time_limit, "run.time_limit", lo=0.0)
    # A limit below a second cuts ordinary evaluations at random (a loaded machine's
    # scheduling jitter decides), so the run would not be reproducible.
    if 0 < limit < 1:
        raise ConfigError(f"run.time_limit = {r.time_limit!r} must be 0 (derived from the first "
                          f"evaluations) or at least 1 s")


#: The run settings that name TLS files (paths; relative: to the config file's folder).
TLS_FIELDS = ("tls_ca_file", "tls_cert", "tls_key")
#: Address schemes of dask.distributed's comms; only tls:// (and wss://) are encrypted.
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
ENCRYPTED = ("tls", "wss")


def _check_tls(r: RunConfig) -> None:
    """The scheduler's scheme is one distributed knows, and TLS files come with tls://."""
    for name in TLS_FIELDS:
        if not isinstance(getattr(r, name), str):
            raise ConfigError(f"run.{name} = {getattr(r, name)!r} must be a path (a string)")
    scheme = r.scheduler.partition("://")[0].lower() if "://" in r.scheduler else ""
    if scheme and scheme not in SCHEMES:
        raise ConfigError(f"run.scheduler = {r.scheduler!r}: unknown scheme {scheme + '://'!r} "
                          f"(one of {', '.join(s + '://' for s in SCHEMES)}; tls:// encrypts)")
    given = [n for n in TLS_FIELDS if getattr(r, n)]
    if given:
        missing = [n for n in ("tls_ca_file", "tls_cert") if not getattr(r, n)]
        if missing:
            raise ConfigError(f"run.{given[0]} is set but run.{missing[0]} is not: TLS needs "
                              f"the CA's certificate and this client's certificate (and key)")
        if r.scheduler and scheme not in ENCRYPTED:
            raise ConfigError(f"run.scheduler = {r.scheduler!r} is not encrypted but "
                              f"run.{given[0]} is set: use tls://HOST:PORT")


def _run(d: dict) -> RunConfig:
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    _table(d, "run", fields)
    r = RunConfig(**d)
    _check_run(r)
    return r


def _fmu(d: dict) -> FmuConfig:
    _table(d, "fmu", {"path", "stop_time", "output_interval", "parameters", "tolerance"})
    params = _table(d.get("parameters", {}), "fmu.parameters", set(d.get("parameters", {})))
    return FmuConfig(
        path=str(d.get("path", "")),
        stop_time=_number(d.get("stop_time", 3.0), "fmu.stop_time", lo=0.0, open_lo=True),
        output_interval=_number(d.get("output_interval", 1e-3), "fmu.output_interval", lo=0.0,
                                open_lo=True),
        parameters={k: _parameter(v, f"fmu.parameters.{k}") for k, v in params.items()},
        tolerance=_number(d.get("tolerance", 0.0), "fmu.tolerance", lo=0.0, hi=1.0),
    )


def _point(d: Any, where: str, names: tuple[str, ...]) -> dict[str, float]:
    d = _table(d, where, set(names))
    missing = [n for n in names if n not in d]
    if missing:
        raise ConfigError(f"{where}.{missing[0]} is missing (every design variable needs a value)")
    return {n: _number(d[n], f"{where}.{n}") for n in names}


def from_dict(d: dict) -> CampaignConfig:
    """Build and check a configuration from parsed TOML."""
    d = _ssv_designs(d, os.getcwd())
    _table(d, "config", {"name", "fmu", "design", "objective", "run", "baseline",
                         "references", "report", "study", "scenarios", *kinds.KINDS})
    design = _design(d.get("design", {}))
    names = tuple(v.name for v in design)
    scenarios = _scenarios(d["scenarios"], names) if "scenarios" in d else ()
    baseline = _point(d["baseline"], "baseline", names) if "baseline" in d else {}
    refs = {k: _point(v, f"references.{k}", names)
            for k, v in _table(d.get("references", {}), "references",
                               set(d.get("references", {}))).items()}
    fmu = _fmu(d.get("fmu", {}))
    for p in fmu.parameters:  # each design would overwrite it: refused, as in a scenario
        if p in names:
            raise ConfigError(f"fmu.parameters.{p}: a design variable cannot be fixed by "
                              f"[fmu.parameters]")
    if "objective" in d:
        objective = _objective(d["objective"], scenarios)
    elif kinds.scores_itself(d.get("study")):  # a calibration: its residuals
        objective = Objective((), ())
    else:
        raise ConfigError("objective is missing")
    name = d.get("name", "campaign")
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ConfigError(f"name = {name!r} must be a non-empty name without '/'")
    default = _default_settings(d)
    return CampaignConfig(
        name=name,
        fmu=fmu,
        design=design,
        objective=objective,
        run=_run(d.get("run", {})),
        baseline=baseline,
        references=refs,
        report=_report(d.get("report", {}), scenarios),
        study=_study(d, objective, default),
        scenarios=scenarios,
    )


def load(path: str | Path) -> CampaignConfig:
    """Read a campaign TOML file; a relative ``fmu.path`` in it is relative to the file's
    folder."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"config file {str(path)!r}: {e.strerror}") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config file {str(path)!r}: {e}") from None
    return _tls_beside(_beside(from_dict(_ssv_designs(d, path.parent)), path.parent),
                       path.parent)


def _ssv_designs(d: dict, folder) -> dict:
    """``[baseline] ssv = "file.ssv"`` and ``[references.NAME] ssv = ...``: the designs
    those SSP parameter sets hold (:func:`optimizer.ssp.designs_from_ssv`)."""
    if not isinstance(d, dict):
        return d
    from .ssp import designs_from_ssv
    return designs_from_ssv(d, folder)


def _beside(cfg: CampaignConfig, folder: Path) -> CampaignConfig:
    """``cfg`` with a relative ``fmu.path`` and relative data files among the fixed
    parameters (``road_file``) taken from ``folder`` (the config file's): a config names its
    files the same from whatever directory it is run."""
    from .datafiles import looks_like_file
    base = os.path.abspath(folder)

    def beside(value: str) -> str:
        return os.path.normpath(os.path.join(base, value))

    def files(parameters: dict) -> dict:
        return {k: beside(v) if isinstance(v, str) and not os.path.isabs(v)
                and looks_like_file(v, base) else v for k, v in parameters.items()}
    path = cfg.fmu.path
    if path and not os.path.isabs(path):
        path = beside(path)
    return dataclasses.replace(
        cfg, fmu=dataclasses.replace(cfg.fmu, path=path, parameters=files(cfg.fmu.parameters)),
        scenarios=tuple(dataclasses.replace(s, parameters=files(s.parameters),
                                            data=beside(s.data) if s.data else "")
                        for s in cfg.scenarios))


def _tls_beside(cfg: CampaignConfig, folder: Path) -> CampaignConfig:
    """``cfg`` with relative TLS files of ``[run]`` taken from ``folder`` (the config file's)."""
    paths = {n: os.path.normpath(os.path.join(os.path.abspath(folder), getattr(cfg.run, n)))
             for n in TLS_FIELDS if getattr(cfg.run, n) and not os.path.isabs(getattr(cfg.run, n))}
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, **paths)) if paths else cfg


def paper_text() -> str:
    """The embedded default configuration file (paper.toml), as text."""
    return resources.files(__package__).joinpath("paper.toml").read_text()


def paper() -> CampaignConfig:
    """The paper's study, the embedded default."""
    return from_dict(tomllib.loads(paper_text()))


def shipped() -> dict[str, str]:
    """The studies shipped in the package, by name: the paper's (``paper.toml``) and those
    in ``studies/``; each with the first line of its opening comment."""
    files = {"paper": resources.files(__package__).joinpath("paper.toml")}
    for f in sorted(resources.files(__package__).joinpath("studies").iterdir(),
                    key=lambda f: f.name):
        if f.name.endswith(".toml"):
            files[f.name[:-len(".toml")]] = f
    return {name: _summary_line(f.read_text()) for name, f in files.items()}


def _summary_line(text: str) -> str:
    """The first sentence of the file's opening comment."""
    words = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        words.append(line.lstrip("# ").strip())
    block = " ".join(words)
    end = re.search(r"\.\s+(?=[A-Z`]|python )", block)  # not at "eq. 12" or "r.m.s. value"
    return block if end is None else block[:end.start() + 1]


def shipped_text(name: str) -> str:
    """The TOML text of shipped study ``name``."""
    if name == "paper":
        return paper_text()
    if name not in shipped():
        raise ConfigError(f"{name!r} is neither a config file nor a shipped study; shipped: "
                          f"{', '.join(shipped())} (python -m optimizer studies)")
    return resources.files(__package__).joinpath("studies", f"{name}.toml").read_text()


def named(name: str) -> CampaignConfig:
    """Shipped study ``name`` (see :func:`shipped`); the files it names (a calibration's
    records) are beside it, in the package's ``studies`` folder."""
    cfg = from_dict(tomllib.loads(shipped_text(name)))
    if not any(s.data for s in cfg.scenarios):
        return cfg
    return _beside(cfg, Path(str(resources.files(__package__).joinpath("studies"))))
