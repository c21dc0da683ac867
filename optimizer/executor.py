"""Where evaluations run: in this process, in a local process pool, or on a Dask cluster.

Every executor maps a list of designs to a list of :class:`~optimizer.plant.Evaluation`
in the same order, so a campaign's result does not depend on where it ran.
"""
from __future__ import annotations

import atexit
import math
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Protocol, Sequence

from .plant import Evaluation, FmuPlant, PlantSpec


class Executor(Protocol):
    """Evaluates batches of designs; ``close()`` releases workers and FMU instances."""
    workers: int

    def map(self, designs: Sequence[Sequence[float]]) -> list[Evaluation]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """One plant in this process."""

    def __init__(self, spec: PlantSpec):
        self.plant = FmuPlant(spec)
        self.workers = 1

    def map(self, designs):
        return [self.plant.evaluate(list(d)) for d in designs]

    def close(self):
        self.plant.close()


# A pool worker keeps its plant between tasks: the FMU is extracted and instantiated once
# per worker process, which is what makes an evaluation cost one simulation and no more.
_worker_plant: FmuPlant | None = None


def _init_worker(spec: PlantSpec) -> None:
    global _worker_plant
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _worker_plant = FmuPlant(spec)
    # Free the instance and delete the extracted FMU when the worker exits.
    atexit.register(_worker_plant.close)


def _evaluate_chunk(designs: list[list[float]]) -> list[Evaluation]:
    return [_worker_plant.evaluate(d) for d in designs]


#: Chunks per worker and batch: balances load against per-task overhead.
CHUNKS_PER_WORKER = 2


def _warm(_: int) -> int:
    return os.getpid()


class PoolExecutor:
    """A pool of worker processes (spawned: a forked child of a process that already runs
    an embedded-Python FMU would inherit its interpreter state without its threads)."""

    def __init__(self, spec: PlantSpec, workers: int):
        self.workers = workers
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                         initializer=_init_worker, initargs=(spec,))
        # Start every worker now, so start-up cost is not charged to the first iteration.
        list(self._pool.map(_warm, range(workers)))

    def map(self, designs):
        designs = [list(map(float, d)) for d in designs]
        # A few chunks per worker: small scheduling overhead, balanced load.
        size = max(1, math.ceil(len(designs) / (self.workers * CHUNKS_PER_WORKER)))
        chunks = [designs[i:i + size] for i in range(0, len(designs), size)]
        out: list[Evaluation] = []
        for part in self._pool.map(_evaluate_chunk, chunks):
            out.extend(part)
        return out

    def close(self):
        self._pool.shutdown(wait=True, cancel_futures=True)


def default_workers() -> int:
    """One worker per CPU core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def make_executor(spec: PlantSpec, kind: str = "local", workers: int = 0,
                  scheduler: str = "") -> Executor:
    """The executor a run config asks for (``workers = 0``: one per core)."""
    workers = workers or default_workers()
    if kind == "dask" or scheduler:
        from .dask_executor import DaskExecutor
        return DaskExecutor(spec, scheduler=scheduler, workers=workers)
    if kind == "serial" or workers == 1:
        return SerialExecutor(spec)
    return PoolExecutor(spec, workers)
