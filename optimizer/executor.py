"""Where evaluations run: worker processes on this machine, or a Dask cluster.

Every executor maps a list of designs to a list of :class:`~optimizer.plant.Evaluation`
in the same order, so a study's result does not depend on where it ran.

The local :class:`WorkerPool` (``workers = 1`` too) supervises its worker processes
(:mod:`optimizer.worker`): a worker that dies (an FMU that segfaults or calls ``_exit``)
costs that design one retry in a fresh worker, then the design is scored as failed,
``worker died: signal 11``; a design that runs past the time limit has its worker killed
and, once a longer try has run out too (:class:`TimeLimit`), is recorded as ``timeout
after N s``. The worker is replaced and the map goes on.
"""
from __future__ import annotations

import math
import mmap
import os
import shutil
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field, replace
from multiprocessing import connection
from pathlib import Path
from typing import Sequence

from . import datafiles, worker
from .errors import ExecutorLost
from .plant import Evaluation, PlantError, PlantSpec


class Executor:
    """Evaluates batches of designs, each in one condition of the plant spec (a scenario;
    ``conditions`` omitted: condition 0 for all), and returns their evaluations in order.
    The front every executor shares: :meth:`map` takes the designs as floats and the
    conditions as indices and hands them to the executor's own :meth:`_map`, which cuts
    them into chunks of :meth:`chunk_size`; :meth:`local` is this machine's pool for the
    final simulations and the figures' signals; :meth:`close` releases workers and FMU
    instances."""
    workers: int
    #: Chunks per worker and batch: balances load against per-task overhead.
    CHUNKS_PER_WORKER = 2

    def map(self, designs: Sequence[Sequence[float]],
            conditions: Sequence[int] | None = None) -> list[Evaluation]:
        """Evaluate ``designs`` (in order), design ``i`` in condition ``conditions[i]``
        (default 0); a failure is a failed evaluation, never an exception."""
        designs = [list(map(float, d)) for d in designs]
        conditions = [0] * len(designs) if conditions is None else [int(c) for c in conditions]
        return self._map(designs, conditions)

    def chunk_size(self, n: int, workers: int) -> int:
        """Designs per chunk when ``n`` of them go to ``workers`` workers."""
        return max(1, math.ceil(n / (workers * self.CHUNKS_PER_WORKER)))

    def _map(self, designs: list[list[float]], conditions: list[int]) -> list[Evaluation]:
        raise NotImplementedError

    def local(self) -> "WorkerPool":
        """Worker processes on this machine (the final simulations run there, and the
        figures' signals are sampled there, whatever ran the study)."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


@dataclass
class TimeLimit:
    """Seconds one evaluation may take: fixed (``run.time_limit``), or derived per condition
    (scenario) from the measured cost of its warm evaluations,
    ``max(FLOOR, FACTOR x their median)``.

    A derived limit never applies to a worker's first evaluation in a condition (numba
    compiling the kernel on a cold cache, the FMU reading a long road file): those, and
    every evaluation of a condition not measured yet, may take ``START``. Nor does it
    score a design at once: a design past it is tried again (in a fresh worker) with
    ``RETRY`` times the limit, and only then recorded as a timeout. A fixed limit is the
    user's: it applies to every evaluation as given.
    """
    seconds: float = 0.0          # fixed; 0: derived
    source: str = "run.time_limit"
    derived: dict[int, float] = field(default_factory=dict)
    samples: dict[int, list[float]] = field(default_factory=dict)

    START = 120.0     # a cold evaluation, or a condition not measured yet
    FLOOR = 10.0      # a shared, loaded machine must not time out a millisecond evaluation
    FACTOR = 100.0
    SAMPLES = 10
    RETRY = 10.0

    @classmethod
    def create(cls, configured: float, stored: dict | None = None) -> "TimeLimit":
        """From the config (``0``: derive). A derived limit is derived again in every
        process that evaluates (``stored``, a run's provenance, is not reused: the first
        evaluations after a resume are cold again)."""
        if configured:
            return cls(float(configured), "run.time_limit")
        return cls(0.0, "")

    @property
    def fixed(self) -> bool:
        return bool(self.seconds)

    def limit(self, condition: int = 0, cold: bool = False, retry: bool = False) -> float:
        """The limit of one evaluation in ``condition``: ``cold``, the worker's first in it;
        ``retry``, the design's second try after a timeout."""
        if self.seconds:
            return self.seconds
        if condition not in self.derived:
            return self.START
        seconds = self.derived[condition] * (self.RETRY if retry else 1.0)
        return max(seconds, self.START) if cold else seconds

    @property
    def current(self) -> float:
        """The largest limit in force (``START`` until one is derived)."""
        return self.seconds or max(self.derived.values(), default=self.START)

    def observe(self, seconds: float, condition: int = 0) -> None:
        """Count one warm evaluation's cost towards the derived limit of ``condition``."""
        if self.seconds or condition in self.derived:
            return
        samples = self.samples.setdefault(condition, [])
        samples.append(seconds)
        if len(samples) >= self.SAMPLES:
            med = statistics.median(samples)
            self.derived[condition] = max(self.FLOOR, self.FACTOR * med)
            self.source = (f"derived per scenario: max({self.FLOOR:g} s, {self.FACTOR:g} x the "
                           f"median of its first {self.SAMPLES} warm evaluations), a worker's "
                           f"first evaluation in a scenario up to {self.START:g} s, a timeout "
                           f"tried again with {self.RETRY:g} x the limit")
            del self.samples[condition]

    def to_dict(self) -> dict:
        """As the run's provenance records it (``seconds = 0``: derived, see ``derived``)."""
        out = {"seconds": self.seconds, "source": self.source}
        if self.derived:
            out["derived"] = {str(c): v for c, v in sorted(self.derived.items())}
        return out


