"""Study configuration: TOML in, checked dataclasses out, and back.

Each dataclass field below is one TOML key, stated once (:func:`optimizer.schema.key`): how
it is read and checked, its default and how it is written back as plain data, which
:func:`from_dict` reads again (``result.json``, checkpoints). Every problem is reported as
a one-line :class:`~optimizer.errors.ConfigError` naming the key and what it allows. The
paper's study is the embedded default (``paper.toml`` in this package).
"""
from __future__ import annotations

import dataclasses
import os
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from . import kinds, schema
from .errors import ConfigError
from .objective import Constraint, Measure, Objective, Term
from .problem import Problem
from .scenarios import Combine, Scenario, check_name, check_unique
from .schema import key

EXECUTORS = ("local", "dask", "serial")
#: Address schemes of dask.distributed's comms; only tls:// (and wss://) are encrypted.
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
ENCRYPTED = ("tls", "wss")


@dataclass(frozen=True)
class DesignVariable:
    """One design variable: an FMU parameter searched over ``[lower, upper]``."""
    name: str
    lower: float
    upper: float


def fixed_parameters(value: Any, where: str, names: tuple[str, ...], by: str) -> dict:
    """A table of fixed parameter values (``[fmu.parameters]``, a scenario's); none may be
    a design variable (each design would overwrite it)."""
    params = schema.table(value, where)
    for p in params:
        if p in names:
            raise ConfigError(f"{where}.{p}: a design variable cannot be fixed by {by}")
    return {k: schema.parameter(v, f"{where}.{k}") for k, v in params.items()}


def _names(context: Mapping[str, Any]) -> tuple[str, ...]:
    return tuple(d.name for d in context.get("design", ()))


@dataclass(frozen=True)
class FmuConfig:
    """Which FMU, how long to simulate, fixed parameters. ``path = ""``: the default FMU
    (resolved by :mod:`optimizer.default_fmu`, the project's half-car FMU)."""
    path: str = key("", read=lambda v, where, c: str(v))
    stop_time: float = key(3.0, read=schema.positive)
    output_interval: float = key(1e-3, read=schema.positive)
    parameters: dict[str, float | int | bool | str] = key(
        factory=dict, read=lambda v, where, c: fixed_parameters(v, where, _names(c),
                                                                "[fmu.parameters]"))
    #: Relative tolerance handed to a variable-step FMU; 0: its DefaultExperiment's.
    tolerance: float = key(0.0, read=lambda v, where, c: schema.number(v, where, lo=0.0, hi=1.0))


def _checked(rule, message: str):
    """A reader that keeps the value as given if ``rule(value)`` holds, else says
    ``PATH = VALUE message``."""
    def read(value, where, context):
        if not rule(value):
            raise ConfigError(f"{where} = {value!r} {message}")
        return value
    return read


def _count(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int) and value >= 0


def _scheme(address: str) -> str:
    """``tls`` of ``tls://host:8786``; ``""`` without one."""
    return address.partition("://")[0].lower() if "://" in address else ""


def _scheduler(value, where, context):
    if not isinstance(value, str):
        raise ConfigError(f"{where} = {value!r} must be an address like tcp://host:8786")
    scheme = _scheme(value)
    if scheme and scheme not in SCHEMES:
        raise ConfigError(f"{where} = {value!r}: unknown scheme {scheme + '://'!r} "
                          f"(one of {', '.join(s + '://' for s in SCHEMES)}; tls:// encrypts)")
    return value


def _time_limit(value, where, context):
    limit = schema.number(value, where, lo=0.0)
    # A limit below a second cuts ordinary evaluations at random (a loaded machine's
    # scheduling jitter decides), so the run would not be reproducible.
    if 0 < limit < 1:
        raise ConfigError(f"{where} = {value!r} must be 0 (derived from the first "
                          f"evaluations) or at least 1 s")
    return value


_path = _checked(lambda v: isinstance(v, str), "must be a path (a string)")


