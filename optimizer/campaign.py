"""A design campaign: the PSO, the FMU plant and the objective wired together.

``run(config)`` creates a run folder, evaluates swarm after swarm, checkpoints after
every iteration (atomically), and finishes with result.json, history.csv,
evaluations.csv, report.md and plots. ``resume(run_dir)`` continues from the last
checkpoint and ends with the same result as an uninterrupted run of the same seed.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from . import config as config_mod
from .config import CampaignConfig, ConfigError
from .executor import make_executor
from .plant import Evaluation, FmuPlant, ModelInfo, PlantError, PlantSpec
from .pso import ParticleSwarm, SwarmState
from .report import label, plot_convergence, plot_signals, report_markdown
from .results import jsonable, read_json, write_csv, write_json

CHECKPOINT = "checkpoint.json"
#: Every evaluation as one JSON line, appended after each iteration (the checkpoint says how
#: many lines are valid, so a line written after the last checkpoint is ignored on resume).
RECORDS = "evaluations.jsonl"


class CampaignInterrupted(Exception):
    """Raised on Ctrl-C after the last complete iteration has been saved."""

    def __init__(self, run_dir: Path, iteration: int):
        super().__init__(f"interrupted after iteration {iteration}; continue with: "
                         f"python -m optimizer resume {run_dir}")
        self.run_dir = run_dir


@dataclass
class DesignResult:
    """A design with its objective and metrics."""
    design: dict[str, float]
    objective: float
    metrics: dict[str, float]
    status: str = "ok"
    reason: str = ""

    def to_dict(self) -> dict:
        d = {"design": self.design, "objective": self.objective, "metrics": self.metrics}
        if self.status != "ok":
            d.update(status=self.status, reason=self.reason)
        return d


@dataclass
class CampaignResult:
    """What a finished campaign found, and everything needed to reproduce it."""
    run_dir: Path
    design_names: tuple[str, ...]
    best: DesignResult
    baseline: DesignResult | None
    references: dict[str, DesignResult]
    evaluations: int
    failed: list[dict]
    seed: int
    config: dict
    fmu: dict
    versions: dict
    history: list[dict]
    wall_time: float = 0.0

    @property
    def failed_count(self) -> int:
        return len(self.failed)

    def to_dict(self) -> dict:
        d = {"best": self.best.to_dict(),
             "baseline": self.baseline.to_dict() if self.baseline else None}
        for name, ref in self.references.items():
            d[name] = ref.to_dict()
        d.update(references={k: v.to_dict() for k, v in self.references.items()},
                 evaluations=self.evaluations, failed=self.failed, seed=self.seed,
                 config=self.config, fmu=self.fmu, versions=self.versions,
                 history=self.history, wall_time=self.wall_time)
        return d


# -- set-up --------------------------------------------------------------------------------

def resolve_fmu(cfg: CampaignConfig) -> Path:
    """The FMU file to use; the project's default FMU is built if it is missing."""
    path = cfg.fmu.resolved_path
    if path.exists():
        return path
    if cfg.fmu.is_default:
        from fmu_src.build import build
        return build(path.parent)
    raise ConfigError(f"fmu.path = {str(path)!r} does not exist")


def plant_spec(cfg: CampaignConfig, fmu_path: Path) -> PlantSpec:
    return PlantSpec(fmu_path=str(fmu_path), design_names=cfg.design_names,
                     measures=cfg.objective.measures,
                     parameters=tuple(cfg.fmu.parameters.items()),
                     stop_time=cfg.fmu.stop_time, output_interval=cfg.fmu.output_interval)


def check(cfg: CampaignConfig, fmu_path: Path) -> tuple[PlantSpec, ModelInfo]:
    """Check the config against the FMU before anything runs (one-line errors)."""
    spec = plant_spec(cfg, fmu_path)
    info = ModelInfo.read(fmu_path)
    try:
        info.check(spec, {d.name: (d.lower, d.upper) for d in cfg.design})
    except PlantError as e:
        raise ConfigError(str(e)) from None
    return spec, info


def fmu_identity(path: Path, info: ModelInfo) -> dict:
    return {"path": str(path), "guid": info.guid,
            "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": platform.python_version(), "numpy": np.__version__}
    for pkg in ("fmpy", "pythonfmu", "pythonfmu3", "numba", "dask", "distributed", "halfcar-pso"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def new_run_dir(cfg: CampaignConfig) -> Path:
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
    base = Path(cfg.run.out) / f"{cfg.name}-seed{cfg.run.seed}-{stamp}"
    run_dir, i = base, 1
    while run_dir.exists():
        run_dir, i = Path(f"{base}-{i}"), i + 1
    run_dir.mkdir(parents=True)
    return run_dir


# -- the loop ------------------------------------------------------------------------------

@dataclass
class _Run:
    """Mutable progress of a campaign (what the checkpoint holds)."""
    cfg: CampaignConfig
    fmu: dict
    swarm: ParticleSwarm
    records: list[dict] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)
    elapsed: float = 0.0
    saved: int = 0              # records already appended to RECORDS

    def checkpoint(self, run_dir: Path) -> None:
        """Append the new records, then replace the checkpoint (the commit point)."""
        with open(run_dir / RECORDS, "a") as f:
            f.writelines(json.dumps(jsonable(r)) + "\n" for r in self.records[self.saved:])
            f.flush()
            os.fsync(f.fileno())
        self.saved = len(self.records)
        write_json(run_dir / CHECKPOINT, {
            "config": self.cfg.to_dict(), "fmu": self.fmu,
            "state": self.swarm.state.to_json() if self.swarm.state else None,
            "records": self.saved, "history": self.history, "elapsed": self.elapsed},
            indent=None)