def _death(process) -> str:
    code = process.returncode
    if code is None:
        return "worker died"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = "?"
        return f"worker died: signal {-code} ({name})"
    return f"worker died: exit code {code}"


#: Extraction folders of every worker live in one folder per study process, named after
#: its pid, so that a study killed with SIGKILL can have its litter swept by the next one.
WORKDIR_PREFIX = "optimizer-"


def sweep_workdirs() -> None:
    """Remove the worker folders of study processes that no longer exist."""
    for d in Path(tempfile.gettempdir()).glob(f"{WORKDIR_PREFIX}*-*"):
        try:
            pid = int(d.name[len(WORKDIR_PREFIX):].split("-")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except (ValueError, PermissionError, OSError):
            continue


class _Worker:
    """One worker (:func:`optimizer.worker.main`), talking over a socket pair. A plain
    subprocess, not multiprocessing: no fork of a process that may run an embedded-Python FMU,
    no re-import of the caller's ``__main__``, and allowed inside a daemonic Dask worker."""

    def __init__(self, spec: PlantSpec, progress: str):
        # The worker counts the evaluations it has started in this 8-byte file: on a crash or
        # a timeout it says which design was running, without a message per evaluation.
        with open(progress, "wb") as f:
            f.write(bytes(8))
        with open(progress, "r+b") as f:
            self._progress = mmap.mmap(f.fileno(), 8)
        mine, theirs = socket.socketpair()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [_PACKAGE_ROOT] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
        with theirs:
            self.process = subprocess.Popen(
                [sys.executable, "-c", _WORKER_MAIN, str(theirs.fileno()), str(os.getpid()),
                 progress],
                pass_fds=[theirs.fileno()], env=env, stdin=subprocess.DEVNULL,
                # Its own process group: a terminal's Ctrl-C goes to the study alone (a
                # worker still importing would print a KeyboardInterrupt traceback).
                process_group=0)
        self.conn = connection.Connection(mine.detach())
        self.conn.send(spec)
        self.inflight: list[int] = []
        self.done = 0           # evaluations finished before the chunk in flight
        self.seen = (0, 0.0)    # (started count, when it was first seen)
        #: Conditions this worker has finished an evaluation in (its later ones are warm),
        #: and those whose first (cold) cost it has reported.
        self.warm: set[int] = set()
        self.reported: set[int] = set()

    def started(self) -> int:
        """Evaluations of the chunk in flight that the worker has started."""
        return struct.unpack_from("q", self._progress, 0)[0] - self.done

    def alive(self) -> bool:
        return self.process.poll() is None

    def join(self, timeout: float) -> None:
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            pass

    def kill(self) -> None:
        if self.alive():
            self.process.kill()
        self.join(5)
        self.conn.close()
        self._progress.close()


_PACKAGE_ROOT = str(Path(__file__).resolve().parents[1])
_WORKER_MAIN = "import sys; from optimizer.worker import main; main(sys.argv[1:])"


class WorkerPool(Executor):
    """Worker processes, each keeping one FMU plant between tasks."""

    #: Seconds a worker may take to start and load the FMU.
    START_LIMIT = 120.0
    #: Attempts of a design whose worker died (an outside kill should not fail a design).
    ATTEMPTS = 2
    #: Seconds between looks at the progress of a chunk still running.
    TICK = 0.5

    def __init__(self, spec: PlantSpec, workers: int, limit: TimeLimit | None = None,
                 contents: dict[str, bytes] | None = None):
        """``contents``: the data files' bytes by path, if they came from elsewhere (Dask)."""
        sweep_workdirs()
        self._dir = tempfile.mkdtemp(prefix=f"{WORKDIR_PREFIX}{os.getpid()}-")
        self.limit = limit or TimeLimit.create(0.0)
        self.workers = workers
        self._pool: list[_Worker] = []
        try:
            # The workers read copies of the data files: a file replaced during the study
            # cannot change what they simulate.
            self.spec, self._origin = datafiles.pin(replace(spec, workdir=self._dir), self._dir,
                                                    contents)
            started = [self._new() for _ in range(workers)]
            self._pool = started
            for w in started:
                self._ready(w)
        except BaseException:
            self.close()
            raise

    def _ready(self, w: _Worker) -> None:
        """Wait for a new worker's ``ready`` (a PlantError if it cannot load the FMU)."""
        where = f"fmu.path = {self.spec.fmu_path!r}"
        if not w.conn.poll(self.START_LIMIT):
            w.kill()
            raise PlantError(f"{where}: a worker did not load the FMU within "
                             f"{self.START_LIMIT:g} s")
        try:
            msg = w.conn.recv()
        except (EOFError, OSError):
            w.join(5)
            raise PlantError(f"{where}: the {_death(w.process)} while loading the FMU") from None
        if msg[0] == "init_error":
            raise PlantError(msg[1])

    def _new(self) -> _Worker:
        self._count = getattr(self, "_count", 0) + 1
        return _Worker(self.spec, os.path.join(self._dir, f"progress-{self._count}"))

    def _replace(self, w: _Worker) -> _Worker:
        w.kill()
        fresh = self._new()
        self._pool[self._pool.index(w)] = fresh
        self._ready(fresh)
        return fresh

    def _send(self, w: _Worker, msg) -> _Worker:
        """Send ``msg`` to ``w``, or to its replacement if ``w`` died while idle."""
        try:
            w.conn.send(msg)
            return w
        except OSError:
            fresh = self._replace(w)
            fresh.conn.send(msg)
            return fresh

    def local(self) -> "WorkerPool":
        return self

    def _map(self, designs: list[list[float]], conditions: list[int]) -> list[Evaluation]:
        """Crashes and timeouts become failed evaluations (a worker that died is replaced)."""
        results: list[Evaluation | None] = [None] * len(designs)
        attempts = [0] * len(designs)
        timeouts = [0] * len(designs)
        pending = deque(range(len(designs)))
        size = self.chunk_size(len(designs), self.workers)

        def fail(w: _Worker, status: str, reason: str, retry: bool) -> None:
            """The chunk in flight ends: its running design is retried or recorded as
            failed, the rest (finished ones included: their results went with the worker)
            go back to the queue, and the worker is replaced."""
            k = min(max(w.started(), 1), len(w.inflight)) - 1
            i = w.inflight[k]
            if status == "timeout":
                timeouts[i] += 1  # a derived limit gives a second, longer try
                retry = not self.limit.fixed and timeouts[i] < 2
            else:
                attempts[i] += 1
                retry = retry and attempts[i] < self.ATTEMPTS
            if retry:
                pending.appendleft(i)
            else:
                results[i] = worker.failed(self.spec, designs[i], status, reason)
            pending.extendleft(reversed(w.inflight[:k] + w.inflight[k + 1:]))
            w.inflight = []
            self._replace(w)

        while pending or any(w.inflight for w in self._pool):
            now = time.monotonic()
            for w in list(self._pool):
                if not w.inflight and pending:
                    chunk = [pending.popleft() for _ in range(min(size, len(pending)))]
                    w = self._send(w, ("evaluate", [(i, designs[i], conditions[i]) for i in chunk]))
                    w.inflight = chunk
                    w.seen = (0, now)
            busy = [w for w in self._pool if w.inflight]

            def limit_of(w: _Worker) -> float:
                """The limit of the design ``w`` is running."""
                i = w.inflight[min(max(w.started(), 1), len(w.inflight)) - 1]
                c = conditions[i]
                return self.limit.limit(c, cold=c not in w.warm, retry=timeouts[i] > 0)
            # Wake for results, a death (EOF), or to look at the progress of long chunks.
            wait = max(0.0, min(min(w.seen[1] + limit_of(w) for w in busy) - now, self.TICK))
            connection.wait([w.conn for w in busy], wait)
            now = time.monotonic()
            for w in busy:
                dead = False
                try:
                    if w.conn.poll():
                        _, done = w.conn.recv()
                        for i, ev, seconds in done:
                            results[i] = ev
                            c = conditions[i]
                            if c in w.reported:  # warm: counts towards the derived limit
                                self.limit.observe(seconds, c)
                            w.reported.add(c)
                            w.warm.add(c)
                        w.done += len(w.inflight)
                        w.inflight = []
                        continue
                except (EOFError, OSError):  # the worker is gone
                    dead = True
                if dead or not w.alive():
                    w.join(5)
                    fail(w, "worker_died", _death(w.process), retry=True)
                    continue
                started = w.started()
                if started != w.seen[0]:
                    # the designs before the one now running have finished
                    w.warm.update(conditions[j] for j in w.inflight[:max(started - 1, 0)])
                    w.seen = (started, now)
                elif now - w.seen[1] > (limit := limit_of(w)):
                    fail(w, "timeout", f"timeout after {limit:g} s", retry=False)
        return [self._named(ev) for ev in results]  # type: ignore[arg-type]

    def _named(self, ev: Evaluation) -> Evaluation:
        """``ev`` naming the data files as the config does, not their pinned copies."""
        if not self._origin or not (ev.reason or ev.warnings):
            return ev

        def named(text: str) -> str:
            for copy, path in self._origin.items():
                text = text.replace(copy, path)
            return text
        return replace(ev, reason=named(ev.reason), warnings=tuple(map(named, ev.warnings)))

    def signals(self, design: dict[str, float], outputs: list[str],
                condition: int = 0) -> dict | None:
        """Time series of ``outputs`` for one design in condition ``condition`` (``None`` if
        it fails, dies or hangs)."""
        return self.signals_each([(design, outputs, condition)])[0]

    def signals_each(self, requests: Sequence[tuple[dict[str, float], list[str], int]],
                     every: int = 1) -> list[dict | None]:
        """:meth:`signals` of each ``(design, outputs, condition)``, in order, one request
        per idle worker at a time (``None`` for one that fails, dies or hangs), sampled
        every ``every`` output intervals."""
        results: list[dict | None] = [None] * len(requests)
        pending = deque(range(len(requests)))
        busy: dict[int, tuple[_Worker, float]] = {}  # request -> (worker, deadline)
        while pending or busy:
            for w in list(self._pool):
                if pending and all(w is not b for b, _ in busy.values()):
                    i = pending.popleft()
                    design, outputs, c = requests[i]
                    w = self._send(w, ("signals", i, design, list(outputs), c, every))
                    # Sampling makes many FMI calls per evaluation: a looser limit.
                    busy[i] = (w, time.monotonic()
                               + 10 * self.limit.limit(c, cold=c not in w.warm))
            connection.wait([w.conn for w, _ in busy.values()],
                            max(0.0, min(d for _, d in busy.values()) - time.monotonic()))
            for i, (w, deadline) in list(busy.items()):
                try:
                    if w.conn.poll():
                        results[i] = w.conn.recv()[2]
                        del busy[i]
                        continue
                except (EOFError, OSError):  # the worker is gone
                    pass
                else:
                    if w.alive() and time.monotonic() <= deadline:
                        continue
                w.join(5)
                self._replace(w)
                del busy[i]
        return results

    def close(self) -> None:
        """Stop idle workers, kill busy ones (a hung FMU must not delay Ctrl-C)."""
        for w in self._pool:
            try:
                if w.inflight or not w.alive():
                    w.process.kill()
                else:
                    w.conn.send(("stop",))
            except (OSError, ValueError):
                pass
        deadline = time.monotonic() + 2.0
        for w in self._pool:
            w.join(max(0.0, deadline - time.monotonic()))
            w.kill()
        self._pool = []
        shutil.rmtree(self._dir, ignore_errors=True)


def default_workers() -> int:
    """One worker per CPU core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def make_executor(spec: PlantSpec, kind: str = "local", workers: int = 0, scheduler: str = "",
                  limit: TimeLimit | None = None,
                  tls: tuple[str, str, str] = ("", "", "")) -> Executor:
    """The executor a run config asks for (``workers = 0``: one per core; ``serial``: one;
    ``tls``: CA file, certificate, key for Dask over TLS)."""
    if kind == "dask" or scheduler:
        from .dask_executor import DaskExecutor
        return DaskExecutor(spec, scheduler=scheduler, workers=workers or default_workers(),
                            limit=limit, tls=tls)
    if kind == "serial":
        workers = 1
    return WorkerPool(spec, workers or default_workers(), limit)