@dataclass(frozen=True)
class RunConfig:
    """Seed, parallelism and where results go (values kept as TOML gives them)."""
    seed: int = key(0, read=_checked(_count, "must be an integer >= 0"))
    workers: int = key(0, read=_checked(_count, "must be an integer >= 0 (0: one per core)"))
    out: str = key("runs")
    executor: str = key("local", read=_checked(lambda v: v in EXECUTORS,
                                               f"must be one of {', '.join(EXECUTORS)}"))
    scheduler: str = key("", read=_scheduler)
    #: Seconds one evaluation may take before its worker is killed; 0: derived from the
    #: measured cost of the first evaluations (see :mod:`optimizer.executor`).
    time_limit: float = key(0.0, read=_time_limit)
    #: TLS with a Dask cluster (distributed's ``Security``): the CA's certificate, this
    #: client's certificate and its key (PEM files; empty key: in the certificate). Empty:
    #: dask's own configuration, if any. With no scheduler, the LocalCluster uses them.
    tls_ca_file: str = key("", read=_path)
    tls_cert: str = key("", read=_path)
    tls_key: str = key("", read=_path)

    def validate(self, where: str) -> None:
        """TLS files come in a set (the CA's and this client's certificates), with tls://."""
        given = [n for n in TLS_FIELDS if getattr(self, n)]
        if not given:
            return
        missing = [n for n in ("tls_ca_file", "tls_cert") if not getattr(self, n)]
        if missing:
            raise ConfigError(f"{where}.{given[0]} is set but {where}.{missing[0]} is not: TLS "
                              f"needs the CA's certificate and this client's certificate (and "
                              f"key)")
        if self.scheduler and _scheme(self.scheduler) not in ENCRYPTED:
            raise ConfigError(f"{where}.scheduler = {self.scheduler!r} is not encrypted but "
                              f"{where}.{given[0]} is set: use tls://HOST:PORT")


#: The run settings that name TLS files (paths; relative: to the config file's folder).
TLS_FIELDS = tuple(n for n in schema.keys(RunConfig) if n.startswith("tls_"))


#: A signal's ``label`` when not given: its output's name.
_OUTPUT = object()


@dataclass(frozen=True)
class Signal:
    """One plotted output and its axis label (default: the output's name)."""
    output: str = key(read=schema.variable)
    label: str = key(read=lambda v, where, c: c["output"] if v is _OUTPUT
                     else schema.string(v, where), absent=_OUTPUT, needs=("output",))


def _png(value, where, context) -> str:
    file = schema.string(value, where)
    if not file.endswith(".png") or "/" in file or file.startswith("."):
        raise ConfigError(f"{where} = {file!r} must be a file name ending in .png")
    return file


def _signals(value, where, context) -> tuple[Signal, ...]:
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where} must list at least one {{output, label}}")
    return tuple(schema.load(Signal, s, f"{where}[{j}]") for j, s in enumerate(value))


def _figure_scenario(value, where, context) -> str:
    """One of the config's scenario names."""
    name = schema.string(value, where)
    names = [s.name for s in context.get("scenarios", ())]
    if not names:
        raise ConfigError(f"{where} needs [[scenarios]] (it names the one simulated)")
    if name not in names:
        raise ConfigError(f"{where} = {name!r} must be one of {', '.join(names)}")
    return name


@dataclass(frozen=True)
class Figure:
    """One plot file of output signals over time, one panel per signal, one line per design,
    simulated in scenario ``scenario`` (``""``: the first, or the only condition)."""
    file: str = key(read=_png, absent="")
    title: str = key(read=schema.string, absent="")
    signals: tuple[Signal, ...] = key(read=_signals, absent=[])
    scenario: str = key("", read=_figure_scenario, keep=bool)


def _lists(value, where, context) -> list:
    if not isinstance(value, list):
        raise ConfigError("report.measures and report.figures must be lists")
    return value


# The objective's and the scenarios' records know no configuration (objective.py and
# scenarios.py are the algorithm's); their keys are stated here, beside the config's.

def _combine(value, where, context) -> Combine:
    """A term's or a constraint's ``combine``: a rule of :mod:`optimizer.scenarios` that
    names no other scenario than the study's."""
    scenarios = context.get("scenarios", ())
    if not scenarios:
        raise ConfigError(f"{where} needs [[scenarios]] (it says how the scenarios' values "
                          f"combine)")
    c = Combine(schema.string(value, where))
    try:
        c.check(list(scenarios), where.removesuffix(".combine"))  # it names the term
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return c


schema.describe(Measure,
                output=key(read=schema.variable),
                reduction=key(),  # checked by Measure: "reduction = 'x' for output ..."
                running_output=key(read=schema.variable, keep=bool))
#: A combine rule is written as its string, and not at all for the default (``mean``).
_COMBINE = dict(factory=Combine, read=_combine, write=lambda c: c.rule,
                keep=lambda c: c.rule != Combine().rule)
schema.describe(Term,
                measure=key(inline=Measure),
                weight=key(read=schema.finite),
                combine=key(**_COMBINE))
schema.describe(Constraint,
                measure=key(inline=Measure),
                # max = L (or limit = L, the same) an upper limit, min = L a lower one
                limit=key(name="bound", tags={"limit": "max", "max": "max", "min": "min"},
                          tag="sense", read=schema.finite,
                          hint="give exactly one of max = L (measure <= L; limit = L is the "
                               "same) or min = L (measure >= L)"),
                combine=key(**_COMBINE))
