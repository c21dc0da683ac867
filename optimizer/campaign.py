"""A study: its kind (:mod:`optimizer.kinds`), the problem's scenarios and objective
(:mod:`optimizer.problem`) and the executor's FMU plants wired together in one loop.

``run(config)`` creates a run folder (:mod:`optimizer.store`), asks the study for a batch
of designs (a swarm, a generation, a batch of samples), evaluates each design in every
scenario on the executor, tells the study the scores, commits a checkpoint after every
batch, and finishes with the outputs (:mod:`optimizer.outputs`). ``resume(run_dir)`` continues from the last checkpoint and ends
with the same result as an uninterrupted run of the same seed.
"""
from __future__ import annotations

import math
import platform
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import config as config_mod
from . import datafiles, default_fmu, kinds, outputs
from .config import CampaignConfig
from .datafiles import DataFile
from .errors import (CampaignFailed, CampaignInterrupted, ConfigError, PlantError,
                     RunFolderError, RunFolderFull)
from .executor import Executor, TimeLimit, WorkerPool, make_executor
from .objective import Measure
from .plant import Condition, ModelInfo, PlantSpec
from .store import CHECKPOINT, CampaignResult, RunStore
from .trial import Trial, evaluate
from .kinds import StudyKind as Study
from .units import units


# -- set-up --------------------------------------------------------------------------------

def plant_spec(cfg: CampaignConfig, fmu_path: Path) -> PlantSpec:
    """What a worker needs to simulate ``cfg``'s designs on the FMU at ``fmu_path``: the
    fixed parameters, one condition per scenario, and the speed switch of the project's
    FMU (set only where the FMU declares it and nothing read depends on it)."""
    conditions = tuple(Condition(tuple(s.parameters.items()), s.stop_time,
                                 f"scenarios.{s.name}.parameters") for s in cfg.scenarios)
    spec = PlantSpec(fmu_path=str(fmu_path), design_names=cfg.design_names,
                     measures=cfg.measures, parameters=tuple(cfg.fmu.parameters.items()),
                     stop_time=cfg.fmu.stop_time, output_interval=cfg.fmu.output_interval,
                     conditions=conditions, tolerance=cfg.fmu.tolerance,
                     switches=default_fmu.output_switches())
    return kinds.get(cfg.study.kind).plant_spec(cfg, spec)


def check(cfg: CampaignConfig, fmu_path: Path) -> tuple[PlantSpec, ModelInfo]:
    """Check the config against the FMU before anything runs (one-line errors)."""
    spec, info, _ = checked(cfg, fmu_path)
    return spec, info


def simulate(cfg: CampaignConfig, design: Mapping[str, float], outputs: Sequence[Measure] = (),
             fmu_path: str | Path | None = None) -> Trial:
    """One design of ``cfg`` (``{name: value}`` of its design variables) simulated in each of
    its scenarios (once without), in worker processes, and scored as a study scores it.
    ``outputs``: more measures recorded beside the config's (e.g. an output's ``final``
    value); ``fmu_path``: the FMU (default: the one ``cfg`` names). A value the FMU refuses
    is named in the trial's ``refusal``."""
    from .executor import default_workers
    fmu_path = Path(fmu_path) if fmu_path else default_fmu.resolve_fmu(cfg)
    spec, _ = check(cfg, fmu_path)
    if outputs:
        spec = replace(spec, measures=tuple(spec.measures) + tuple(outputs))
    problem = cfg.problem()
    default_fmu.kernel_warmup(fmu_path)  # a cold kernel: compiled in the background, said
    pool = WorkerPool(spec, min(problem.simulations_per_design, default_workers()),
                      TimeLimit.create(cfg.run.time_limit))
    try:
        [trial] = evaluate(pool, problem, [[float(design[n]) for n in cfg.design_names]])
    finally:
        pool.close()
    return trial


