"""The four study kinds behind one protocol, so that one loop runs them all.

Each kind wraps its algorithm (:mod:`pso`, :mod:`pareto`, :mod:`sensitivity`,
:mod:`sweep`): ``ask()`` gives the next batch of designs, ``tell(scored)`` takes them
scored by the :class:`~optimizer.problem.Problem` and returns the batch's history row,
``state()`` is the JSON a checkpoint stores, and ``restore`` continues a run by replaying
the study from its seed with the committed records (:func:`replay`: every record checked
against what the study asks), then checks the result against that state: a run folder is
data, and no algorithm is ever unpickled from it. The loop in :mod:`campaign` knows nothing
else about them.
"""
from __future__ import annotations

import json
import math
from itertools import islice
from typing import Iterable, Protocol, Sequence

import numpy as np

from .problem import Problem, Scored

KINDS = ("pso", "pareto", "sensitivity", "sweep")


class Study(Protocol):
    kind: str
    #: The batch's name in records and tables (``iteration``, ``generation``, ``batch``).
    step_name: str
    member_name: str
    history_columns: tuple[str, ...]
    #: History values the progress bar shows.
    progress_keys: tuple[str, ...]

    @property
    def done(self) -> bool: ...

    @property
    def step(self) -> int: ...

    @property
    def total(self) -> int: ...

    @property
    def batch_size(self) -> int:
        """The most designs one :meth:`ask` gives (more workers than that would idle)."""

    def ask(self) -> np.ndarray: ...

    def tell(self, scored: list[Scored], evaluations: int) -> dict: ...

    def state(self) -> dict | None: ...

    def restore(self, records: Iterable[dict], problem: Problem,
                history: Sequence[dict] = ()) -> None:
        """Continue from the committed records: the study is replayed from its seed, each
        recorded batch checked against what it asks and told again (:func:`replay`), and
        the result checked against :meth:`state` (given at construction)."""

    def noted(self) -> list[list[float]]:
        """The designs the result names (the optimum, the front), re-simulated at the end."""

    def conclude(self, result, noted: list, problem: Problem) -> None:
        """Fill the kind's part of ``result`` (a CampaignResult) from the re-simulated
        ``noted`` designs (DesignResults)."""


def _finite_mean(f: np.ndarray) -> float:
    finite = f[np.isfinite(f)]
    return float(finite.mean()) if finite.size else math.inf


class Damaged(ValueError):
    """The committed records are not what the study, replayed from its seed, asks and
    scores: a record was edited, forged, or belongs to another run."""


_STATUSES = ("ok", "fmu_error", "nonfinite", "worker_died", "timeout")


def _number(x, where: str) -> float:
    """A recorded value: a JSON number, or "inf"/"-inf"/"nan" as :func:`results.jsonable`
    writes them."""
    if isinstance(x, bool) or not isinstance(x, (int, float, str)):
        raise Damaged(f"{where} = {x!r} is not a number")
    if isinstance(x, str) and x not in ("inf", "-inf", "nan"):
        raise Damaged(f"{where} = {x!r} is not a number")
    return float(x)


def _rescored(r, x: np.ndarray, names: Sequence[str], problem: Problem, where: str) -> Scored:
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
    metrics = {str(k): _number(v, f"{where}.metrics.{k}") for k, v in r["metrics"].items()}
    if r["status"] == "ok" and set(problem.metric_keys) - set(metrics):
        raise Damaged(f"{where}: an ok evaluation without "
                      f"{sorted(set(problem.metric_keys) - set(metrics))[0]!r}")
    s = problem.rescore({n: float(v) for n, v in zip(names, x)}, metrics, r["status"],
                        r["reason"])
    recorded = _number(r.get("objective"), f"{where}.objective")
    if not (recorded == s.objective or (math.isnan(recorded) and math.isnan(s.objective))):
        raise Damaged(f"{where}: objective {recorded!r} is not what its metrics give "
                      f"({s.objective!r})")
    return s


def _canonical(row: dict) -> str:
    from .results import jsonable
    return json.dumps(jsonable(row), sort_keys=True)