schema.describe(Objective,
                penalty=key(read=lambda v, where, c: schema.number(v, where, lo=0.0)),
                terms=key(read=schema.tables(Term, empty="must list at least one term"),
                          absent=[]),
                constraints=key((), read=schema.tables(Constraint)))


def _scenario_name(value, where, context) -> str:
    name = schema.variable(value, where)
    try:
        check_name(name)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return name


schema.describe(Scenario,
                name=key(read=_scenario_name, title=True),
                weight=key(read=schema.positive),
                parameters=key(read=lambda v, where, c: fixed_parameters(v, where, _names(c),
                                                                         "a scenario")),
                stop_time=key(read=schema.positive, keep=lambda t: t is not None),
                data=key(read=schema.string, keep=bool))


_SCENARIOS = "must be a list of tables ([[scenarios]]), at least one"


def _scenarios(value, where, context) -> tuple[Scenario, ...]:
    """``[[scenarios]]``, each name once."""
    out = schema.tables(Scenario, _SCENARIOS, empty=_SCENARIOS)(value, where, context)
    try:
        check_unique(out)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return out


@dataclass(frozen=True)
class ReportConfig:
    """What the report shows besides the objective: extra measures, signal plots, labels."""
    #: Recorded for every evaluation and reported, not part of F.
    measures: tuple[Measure, ...] = key(
        (), read=lambda v, where, c: tuple(schema.load(Measure, m, f"{where}[{i}]")
                                           for i, m in enumerate(_lists(v, where, c))))
    figures: tuple[Figure, ...] = key(
        (), read=lambda v, where, c: tuple(schema.load(Figure, f, f"{where}[{i}]", c)
                                           for i, f in enumerate(_lists(v, where, c))))
    baseline_label: str = key("baseline", read=schema.string)
    best_label: str = key("optimized", read=schema.string)
    #: Display names of reference designs (``[report.labels] NAME = "text"``).
    labels: dict[str, str] = key(factory=dict, read=lambda v, where, c: {
        k: schema.string(t, f"{where}.{k}") for k, t in schema.table(v, where).items()})

    def label(self, reference: str) -> str:
        """The display name of reference design ``reference``."""
        return self.labels.get(reference, reference)


@dataclass(frozen=True)
class StudyConfig:
    """Which study runs (``[study] kind``; :data:`kinds.DEFAULT`, the paper's PSO, if not
    given) and its settings, the kind's own table (``[pareto]``); None for the default
    kind, whose table every config holds (:attr:`CampaignConfig.defaults`)."""
    kind: str = kinds.DEFAULT
    settings: Any = None


def _study(value, where, context) -> StudyConfig:
    """``[study] kind`` and the kind's table beside it; no other kind's table."""
    s = schema.table(value, where, {"kind"})
    kind = s.get("kind", kinds.DEFAULT)
    cls = kinds.get(kind)
    top = context[schema.TABLE]
    for other in kinds.KINDS:
        if other in top and other not in (kind, kinds.DEFAULT):
            raise ConfigError(f"[{other}] is given but study.kind = {kind!r}")
    settings = None if kind == kinds.DEFAULT else cls.parse_settings(top.get(kind, {}), kind)
    cls.check(context["defaults"] if settings is None else settings, context["objective"])
    return StudyConfig(kind, settings)


def _study_dict(study: StudyConfig) -> dict:
    return {"study": {"kind": study.kind},
            study.kind: kinds.get(study.kind).settings_dict(study.settings)}


def _design(value, where, context) -> tuple[DesignVariable, ...]:
    if not isinstance(value, dict) or not value:
        raise ConfigError(f"{where} must be a table of name = [lower, upper] with at least one "
                          f"entry")
    out = []
    for name, pair in value.items():
        at = f"{where}.{name}"
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"{at} = {pair!r} must be [lower, upper]")
        lo, hi = (schema.number(x, at) for x in pair)
        if lo >= hi:
            raise ConfigError(f"{at}: lower {lo:g} must be < upper {hi:g}")
        out.append(DesignVariable(name, lo, hi))
    return tuple(out)


#: ``objective`` when the config has none: refused, but by a kind that scores designs
#: itself (a calibration: its residuals).
_NO_OBJECTIVE = type("NoObjective", (), {})()


def _objective(value, where, context) -> Objective:
    if value is _NO_OBJECTIVE:
        if kinds.scores_itself(context[schema.TABLE].get("study")):
            return Objective((), ())
        raise ConfigError(f"{where} is missing")
    return schema.load(Objective, value, where, context)


def _point(value, where, context) -> dict[str, float]:
    """A value for every design variable (the baseline, a reference design)."""
    names = _names(context)
    d = schema.table(value, where, set(names))
    missing = [n for n in names if n not in d]
    if missing:
        raise ConfigError(f"{where}.{missing[0]} is missing (every design variable needs a value)")
    return {n: schema.number(d[n], f"{where}.{n}") for n in names}