def checked(cfg: CampaignConfig,
            fmu_path: Path) -> tuple[PlantSpec, ModelInfo, tuple[DataFile, ...]]:
    """:func:`check`, and the data files the run reads (read, hashed, and listed in the
    spec: :mod:`optimizer.datafiles`)."""
    default_fmu.check_ride_measures(cfg)
    spec = plant_spec(cfg, fmu_path)
    info = ModelInfo.read(fmu_path)
    try:
        spec = _enumerations(spec, info)
        _check_outputs(cfg, info)
        info.check(spec, {d.name: (d.lower, d.upper) for d in cfg.design})
        # Only the FMU's range binds them: a reference may lie outside the design box (the
        # paper's Table 2 has c_sr = 99.99 below its 100).
        points = {"baseline": cfg.baseline,
                  **{f"references.{k}": v for k, v in cfg.references.items()}}
        for where, point in points.items():
            for name, value in point.items():
                info.check_value(name, value, f"{where}.{name}")
        plotted = {s.output for f in cfg.report.figures for s in f.signals}
        for name in sorted(plotted - set(info.variables)):
            raise PlantError(f"report.figures: {name!r} is not a variable of the FMU")
        for name in sorted(plotted):
            info.check_signal(name, "report.figures")
    except PlantError as e:
        raise ConfigError(str(e)) from None
    spec, files = datafiles.collect(spec, info)
    return spec, info, files


def _check_outputs(cfg: CampaignConfig, info: ModelInfo) -> None:
    """Every measure's ``output`` is a variable of the FMU, also where a ``running_output``
    is read instead: the output names the measure in every table and report."""
    o = cfg.objective
    fields = ([(f"objective.terms[{i}]", t.measure) for i, t in enumerate(o.terms)]
              + [(f"objective.constraints[{i}]", c.measure) for i, c in enumerate(o.constraints)]
              + [(f"report.measures[{i}]", m) for i, m in enumerate(cfg.report.measures)])
    for where, m in fields:
        if m.output not in info.variables:
            raise PlantError(f"{where}.output = {m.output!r} is not a variable of the FMU")
        # what the plant reads: the running output if one is declared, else the output
        # (its type the plant checks, ModelInfo.check)
        what, name = (("running_output", m.running_output) if m.running_output
                      else ("output", m.output))
        v = info.variables.get(name)
        if v is None:
            raise PlantError(f"{where}.{what} = {name!r} is not a variable of the FMU")
        if m.running_output and v.causality != "output":
            raise PlantError(f"{where}.{what} = {name!r} is not an output of the FMU (it is "
                             f"{v.causality})")


def _enumerations(spec: PlantSpec, info: ModelInfo) -> PlantSpec:
    """``spec`` with each Enumeration parameter given by its item's name (``road =
    "iso8608"``) set to that item's value, as the FMU takes it."""
    def value(name: str, v, where: str):
        var = info.variables.get(name)
        items = getattr(getattr(var, "declaredType", None), "items", None) or ()
        if not isinstance(v, str) or var is None or var.type != "Enumeration":
            return v
        named = {i.name: int(i.value) for i in items}
        if v not in named:
            allowed = ", ".join(f"{k} ({n})" for k, n in named.items()) or "integers"
            raise PlantError(f"{where}.{name} = {v!r} must be one of {allowed}")
        return named[v]

    return replace(
        spec, parameters=tuple((n, value(n, v, "fmu.parameters")) for n, v in spec.parameters),
        conditions=tuple(replace(c, parameters=tuple((n, value(n, v, c.where))
                                                     for n, v in c.parameters))
                         for c in spec.conditions))


def fmu_identity(path: Path, info: ModelInfo) -> dict:
    """The FMU as a run records it: absolute path, GUID and the file's sha256."""
    return {"path": str(Path(path).resolve()), "guid": info.guid,
            "sha256": datafiles.sha256_of(path, f"fmu.path = {str(path)!r}")}