def replay(study: "Study", records: Iterable[dict], problem: Problem, names: Sequence[str],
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
            if step >= len(history) or _canonical(row) != _canonical(history[step]):
                raise Damaged(f"history row {step} is not what its records give")
        told += len(x)
        step += 1
    if history is not None and step != len(history):
        raise Damaged(f"{len(history)} history rows for {step} batches of records")
    return told


class PsoStudy:
    """The paper's campaign: one objective F, the paper's PSO."""
    kind, step_name, member_name = "pso", "iteration", "particle"
    history_columns = ("iteration", "evaluations", "best", "mean", "spread", "failed")
    progress_keys = ("best",)

    def __init__(self, lower, upper, settings, seed: int, state: dict | None = None):
        from .pso import ParticleSwarm
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.swarm = ParticleSwarm(self.lower, self.upper, settings, seed=seed)
        self.settings = settings
        self._stored = state

    @property
    def done(self) -> bool:
        return self.swarm.done

    @property
    def step(self) -> int:
        s = self.swarm.state
        return 0 if s is None else s.k + int(s.evaluated)

    @property
    def total(self) -> int:
        return self.settings.iterations + 1

    @property
    def batch_size(self) -> int:
        return self.settings.swarm_size

    def ask(self) -> np.ndarray:
        self._x = self.swarm.ask()
        return self._x

    def tell(self, scored: list[Scored], evaluations: int) -> dict:
        f = np.array([s.objective for s in scored])
        k = self.swarm.state.k
        if self.settings.constraint_handling == "feasibility":
            self.swarm.tell(f, np.array([s.violation for s in scored]))
        else:
            self.swarm.tell(f)
        return {"iteration": k, "evaluations": evaluations, "best": self.swarm.state.gbest_f,
                "mean": _finite_mean(f),
                "spread": float(np.mean(np.std(self._x, axis=0) / (self.upper - self.lower))),
                "failed": int(np.sum(~np.isfinite(f)))}

    def state(self) -> dict | None:
        return self.swarm.state.to_json() if self.swarm.state else None

    def restore(self, records: Iterable[dict], problem: Problem,
                history: Sequence[dict] | None = None) -> None:
        """Replay the swarm from its seed (positions asked, objectives from the recorded
        metrics); its state must then be the checkpoint's."""
        replay(self, records, problem, self.names, history)
        if _canonical(self.state() or {}) != _canonical(self._stored or {}):
            raise Damaged("the swarm's state is not what its records give")

    def noted(self) -> list[list[float]]:
        return [list(self.swarm.state.gbest_x)]

    def conclude(self, result, noted: list, problem: Problem) -> None:
        result.best = noted[0]


class ParetoStudy:
    """2 or 3 objectives (the weighted terms) and the constraints: NSGA-II's front."""
    kind, step_name, member_name = "pareto", "generation", "individual"
    history_columns = ("generation", "evaluations", "front", "hypervolume", "failed")
    progress_keys = ("front", "hypervolume")

    def __init__(self, lower, upper, n_obj: int, n_constr: int, settings, seed: int,
                 state: dict | None = None):
        from .pareto import ParetoSearch
        self.settings = settings
        self.search = ParetoSearch(lower, upper, n_obj, n_constr, settings, seed=seed)
        self.reference = tuple(settings.reference)
        self._stored = state

    @property
    def done(self) -> bool:
        return self.search.done

    @property
    def step(self) -> int:
        return self.search.generation

    @property
    def total(self) -> int:
        return self.settings.generations

    @property
    def batch_size(self) -> int:
        return self.settings.population

    def ask(self) -> np.ndarray:
        return self.search.ask()

    def tell(self, scored: list[Scored], evaluations: int) -> dict:
        from .pareto import hypervolume
        F = np.array([s.objectives for s in scored], dtype=float)
        G = np.array([s.constraints for s in scored], dtype=float).reshape(len(scored), -1)
        self.search.tell(F, G if G.shape[1] else None)
        _, front = self.search.front()
        if not self.reference and len(front):
            self.reference = _reference(front)
        hv = hypervolume(front, self.reference) if self.reference else 0.0
        return {"generation": self.search.generation - 1, "evaluations": evaluations,
                "front": len(front), "hypervolume": hv,
                "failed": int(sum(not s.ok for s in scored))}

    def state(self) -> dict | None:
        """What a checkpoint holds: data only (pymoo's algorithm is rebuilt by replaying the
        records, :meth:`restore`)."""
        return {"generations": self.search.generation, "reference": list(self.reference),
                "front": len(self.search.front()[0])}

    def restore(self, records: Iterable[dict], problem: Problem,
                history: Sequence[dict] | None = None) -> None:
        """Replay NSGA-II from its seed: each generation asked again, checked against the
        records and told their recorded scores (pymoo's randomness is its seeded Generator,
        so the replayed search is the one that ran)."""
        replay(self, records, problem, self.names, history)
        if _canonical(self.state()) != _canonical(self._stored or self.state()):
            raise Damaged("the search's state is not what its records give")

    def noted(self) -> list[list[float]]:
        return [list(x) for x in self.search.front()[0]]

    def conclude(self, result, noted: list, problem: Problem) -> None:
        from .pareto import knee
        result.front = noted
        result.knee = knee([d.objectives for d in noted]) if noted else None
        result.hypervolume_reference = list(self.reference)


def _reference(F: np.ndarray) -> tuple[float, ...]:
    """The worst value of each objective plus a tenth of its spread (or of its size, if the
    front is one point in it): every front point then adds volume."""
    worst, best = F.max(axis=0), F.min(axis=0)
    pad = np.where(worst > best, 0.1 * (worst - best), 0.1 * np.maximum(np.abs(worst), 1e-12))
    return tuple(float(x) for x in worst + pad)


class _Batched:
    """Sensitivity and sweeps: a fixed sample told in batches, every column of the problem."""
    step_name, member_name = "batch", "sample"
    history_columns = ("batch", "evaluations", "failed")
    progress_keys = ()

    def __init__(self, algorithm, columns: int):
        self.algorithm = algorithm
        self.columns = columns
        self._step = 0

    @property
    def done(self) -> bool:
        return self.algorithm.done

    @property
    def step(self) -> int:
        return self._step

    @property
    def total(self) -> int:
        return math.ceil(len(self.algorithm.X) / self.algorithm.settings.batch)

    @property
    def batch_size(self) -> int:
        return min(self.algorithm.settings.batch, len(self.algorithm.X))

    def ask(self) -> np.ndarray:
        return self.algorithm.ask()

    def _tell_rows(self, rows: np.ndarray) -> None:
        self.algorithm.tell(rows.reshape(len(rows), self.columns))
        self._step += 1

    def tell(self, scored: list[Scored], evaluations: int) -> dict:
        rows = np.array([self.problem.vector(s.metrics, s.objective) for s in scored])
        self._tell_rows(rows)
        return {"batch": self._step - 1, "evaluations": evaluations,
                "failed": int(sum(not s.ok for s in scored))}

    def state(self) -> dict | None:
        return {"told": int(sum(len(y) for y in self.algorithm.Y))}

    def restore(self, records: Iterable[dict], problem: Problem,
                history: Sequence[dict] | None = None) -> None:
        """Tell the committed records again, batch by batch, as they were told (each
        checked against the sample's point)."""
        told = replay(self, records, problem, self.names, history)
        if told != (self._stored or {}).get("told", told):
            raise Damaged(f"{told} records, but the checkpoint counts "
                          f"{self._stored.get('told')!r}")

    def noted(self) -> list[list[float]]:
        return []

    def conclude(self, result, noted: list, problem: Problem) -> None:
        """Nothing beyond the table: a sweep's result is its evaluations."""


class SensitivityStudy(_Batched):
    """Sobol indices (SALib) of every column of the problem to every design variable."""
    kind = "sensitivity"

    def __init__(self, names, lower, upper, settings, seed: int, problem: Problem):
        from .sensitivity import SobolStudy
        super().__init__(SobolStudy(names, lower, upper, settings, seed=seed),
                         len(problem.columns))
        self.problem = problem

    def conclude(self, result, noted: list, problem: Problem) -> None:
        result.sensitivity = dict(zip(problem.columns, self.algorithm.analyze()))


class SweepStudy(_Batched):
    """A design of experiments: every column of the problem at every point."""
    kind, member_name = "sweep", "point"

    def __init__(self, lower, upper, settings, seed: int, problem: Problem):
        from .sweep import Sweep
        super().__init__(Sweep(lower, upper, settings, seed=seed), len(problem.columns))
        self.problem = problem

    def noted(self) -> list[list[float]]:
        """The best point: the lowest F among the points where every constraint holds
        (among all points if none does); none if every point failed."""
        table = self.algorithm.table()
        if not len(table):
            return []
        d = self.algorithm.X.shape[1]
        X, Y = table[:, :d], table[:, d:]
        F = Y[:, -1]
        holds = np.array([self.problem.holds(dict(zip(self.problem.metric_keys, y)))
                          for y in Y], dtype=bool)
        pool = np.flatnonzero(holds & np.isfinite(F))
        if not len(pool):
            pool = np.flatnonzero(np.isfinite(F))
        if not len(pool):
            return []
        return [list(X[pool[np.argmin(F[pool])]])]  # argmin: the first of equal values

    def conclude(self, result, noted: list, problem: Problem) -> None:
        result.best = noted[0] if noted else None


#: The libraries each kind needs beyond the paper campaign's (``pip install ".[studies]"``).
NEEDS = {"pareto": ("pymoo",), "sensitivity": ("SALib", "scipy"), "sweep": ("scipy",)}


def require(kind: str) -> None:
    """Raise :class:`~optimizer.config.ConfigError` (one line) if a library the study
    ``kind`` needs is not installed: they are the optional ``studies`` extra."""
    import importlib.util
    from .config import ConfigError
    for module in NEEDS.get(kind, ()):
        if importlib.util.find_spec(module) is None:
            raise ConfigError(f"study.kind = {kind!r} needs {module}, which is not installed: "
                              f"pip install 'halfcar-pso[studies]' (or \".[studies]\" in a "
                              f"clone)")


def make(kind: str, names: Sequence[str], lower, upper, settings, seed: int, problem: Problem,
         state: dict | None = None) -> Study:
    """The study of ``kind`` (``settings``: that kind's settings), fresh or from ``state``
    (then :meth:`restore` it with the committed records)."""
    if kind == "pso":
        study = PsoStudy(lower, upper, settings, seed, state)
    elif kind == "pareto":
        study = ParetoStudy(lower, upper, len(problem.objective.terms),
                            len(problem.objective.constraints), settings, seed, state)
    elif kind == "sensitivity":
        study = SensitivityStudy(names, lower, upper, settings, seed, problem)
    elif kind == "sweep":
        study = SweepStudy(lower, upper, settings, seed, problem)
    else:
        raise ValueError(f"study.kind = {kind!r} must be one of {', '.join(KINDS)}")
    study.names = tuple(names)
    if kind in ("sensitivity", "sweep"):
        study._stored = state
    return study