def _load_records(run_dir: Path, count: int) -> list[dict]:
    """The first ``count`` records of RECORDS; the file is cut back to them."""
    path = run_dir / RECORDS
    records, size = [], 0
    if count:
        with open(path, "rb") as f:
            for line in f:
                if len(records) == count:
                    break
                records.append(json.loads(line))
                size += len(line)
    if len(records) != count:
        raise ConfigError(f"run folder {str(run_dir)!r}: {RECORDS} has {len(records)} of the "
                          f"{count} evaluations its checkpoint names")
    if path.exists():
        os.truncate(path, size)
    return records


def _record(index: int, iteration: int, particle: int, ev: Evaluation, f: float) -> dict:
    return {"index": index, "iteration": iteration, "particle": particle, "design": ev.design,
            "metrics": ev.metrics, "objective": f, "status": ev.status, "reason": ev.reason}


def _iterate(run: _Run, executor, run_dir: Path, progress: bool) -> None:
    from tqdm import tqdm
    cfg = run.cfg
    lower = np.array([d.lower for d in cfg.design])
    upper = np.array([d.upper for d in cfg.design])
    total = cfg.pso.iterations + 1
    bar = tqdm(total=total, initial=len(run.history), desc=f"{cfg.name} seed {cfg.run.seed}",
               unit="it", disable=not progress, dynamic_ncols=True)
    try:
        while not run.swarm.done:
            t0 = time.perf_counter()
            x = run.swarm.ask()
            k = run.swarm.state.k
            evals = executor.map(x)
            f = np.array([cfg.objective(e.metrics) if e.ok else math.inf for e in evals])
            run.swarm.tell(f)
            base = len(run.records)
            run.records += [_record(base + i, k, i, e, float(fi))
                            for i, (e, fi) in enumerate(zip(evals, f))]
            finite = f[np.isfinite(f)]
            run.history.append({
                "iteration": k, "evaluations": len(run.records),
                "best": run.swarm.state.gbest_f,
                "mean": float(finite.mean()) if finite.size else math.inf,
                "spread": float(np.mean(np.std(x, axis=0) / (upper - lower))),
                "failed": int(np.sum(~np.isfinite(f)))})
            dt = time.perf_counter() - t0
            run.elapsed += dt
            run.checkpoint(run_dir)
            bar.set_postfix(best=f"{run.swarm.state.gbest_f:.5g}", evals_per_s=f"{len(x) / dt:.0f}")
            bar.update(1)
    except KeyboardInterrupt:
        bar.close()
        raise CampaignInterrupted(run_dir, len(run.history) - 1) from None
    bar.close()


def _design_result(cfg: CampaignConfig, ev: Evaluation) -> DesignResult:
    f = cfg.objective(ev.metrics) if ev.ok else math.inf
    return DesignResult(ev.design, f, ev.metrics, ev.status, ev.reason)


def _finish(run: _Run, spec: PlantSpec, run_dir: Path) -> CampaignResult:
    cfg = run.cfg
    names = cfg.design_names
    best_x = run.swarm.state.gbest_x
    plant = FmuPlant(spec)
    try:
        best = _design_result(cfg, plant.evaluate(list(best_x)))
        baseline = _design_result(cfg, plant.evaluate(cfg.baseline)) if cfg.baseline else None
        refs = {k: _design_result(cfg, plant.evaluate(v)) for k, v in cfg.references.items()}
        result = CampaignResult(
            run_dir=run_dir, design_names=names, best=best, baseline=baseline, references=refs,
            evaluations=len(run.records),
            failed=[{k: r[k] for k in ("index", "iteration", "particle", "design", "status",
                                       "reason")} for r in run.records if r["status"] != "ok"],
            seed=cfg.run.seed, config=cfg.to_dict(), fmu=run.fmu, versions=versions(),
            history=run.history, wall_time=run.elapsed)
        _write_outputs(result, run, plant, run_dir)
    finally:
        plant.close()
    return result