def versions() -> dict:
    """Versions of Python and of the packages a result depends on (provenance)."""
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": platform.python_version(), "numpy": np.__version__}
    for pkg in ("fmpy", "pythonfmu", "pythonfmu3", "numba", "dask", "distributed", "pymoo",
                "SALib", "scipy", "halfcar-pso"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def make_study(cfg: CampaignConfig, state: dict | None = None) -> Study:
    """The config's study (its kind, settings and seed), fresh or from a checkpoint's state."""
    return kinds.make(cfg, state)


# -- the loop ------------------------------------------------------------------------------

@dataclass
class _Run:
    """Mutable progress of a study (what the run store commits). The records themselves
    live in the run folder (:attr:`RunStore.records`): a long campaign's memory does not
    grow with its designs; only the batch not yet committed is held here."""
    cfg: CampaignConfig
    fmu: dict
    study: Study
    limit: TimeLimit
    evaluations: int = 0        # records so far (committed and pending)
    history: list[dict] = field(default_factory=list)
    elapsed: float = 0.0
    saved_history: int = 0
    pending: list[dict] = field(default_factory=list)
    #: Whether the records came from a run folder (a resume): they are then checked against
    #: the re-simulated designs of note.
    resumed: bool = False
    #: The data files the run reads (a road profile), as recorded.
    data: tuple[DataFile, ...] = ()

    def __post_init__(self):
        self.watch = datafiles.Watch(self.data)

    def provenance(self) -> dict:
        out = {"time_limit": self.limit.to_dict()}
        if self.data:
            out["data_files"] = [f.to_dict() for f in self.data]
        return out

    def commit(self, store: RunStore) -> None:
        store.commit({"config": self.cfg.to_dict(), "fmu": self.fmu,
                      "provenance": self.provenance(),
                      "state": self.study.state(), "elapsed": self.elapsed},
                     self.pending, self.history[self.saved_history:])
        self.pending, self.saved_history = [], len(self.history)


def _postfix(study: Study, row: dict, rate: float) -> dict:
    out = {k: format(row[k], ".5g") for k in study.progress_keys}
    out["sims_per_s"] = f"{rate:.0f}"
    return out


def _iterate(run: _Run, executor: Executor, store: RunStore, progress: bool) -> None:
    cfg, study = run.cfg, run.study
    bar = None
    try:  # from the first line: the run folder exists, so a Ctrl-C gives the resume hint
        from tqdm import tqdm
        problem = cfg.problem()
        bar = tqdm(total=study.total, initial=len(run.history),
                   desc=f"{cfg.name} ({study.name}) seed {cfg.run.seed}", unit=study.step_name,
                   disable=not progress, dynamic_ncols=True)
        while not study.done:
            try:
                run.watch.check()
            except datafiles.DataFileError as e:
                raise datafiles.DataFileError(
                    f"{e}: it changed during the run; the committed batches stay resumable "
                    f"with the file the run started with: python -m optimizer resume "
                    f"{store.run_dir}") from None
            t0 = time.perf_counter()
            x = study.ask()
            step = study.step
            scored = evaluate(executor, problem, x, run.evaluations, step)
            if not run.history:
                _warn_fmu(cfg, scored)
            row = study.tell(scored, run.evaluations + len(scored))
            run.pending = [t.to_record() for t in scored]
            run.evaluations += len(scored)
            run.history.append(row)
            dt = time.perf_counter() - t0
            run.elapsed += dt
            run.commit(store)
            if step == 0 and not any(s.ok for s in scored):
                first = scored[0]
                raise CampaignFailed(
                    f"every evaluation of the first {study.step_name} failed ({len(scored)} of "
                    f"{len(scored)}; first: {first.status}: {' '.join(first.reason.split())}); "
                    f"see {store.run_dir / 'evaluations.jsonl'}")
            bar.set_postfix(_postfix(study, row,
                                     len(scored) * problem.simulations_per_design / dt))
            bar.update(1)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise CampaignInterrupted(store.run_dir, len(run.history) - 1) from None
    bar.close()


def _warn_fmu(cfg: CampaignConfig, trials: list[Trial]) -> None:
    """The FMU's warnings in the first batch (a value it takes but doubts, the same for
    every design), each once, as :class:`CampaignWarning`: one line, with its scenario."""
    import warnings
    seen: dict[str, None] = {}
    for c in range(max(1, len(cfg.scenarios))):  # in the order they were simulated
        where = f" (scenario {cfg.scenarios[c].name})" if cfg.scenarios else ""
        for t in trials:
            for message in t.warnings[c]:
                seen.setdefault(f"the FMU warns{where}: {' '.join(message.split())}")
    for line in seen:
        warnings.warn(CampaignWarning(line), stacklevel=3)


def _finish(run: _Run, spec: PlantSpec, executor: Executor, store: RunStore) -> CampaignResult:
    """Re-simulate the study's designs of note, the baseline and the references (in every
    scenario), then write the outputs."""
    cfg, study = run.cfg, run.study
    names = cfg.design_names
    problem = cfg.problem()
    # The final simulations run on this machine even for a Dask campaign.
    local = executor.local()
    own = study.noted()
    fixed = ([[cfg.baseline[n] for n in names]] if cfg.baseline else []) + \
        [[v[n] for n in names] for v in cfg.references.values()]
    evs = evaluate(local, problem, own + fixed)
    _check_final(run, store, own, evs)
    mine, evs = evs[:len(own)], evs[len(own):]
    baseline = evs.pop(0) if cfg.baseline else None
    refs = dict(zip(cfg.references, evs))
    trials = store.trials(problem.metric_key)
    result = CampaignResult(
        run_dir=store.run_dir, design_names=names,
        best=None, baseline=baseline,
        references=refs, evaluations=run.evaluations,
        failed=[t.failure() for t in trials if not t.ok],
        seed=cfg.run.seed, config=cfg.to_dict(), fmu=run.fmu, versions=versions(),
        history=run.history, provenance=run.provenance(), study=study,
        wall_time=run.elapsed,
        simulations=run.evaluations * problem.simulations_per_design,
        units=units(names, cfg.measures, ModelInfo.read(spec.fmu_path).variables, spec.series),
        feasible_evaluations=_feasible(trials, problem))
    study.conclude(result, mine)
    outputs.write_tables(result, trials, problem, store.run_dir)
    outputs.write_handover(result, cfg, Path(spec.fmu_path), store.run_dir)
    series = _figure_series(cfg, result, local)
    study.record_histories(result, cfg, local, store.run_dir)
    outputs.write_report(result, cfg, problem, series, store.run_dir, trials)
    return result


def _check_final(run: _Run, store: RunStore, own: list[list[float]],
                 evs: list[Trial]) -> None:
    """Before any output is written: no final simulation may have failed for the machine's
    reasons (a result.json already there must not be overwritten by a timeout), and on a
    resume each design of note must simulate to what its record says (a record forged
    consistently with its checkpoint passes every other check)."""
    for ev in evs:
        if ev.status.transient:
            raise CampaignFailed(
                f"a final simulation failed ({ev.status}: {' '.join(ev.reason.split())}) for "
                f"design {ev.design}; no output was written; continue with: python -m "
                f"optimizer resume {store.run_dir}")
    if not run.resumed or not own:
        return
    names = run.cfg.design_names
    wanted = {tuple(map(float, d)) for d in own}
    found: dict[tuple, Trial] = {}
    for r in store.trials():  # their metrics are not read here
        key = tuple(r.design[n] for n in names)
        if key in wanted and key not in found:
            found[key] = r
    for d, ev in zip(own, evs):
        r = found.get(tuple(map(float, d)))
        if r is None:
            raise store._damaged(f"design {dict(zip(names, d))} of the result has no record")
        if r.ok and ev.ok and not math.isclose(r.objective, ev.objective, rel_tol=1e-6,
                                               abs_tol=1e-12):
            raise store._damaged(f"record {r.index} says objective {r.objective!r}, but its "
                                 f"design simulates to {ev.objective!r}")
        if r.ok != ev.ok:
            raise store._damaged(f"record {r.index} says {r.status}, but its design "
                                 f"simulates {ev.status}")


def _feasible(trials: Iterable[Trial], problem) -> int | None:
    """How many evaluated designs met every constraint (``None`` without constraints)."""
    if not problem.objective.constraints:
        return None
    return sum(t.ok and problem.holds(t.metrics) for t in trials)


def _figure_series(cfg: CampaignConfig, result: CampaignResult,
                   local: WorkerPool) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """``{scenario: {design label: signals}}`` for the figures: one simulation per design
    and scenario serves every figure of that scenario (``""``: the first)."""
    index = {s.name: i for i, s in enumerate(cfg.scenarios)}
    series: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for scenario in dict.fromkeys(f.scenario for f in cfg.report.figures):
        wanted = list(dict.fromkeys(s.output for f in cfg.report.figures
                                    if f.scenario == scenario for s in f.signals))
        series[scenario] = {}
        for label, design in outputs.plotted_designs(result, cfg.report).items():
            s = local.signals(design, wanted, index.get(scenario, 0))
            if s is not None:  # a failing design simply has no curve
                series[scenario][label] = s
    return series


# -- public API ----------------------------------------------------------------------------

class CampaignWarning(UserWarning):
    """A value that is legal but almost surely not what was meant, or a setting the campaign
    adjusted (the command line prints each as one ``warning:`` line)."""


def local_workers(cfg: CampaignConfig, study: Study) -> int:
    """The local worker processes to start: ``run.workers`` (0: one per core), but no more
    than one batch has simulations (a worker more would only cost its start-up); a warning
    says so when ``run.workers`` asked for more."""
    import warnings
    from .executor import default_workers
    asked = cfg.run.workers or default_workers()
    if cfg.run.executor == "serial":
        return 1
    work = study.batch_size * cfg.problem().simulations_per_design
    if asked <= work:
        return asked
    if cfg.run.workers:
        per = (f" ({study.batch_size} x {len(cfg.scenarios)} scenarios)" if cfg.scenarios
               else "")
        warnings.warn(CampaignWarning(
            f"run.workers = {cfg.run.workers}: each {study.step_name} has {work} simulations"
            f"{per}; starting {work} workers"), stacklevel=2)
    return work


def _executor(cfg: CampaignConfig, spec: PlantSpec, limit: TimeLimit,
              study: Study) -> Executor:
    default_fmu.kernel_warmup(spec.fmu_path)  # a cold kernel compiles once, beside the workers
    dask = cfg.run.executor == "dask" or cfg.run.scheduler
    workers = cfg.run.workers if dask else local_workers(cfg, study)
    return make_executor(spec, cfg.run.executor, workers, cfg.run.scheduler, limit,
                         tls=tuple(getattr(cfg.run, n) for n in config_mod.TLS_FIELDS))


def _execute(state: _Run, spec: PlantSpec, store: RunStore, progress: bool,
             executor: Executor | None = None) -> CampaignResult:
    try:
        executor = executor or _executor(state.cfg, spec, state.limit, state.study)
        try:
            if not state.study.done:
                _iterate(state, executor, store, progress)
            try:
                return _finish(state, spec, executor, store)
            except KeyboardInterrupt:
                raise CampaignInterrupted(store.run_dir, None) from None
        finally:
            executor.close()
    except KeyboardInterrupt:  # starting the workers of a resume, closing them: resumable
        raise CampaignInterrupted(store.run_dir, len(state.history) - 1) from None
    except OSError as e:
        if isinstance(e, RunFolderFull) or not _in(e, store.run_dir):
            raise
        raise RunFolderFull(store.run_dir, e) from None
    finally:
        store.close()


def _in(error: OSError, run_dir: Path) -> bool:
    """Whether ``error`` is about writing the run folder: a file in it, or a write with no
    file name (``os.write``, ``fsync``) of a full or read-only filesystem."""
    import errno
    if error.filename:
        return Path(error.filename).resolve().parent == Path(run_dir).resolve()
    return error.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO)