def _name(value, where, context) -> str:
    if not isinstance(value, str) or not value or "/" in value or value.startswith("."):
        raise ConfigError(f"{where} = {value!r} must be a non-empty name without '/'")
    return value


def _default_kind():
    return kinds.get(kinds.DEFAULT)


@dataclass(frozen=True, kw_only=True)
class CampaignConfig:
    """A whole study: plant, design space, objective, scenarios, algorithm, run settings.
    Its fields are the TOML file's top-level keys, in the order they are written."""
    name: str = key("campaign", read=_name)
    fmu: FmuConfig = key(factory=FmuConfig, read=schema.nested(FmuConfig), needs=("design",))
    design: tuple[DesignVariable, ...] = key(
        read=_design, absent={}, write=lambda ds: {d.name: [d.lower, d.upper] for d in ds})
    objective: Objective = key(read=_objective, needs=("scenarios",), absent=_NO_OBJECTIVE,
                               keep=lambda o: bool(o.terms))
    #: The default kind's settings (``[pso]``): every config holds them, whatever its kind
    #: (format 2 of the run folder writes them; a study of another kind ignores them).
    defaults: Any = key(name=kinds.DEFAULT, factory=lambda: _default_kind().settings_type(),
                        absent={}, read=lambda v, where, c: _default_kind().parse_settings(v, where),
                        write=lambda s: _default_kind().settings_dict(s))
    run: RunConfig = key(factory=RunConfig, read=schema.nested(RunConfig))
    references: dict[str, dict[str, float]] = key(
        factory=dict, needs=("design", "baseline"), read=lambda v, where, c: {
            k: _point(p, f"{where}.{k}", c) for k, p in schema.table(v, where).items()})
    report: ReportConfig = key(factory=ReportConfig, read=schema.nested(ReportConfig),
                               needs=("scenarios",))
    #: No ``[baseline]`` table at all when the config has none.
    baseline: dict[str, float] = key(factory=dict, read=_point, needs=("design",), keep=bool)
    study: StudyConfig = key(factory=StudyConfig, read=_study, absent={}, spread=True,
                             needs=("defaults", "objective"), write=_study_dict,
                             keep=lambda s: s.kind != kinds.DEFAULT)
    #: Every design is evaluated in each; empty: once, with ``[fmu]``'s parameters.
    scenarios: tuple[Scenario, ...] = key((), read=_scenarios, needs=("design",), keep=bool)

    @property
    def settings(self):
        """The settings of the study's kind."""
        return self.defaults if self.study.settings is None else self.study.settings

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

    def stop_time_of(self, scenario: str) -> float:
        """The stop time of scenario ``scenario``: its own, else ``[fmu] stop_time`` (also
        for ``""``, a study without scenarios)."""
        own = next((s.stop_time for s in self.scenarios if s.name == scenario), None)
        return self.fmu.stop_time if own is None else own

    def problem(self) -> Problem:
        """The objective and measures over the scenarios, as the study scores designs (a
        kind may score them its own way: :meth:`StudyKind.problem`)."""
        return kinds.get(self.study.kind).problem(self)

    def with_overrides(self, **overrides: Any) -> "CampaignConfig":
        """Copy with CLI-style overrides: seed, workers, out, executor, scheduler, time_limit,
        the TLS files, swarm_size, iterations, fmu (path). ``None`` values are ignored."""
        o = {k: v for k, v in overrides.items() if v is not None}
        run = schema.load(RunConfig, {**schema.dump(self.run),
                                      **{k: o[k] for k in schema.keys(RunConfig) if k in o}},
                          "run")
        cfg = dataclasses.replace(self, run=run)
        budget = {k: o[k] for k in ("swarm_size", "iterations") if k in o}
        if budget:  # --swarm-size / --iterations scale the budget of whichever kind runs
            settings = kinds.get(self.study.kind).with_budget(self.settings, budget)
            cfg = (dataclasses.replace(cfg, defaults=settings) if self.study.settings is None
                   else dataclasses.replace(cfg, study=StudyConfig(self.study.kind, settings)))
        if "fmu" in o:
            cfg = dataclasses.replace(cfg, fmu=dataclasses.replace(self.fmu, path=str(o["fmu"])))
        return cfg

    def to_dict(self) -> dict:
        """The configuration as plain data that :func:`from_dict` reads back (result.json,
        checkpoints)."""
        return schema.dump(self)


def from_dict(d: dict) -> CampaignConfig:
    """Build and check a configuration from parsed TOML."""
    return schema.load(CampaignConfig, _ssv_designs(d, os.getcwd()), also=kinds.KINDS)


def load(path: str | Path) -> CampaignConfig:
    """Read a study's TOML file; a relative ``fmu.path`` in it is relative to the file's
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