def _write_outputs(result: CampaignResult, run: _Run, plant, run_dir: Path) -> None:
    names = result.design_names
    metric_names = list(dict.fromkeys(n for r in run.records for n in r["metrics"]))
    write_csv(run_dir / "evaluations.csv",
              ["index", "iteration", "particle", *names, *metric_names, "objective", "status",
               "reason"],
              ([r["index"], r["iteration"], r["particle"], *[r["design"][n] for n in names],
                *[r["metrics"].get(n, "") for n in metric_names], r["objective"], r["status"],
                r["reason"]] for r in run.records))
    write_csv(run_dir / "history.csv", ["iteration", "evaluations", "best", "mean", "spread",
                                        "failed"],
              ([h[k] for k in ("iteration", "evaluations", "best", "mean", "spread", "failed")]
               for h in run.history))
    write_json(run_dir / "result.json", result.to_dict())
    refs = {label(k): v.objective for k, v in result.references.items()
            if math.isfinite(v.objective)}
    plot_convergence(run.history, run_dir / "convergence.png", refs)
    _plot_responses(result, plant, run_dir)
    (run_dir / "report.md").write_text(report_markdown(result))


def _plot_responses(result: CampaignResult, plant, run_dir: Path) -> None:
    """Paper Figs. 2 and 3: accelerations and displacements, un-optimized vs optimized."""
    variables = plant.info.variables
    designs = {}
    if result.baseline is not None:
        designs["un-optimized"] = result.baseline.design
    designs.update({label(k): v.design for k, v in result.references.items()})
    designs["optimized (this run)"] = result.best.design
    figures = [("accelerations.png", "Seat and body acceleration",
                [("a_p", "seat acc. (m/s²)"), ("a_v", "body acc. (m/s²)")]),
               ("displacements.png", "Seat and body displacement",
                [("x_p", "seat disp. (m)"), ("x_v", "body disp. (m)"),
                 ("theta", "pitch (rad)")])]
    figures = [(f, t, [(n, text) for n, text in outs if n in variables]) for f, t, outs in figures]
    wanted = [n for _, _, outs in figures for n, _ in outs]
    if not wanted:
        return
    series = {}
    for name, design in designs.items():  # one simulation per design serves every figure
        try:
            series[name] = plant.signals(design, wanted)
        except Exception:  # a failing design simply has no curve
            plant._reinstantiate()
    for filename, title, outputs in figures:
        if outputs:
            plot_signals(series, outputs, run_dir / filename, title)


# -- public API ----------------------------------------------------------------------------

def run(cfg: CampaignConfig, progress: bool = True) -> CampaignResult:
    """Run a whole campaign from scratch; returns its result (also written to its run folder)."""
    fmu_path = resolve_fmu(cfg)
    spec, info = check(cfg, fmu_path)
    # Workers (or the cluster connection) first: a run that cannot start leaves no folder.
    executor = _executor(cfg, spec)
    try:
        run_dir = new_run_dir(cfg)
        swarm = ParticleSwarm(np.array([d.lower for d in cfg.design]),
                              np.array([d.upper for d in cfg.design]), cfg.pso, seed=cfg.run.seed)
        state = _Run(cfg, fmu_identity(fmu_path, info), swarm)
        state.checkpoint(run_dir)
        _iterate(state, executor, run_dir, progress)
    finally:
        executor.close()
    return _finish(state, spec, run_dir)


def resume(run_dir: str | Path, progress: bool = True, workers: int | None = None) -> CampaignResult:
    """Continue an interrupted campaign from its last checkpoint."""
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT
    if not path.exists():
        raise ConfigError(f"run folder {str(run_dir)!r} has no {CHECKPOINT}")
    ck = read_json(path)
    cfg = config_mod.from_dict(ck["config"]).with_overrides(workers=workers)
    fmu_path = Path(ck["fmu"]["path"])
    if not fmu_path.exists():
        fmu_path = resolve_fmu(cfg)
    spec, info = check(cfg, fmu_path)
    fmu = fmu_identity(fmu_path, info)
    if fmu["sha256"] != ck["fmu"]["sha256"]:
        raise ConfigError(f"fmu.path = {str(fmu_path)!r} is not the FMU this run started with "
                          f"(sha256 {fmu['sha256'][:12]} != {ck['fmu']['sha256'][:12]})")
    state = SwarmState.from_json(ck["state"]) if ck["state"] else None
    swarm = ParticleSwarm(np.array([d.lower for d in cfg.design]),
                          np.array([d.upper for d in cfg.design]), cfg.pso, seed=cfg.run.seed,
                          state=state)
    records = _load_records(run_dir, ck["records"])
    run_state = _Run(cfg, ck["fmu"], swarm, records, ck["history"], ck.get("elapsed", 0.0),
                     saved=len(records))
    return _execute(run_state, spec, run_dir, progress)


def _executor(cfg: CampaignConfig, spec: PlantSpec):
    return make_executor(spec, cfg.run.executor, cfg.run.workers, cfg.run.scheduler)


def _execute(state: _Run, spec: PlantSpec, run_dir: Path, progress: bool) -> CampaignResult:
    if not state.swarm.done:
        executor = _executor(state.cfg, spec)
        try:
            _iterate(state, executor, run_dir, progress)
        finally:
            executor.close()
    return _finish(state, spec, run_dir)
