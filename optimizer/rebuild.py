"""``python -m optimizer report RUN_DIR``: report.md, the PNGs and report.html again, from
the run folder alone.

Nothing is simulated and no FMU is loaded: the study is replayed from its seed with the
committed records (as a resume does, every record checked), its result is rebuilt from the
designs of note that result.json holds (each rescored from its recorded metrics), and
that result must then be result.json, key for key; the figures' time histories are the
ones the run recorded (signals.json). A folder whose run has not finished is refused with
the command that finishes it; a damaged one with what is wrong.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

from . import config as config_mod
from . import histories, kinds, outputs
from .store import CHECKPOINT, CampaignResult, RunFolderError, RunStore, open_file
from .trial import Trial

RESULT = "result.json"
#: The largest result.json read (a 200-design front: about a megabyte).
RESULT_MAX = 256 << 20


def report(run_dir: str | Path) -> CampaignResult:
    """Rewrite the human-readable files of a finished run folder; returns its result."""
    store, ck = RunStore.open(run_dir)
    where = f"run folder {str(run_dir)!r}"
    try:
        try:
            cfg = config_mod.from_dict(ck["config"])
        except config_mod.ConfigError as e:
            raise RunFolderError(f"{where}: its config is refused: {e}") from None
        except KeyError as e:
            raise RunFolderError(f"{where} is damaged: {CHECKPOINT} lacks {e}") from None
        kinds.get(cfg.study.kind).require()
        from .campaign import restored
        study, history = restored(cfg, ck.get("state"), store, ck, where)
        data = _result_json(store, where, done=study.done)
        problem = cfg.problem()
        try:
            result = _result(cfg, problem, study, store, history, data)
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise RunFolderError(f"{where} is damaged: {RESULT} is not this run's result "
                                 f"({type(e).__name__}: {e})") from None
        try:
            series = histories.read(store.run_dir)
            study.load_histories(store.run_dir)
        except histories.HistoriesError as e:
            raise RunFolderError(f"{where} is damaged: {e}") from None
        trials = store.trials(problem.metric_key)
        outputs.write_report(result, cfg, problem, series, store.run_dir, trials,
                             record_series=False)
        return result
    finally:
        store.close()


def _result_json(store: RunStore, where: str, done: bool) -> dict:
    path = store.run_dir / RESULT
    unfinished = (f"{where} holds an unfinished run (no {RESULT}): finish it first with "
                  f"python -m optimizer resume {store.run_dir}")
    try:
        fd = open_file(path, os.O_RDONLY, store._damaged)
    except FileNotFoundError:
        raise RunFolderError(unfinished) from None
    if not done:
        os.close(fd)
        raise RunFolderError(unfinished.replace(f" (no {RESULT})", ""))
    with open(fd, "rb") as f:
        raw = f.read(RESULT_MAX + 1)
    if len(raw) > RESULT_MAX:
        raise store._damaged(f"{RESULT} is larger than {RESULT_MAX >> 20} MB")
    try:
        data = json.loads(raw)
    except ValueError:
        raise store._damaged(f"{RESULT} is not readable JSON") from None
    if not isinstance(data, dict):
        raise store._damaged(f"{RESULT} is not a result")
    return data


def _number(x) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, str)):
        raise TypeError(f"{x!r} is not a number")
    return float(x)


def _trial(d: dict, problem, names) -> Trial:
    """A design of note from result.json, scored again from its recorded metrics."""
    design = {n: _number(d["design"][n]) for n in names}
    metrics = {problem.metric_key(str(k)): _number(v) for k, v in d["metrics"].items()}
    extra = {"residuals": tuple(map(_number, d["residuals"]))} if "residuals" in d else {}
    return problem.rescore(design, metrics, d.get("status", "ok"), d.get("reason", ""), **extra)


def _result(cfg, problem, study, store: RunStore, history: list[dict],
            data: dict) -> CampaignResult:
    """The run's result, rebuilt; it must be result.json (else the folder is damaged)."""
    from .campaign import _feasible
    from .kinds.base import canonical
    names = cfg.design_names
    trials = store.trials(problem.metric_key)
    noted = [_trial(d, problem, names) for d in study.noted_from(data)]
    asked = study.noted()
    if [[t.design[n] for n in names] for t in noted] != [list(map(float, x)) for x in asked]:
        raise ValueError("its designs of note are not the ones the study found")
    refs = data["references"]
    if not isinstance(refs, dict) or list(refs) != list(cfg.references):
        raise ValueError("its references are not the config's")
    units = data["units"]
    if not isinstance(units, dict) or not all(isinstance(v, str) for v in units.values()):
        raise TypeError("units is not a table of names")
    wall = _number(data["wall_time"])
    if not math.isfinite(wall):
        raise ValueError(f"wall_time = {wall!r}")
    result = CampaignResult(
        run_dir=store.run_dir, design_names=names, best=None,
        baseline=_trial(data["baseline"], problem, names) if data["baseline"] else None,
        references={k: _trial(v, problem, names) for k, v in refs.items()},
        evaluations=store.records.count,
        failed=[t.failure() for t in trials if not t.ok],
        seed=cfg.run.seed, config=cfg.to_dict(), fmu=data["fmu"], versions=data["versions"],
        history=history, provenance=data["provenance"], study=study, wall_time=wall,
        simulations=store.records.count * problem.simulations_per_design, units=dict(units),
        feasible_evaluations=_feasible(trials, problem))
    study.conclude(result, noted)
    if canonical(result.to_dict()) != canonical(data):
        raise ValueError("it differs from what the run's records and designs of note give")
    return result