def run(cfg: CampaignConfig, progress: bool = True) -> CampaignResult:
    """Run a whole campaign from scratch; returns its result (also written to its run folder)."""
    kinds.get(cfg.study.kind).require()
    fmu_path = default_fmu.resolve_fmu(cfg)
    spec, info, files = checked(cfg, fmu_path)
    limit = TimeLimit.create(cfg.run.time_limit)
    study = make_study(cfg)
    # Workers (or the cluster connection) first: a run that cannot start leaves no folder.
    executor = _executor(cfg, spec, limit, study)
    try:
        # Everything slow comes before the folder: it appears with its first checkpoint.
        state = _Run(cfg, fmu_identity(fmu_path, info), study, limit, data=files)
        store = RunStore.create(cfg.run.out, cfg.name, cfg.run.seed)
        try:
            state.commit(store)
            store.publish()
        except BaseException:
            store.close()
            raise
    except BaseException:
        executor.close()
        raise
    return _execute(state, spec, store, progress, executor)


def _trusted_fmu(cfg: CampaignConfig, recorded: dict, fmu: str | None,
                 trust_fmu: bool) -> Path:
    """The FMU a resume may load. A run folder is data: the FMU path it names is code, run
    only if the user gives that FMU (``--fmu``), if it is the project's own FMU (resolved
    here, not from the folder), or if the user says the folder is trusted (``--trust-fmu``);
    in every case the file must be the one the run started with (sha256)."""
    if fmu:
        path = Path(fmu)
    elif not cfg.fmu.path:
        path = default_fmu.resolve_fmu(cfg)
    elif trust_fmu:
        path = Path(str(recorded["path"]))
    else:
        raise ConfigError(f"the run's FMU {str(recorded['path'])!r} is named by the run folder, "
                          f"and resuming runs its code: give it with --fmu PATH (it must be "
                          f"the same file, by sha256), or --trust-fmu if you trust the folder")
    if not path.exists():
        raise ConfigError(f"the run's FMU {str(path)!r} does not exist (sha256 "
                          f"{str(recorded['sha256'])[:12]}); give its new place with --fmu")
    return path


def restored(cfg: CampaignConfig, state: dict | None, store: RunStore, ck: dict,
             where: str) -> tuple[Study, list[dict]]:
    """The study of a run folder, replayed from its seed with the committed records (each
    checked), and its history rows; RunFolderError (one line) where they disagree."""
    _, history = store.load_rows(ck, keep_records=False)
    try:
        study = make_study(cfg, state)
        study.restore(store.records, history)
    except kinds.Damaged as e:
        raise RunFolderError(f"{where} is damaged: {e}") from None
    except (KeyError, TypeError, ValueError) as e:
        raise RunFolderError(f"{where} is damaged: its study state cannot be restored "
                             f"({type(e).__name__}: {e})") from None
    return study, history


def resume(run_dir: str | Path, progress: bool = True, workers: int | None = None,
           executor: str | None = None, scheduler: str | None = None,
           fmu: str | None = None, trust_fmu: bool = False, tls_ca_file: str | None = None,
           tls_cert: str | None = None, tls_key: str | None = None) -> CampaignResult:
    """Continue an interrupted campaign from its last checkpoint. ``fmu``: the run's FMU
    (it must be the same file, by sha256); without it, the project's own FMU, or with
    ``trust_fmu`` the FMU the run folder names (see :func:`_trusted_fmu`); ``tls_*``: the
    TLS files for a Dask cluster (as ``[run]`` names them)."""
    tls = {"tls_ca_file": tls_ca_file, "tls_cert": tls_cert, "tls_key": tls_key}
    store, ck = RunStore.open(run_dir)
    where = f"run folder {str(run_dir)!r}"
    try:
        try:
            cfg = config_mod.from_dict(ck["config"]).with_overrides(
                workers=workers, executor=executor, scheduler=scheduler, **tls)
            recorded = ck["fmu"]
            if not isinstance(recorded, dict) or not isinstance(recorded.get("sha256"), str):
                raise TypeError("'fmu' is not an FMU's identity")
            state = ck["state"]
            if state is not None and not isinstance(state, dict):
                raise TypeError("'state' is not a study's state")
            stored_limit = ck["provenance"]["time_limit"]
            recorded_files = tuple(DataFile.from_dict(f)
                                   for f in ck["provenance"].get("data_files", []))
            elapsed = float(ck["elapsed"])
            if not math.isfinite(elapsed) or elapsed < 0:
                raise ValueError(f"elapsed = {elapsed!r}")
            limit = TimeLimit.create(cfg.run.time_limit, stored_limit)
        except ConfigError as e:
            raise RunFolderError(f"{where}: its config is refused: {e}") from None
        except KeyError as e:
            raise RunFolderError(f"{where} is damaged: {CHECKPOINT} lacks {e}") from None
        except (AttributeError, TypeError, ValueError) as e:
            raise RunFolderError(f"{where} is damaged: {CHECKPOINT}: {e}") from None
        kinds.get(cfg.study.kind).require()
        fmu_path = _trusted_fmu(cfg, recorded, fmu, trust_fmu)
        spec, info, files = checked(cfg, fmu_path)
        now = {f.path: f for f in files}
        for f in recorded_files:
            if f.path in now and now[f.path].sha256 != f.sha256:
                raise datafiles.DataFileError(f.changed(now[f.path].sha256))
        if {f.path for f in recorded_files} != set(now) and recorded_files:
            raise RunFolderError(f"{where} is damaged: its data files are not its config's")
        identity = fmu_identity(fmu_path, info)
        if identity["sha256"] != recorded["sha256"]:
            raise ConfigError(f"fmu.path = {str(fmu_path)!r} is not the FMU this run started "
                              f"with (sha256 {identity['sha256'][:12]} != "
                              f"{recorded['sha256'][:12]})")
        study, history = restored(cfg, state, store, ck, where)
        run_state = _Run(cfg, {**recorded, "path": identity["path"]}, study, limit,
                         store.records.count, history, elapsed, saved_history=len(history),
                         resumed=True, data=recorded_files or files)
    except BaseException:
        store.close()
        raise
    return _execute(run_state, spec, store, progress)
