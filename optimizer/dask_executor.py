"""Evaluations on a dask.distributed cluster (an existing scheduler, or a LocalCluster).

The FMU's bytes and the data files' (a road profile) are scattered to the cluster, so workers
need no shared filesystem; each
Dask worker process writes them to a private temp file and keeps one
:class:`~optimizer.executor.WorkerPool` of one child per thread, keyed by the FMU's hash and
the plant spec. The FMU runs in that child, so an FMU that crashes or hangs costs its design
(scored, as on the local executor), never the Dask worker. Designs go out in a few chunks per
worker and come back in order, so a campaign on Dask equals the local one bit for bit. A task
whose Dask worker dies is rerun by the scheduler; if the scattered FMU is lost with the
workers that held it, it is scattered again and the lost chunks are resubmitted.

A Ctrl-C never lands inside distributed's own blocking calls: :func:`_sigint_held` holds it
while one runs and the executor raises it after, cancelling what it had submitted.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from typing import Iterator

from . import datafiles
from .errors import ConfigError, ExecutorLost
from .executor import WORKDIR_PREFIX, Executor, TimeLimit, WorkerPool
from .plant import Evaluation, PlantSpec

# Per Dask worker process: FMU files written from scattered bytes, and one pool per thread.
_files: dict[str, str] = {}
_files_lock = threading.Lock()
_local = threading.local()
_pools: list[WorkerPool] = []  # every thread's pools, closed when the worker process exits
_POLL = 0.1  # s between looks at a held Ctrl-C while chunks run


@atexit.register
def _cleanup() -> None:
    for pool in _pools:
        pool.close()
    for path in _files.values():
        shutil.rmtree(os.path.dirname(path), ignore_errors=True)


class _Held:
    """Whether a SIGINT arrived while held."""
    hit = False


@contextmanager
def _sigint_held() -> Iterator[_Held]:
    """Hold SIGINT in the block and raise KeyboardInterrupt as it ends.

    distributed's ``sync`` (behind every blocking client call) mishandles a KeyboardInterrupt
    raised inside it: if the loop has not yet started the call's coroutine, its cancel
    callback reads an unbound variable and tornado logs a NameError traceback (distributed
    2026.11). The block polls ``held.hit`` to stop early. Off the main thread, or when a
    caller installed its own handler, nothing is changed.
    """
    held = _Held()
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield held
        return

    def hold(signum, frame):
        held.hit = True

    signal.signal(signal.SIGINT, hold)
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if held.hit:
        raise KeyboardInterrupt


def _pool(spec: PlantSpec, fmu_bytes: bytes, digest: str, limit: float,
          files: dict[str, bytes]) -> WorkerPool:
    pools = getattr(_local, "pools", None)
    if pools is None:
        pools = _local.pools = {}
    key = (digest, dataclasses.replace(spec, fmu_path=""), limit)
    pool = pools.get(key)
    if pool is None:
        with _files_lock:
            path = _files.get(digest)
            if path is None:
                # In a folder named like a WorkerPool's, so that the next campaign sweeps it
                # if this Dask worker is killed.
                folder = tempfile.mkdtemp(prefix=f"{WORKDIR_PREFIX}{os.getpid()}-")
                path = os.path.join(folder, f"{digest[:12]}.fmu")
                with open(path, "wb") as f:
                    f.write(fmu_bytes)
                _files[digest] = path
        pool = pools[key] = WorkerPool(dataclasses.replace(spec, fmu_path=path), 1,
                                       TimeLimit.create(limit), contents=files)
        with _files_lock:
            _pools.append(pool)
    return pool


def _evaluate_chunk(payload: tuple, limit: float, designs: list[list[float]],
                    conditions: list[int]) -> list[Evaluation]:
    spec, fmu_bytes, digest, files = payload
    return _pool(spec, fmu_bytes, digest, limit, files).map(designs, conditions)


def security(scheduler: str, tls: tuple[str, str, str]):
    """distributed's ``Security`` for ``scheduler`` from ``tls`` (CA file, certificate, key:
    the ``[run]`` settings), or from dask's own configuration if they are empty. Refuses, in
    one line, a ``tls://`` address without credentials and files that do not load."""
    from distributed.security import Security
    ca, cert, key = tls
    if not (ca or cert or key):
        sec = Security()  # distributed.comm.tls.* of dask's config files or environment
        if scheduler.startswith(("tls://", "wss://")) and not (sec.tls_ca_file and
                                                                 sec.tls_client_cert):
            raise ConfigError(f"run.scheduler = {scheduler!r} needs TLS credentials: set "
                              f"run.tls_ca_file, run.tls_cert and run.tls_key (or --tls-ca-file, "
                              f"--tls-cert, --tls-key)")
        if not scheduler and not sec.tls_ca_file:
            # Our own LocalCluster: a certificate made for it alone (in memory), so that no
            # other user of this machine can connect to its loopback port and run code in
            # its workers. Needs cryptography (in the "dask" extra); without it, plain tcp.
            try:
                return Security.temporary()
            except ImportError:
                return sec
        return sec
    for name, path in (("tls_ca_file", ca), ("tls_cert", cert), ("tls_key", key)):
        if path and not os.path.isfile(path):
            raise ConfigError(f"run.{name} = {path!r} is not a file")
    roles = {f"tls_{role}_{kind}": value for role in ("client", "scheduler", "worker")
             for kind, value in (("cert", cert), ("key", key or None))}
    sec = Security(tls_ca_file=ca, require_encryption=True, **roles)
    import ssl
    try:  # load the files now: a wrong one is a config error, not a failed connection
        sec.get_connection_args("client")
    except (ssl.SSLError, OSError, ValueError) as e:
        raise ConfigError(f"run.tls_cert / run.tls_key / run.tls_ca_file cannot be used: "
                          f"{' '.join(str(e).split())}") from None
    return sec


def _local_cluster(workers: int, sec):
    """A loopback LocalCluster of ``workers`` processes whose scheduler serves no HTTP: no
    dashboard, no metrics (``dashboard_address=None`` alone still serves them on 8787). The
    workers' listeners are closed by :class:`DaskExecutor` once its client is connected."""
    import dask
    from distributed import LocalCluster
    tls = bool(sec.require_encryption)
    with dask.config.set({"distributed.scheduler.http.routes": [],
                          "distributed.worker.http.routes": [],
                          "distributed.nanny.http.routes": []}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                               worker_dashboard_address=None,
                               protocol="tls://" if tls else "tcp://", security=sec)
    try:
        async def stop_scheduler_http():
            _stop_http(cluster.scheduler)
        cluster.sync(stop_scheduler_http)
    except BaseException:
        cluster.close()
        raise
    return cluster


def _stop_http(dask_worker=None) -> None:
    """Close the HTTP listener that a distributed server (the scheduler, a worker) always
    starts, and stop advertising it; run on that server's event loop."""
    server = dask_worker
    if server is None:
        return
    if getattr(server, "http_server", None) is not None:
        server.http_server.stop()
    server.services.pop("dashboard", None)


class DaskExecutor(Executor):
    """Maps designs over a Dask cluster; starts a loopback LocalCluster if no address is given."""

    def __init__(self, spec: PlantSpec, scheduler: str = "", workers: int = 0,
                 connect_timeout: float = 5.0, retries: int = 3,
                 limit: TimeLimit | None = None, tls: tuple[str, str, str] = ("", "", "")):
        """``tls``: the CA's certificate, this client's certificate and key (PEM paths; see
        :func:`security`); all empty: dask's own configuration."""
        self._cluster = self.client = None
        self._local: WorkerPool | None = None
        self._tls = tls
        try:
            with _sigint_held():
                self._start(spec, scheduler, workers, connect_timeout, retries, limit)
        except BaseException:
            self.close()  # a Ctrl-C or an error while starting leaves no cluster behind
            raise

    def _start(self, spec: PlantSpec, scheduler: str, workers: int, connect_timeout: float,
               retries: int, limit: TimeLimit | None) -> None:
        """Connect (or start a LocalCluster) and scatter the FMU."""
        try:
            from distributed import Client
        except ImportError:  # distributed is the optional "dask" extra
            raise ConfigError("run.executor = 'dask' needs dask.distributed, which is not "
                              "installed: pip install 'halfcar-pso[dask]'") from None
        sec = security(scheduler, self._tls)
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=connect_timeout, security=sec)
            except (OSError, TimeoutError) as e:
                tls = (" over TLS (do its certificates and run.tls_ca_file match?)"
                       if scheduler.startswith("tls://") else "")
                raise ConfigError(f"run.scheduler = {scheduler!r}: no Dask scheduler answered"
                                  f"{tls} within {connect_timeout:g} s ({type(e).__name__})") from None
        else:
            self._cluster = _local_cluster(max(workers, 1), sec)
            self.client = Client(self._cluster, security=sec)
            self.client.run(_stop_http)  # each worker's, on its loop (it takes dask_worker)
        self.retries = retries
        # Fixed limits apply on every Dask worker; a derived one is derived by each of them.
        self.limit = limit or TimeLimit.create(0.0)
        if not self.limit.seconds:
            self.limit.source = "derived on each Dask worker from its first evaluations"
        data = datafiles.read(spec.fmu_path, f"fmu.path = {spec.fmu_path!r}", datafiles.FMU_MAX)
        # The data files go with the FMU: a Dask worker needs no shared filesystem.
        files = {path: datafiles.read(path, f"data file {path!r}") for path, _ in spec.data}
        self._data = (spec, data, hashlib.sha256(data).hexdigest(), files)
        if scheduler:  # a scheduler without workers would fail the scatter obscurely
            try:
                self.client.wait_for_workers(1, timeout=connect_timeout)
            except (OSError, TimeoutError):
                raise ConfigError(f"run.scheduler = {scheduler!r} has no workers after "
                                  f"{connect_timeout:g} s: start some (dask worker "
                                  f"{scheduler}) and run again") from None
        self._scatter()
        self.workers = max(1, len(self.client.scheduler_info()["workers"]))

    def _scatter(self) -> None:
        [self._payload] = self.client.scatter([self._data], broadcast=True, hash=False)

    def local(self) -> WorkerPool:
        """One worker process on this machine (started on first use, closed with this)."""
        if self._local is None:
            self._local = WorkerPool(self._data[0], 1, self.limit)
        return self._local

    def _map(self, designs: list[list[float]], conditions: list[int]) -> list[Evaluation]:
        """Chunks lost with a worker are rerun."""
        with _sigint_held() as held:
            return self._chunks(designs, conditions, held)

    def _chunks(self, designs, conditions, held: _Held) -> list[Evaluation]:
        from distributed import wait
        workers = max(1, len(self.client.scheduler_info()["workers"]))
        size = self.chunk_size(len(designs), workers)
        chunks = [(designs[i:i + size], conditions[i:i + size])
                  for i in range(0, len(designs), size)]
        parts: list[list[Evaluation] | None] = [None] * len(chunks)
        last = None
        for _ in range(1 + self.retries):
            todo = [i for i, p in enumerate(parts) if p is None]
            if not todo:
                break
            if self._payload.status != "finished":  # lost with the workers that held it
                self._scatter()
            futures = {i: self.client.submit(_evaluate_chunk, self._payload, self.limit.seconds,
                                             *chunks[i], pure=False, retries=self.retries)
                       for i in todo}
            while futures:  # until each is done, or lost (then resubmitted next round)
                try:
                    wait(list(futures.values()), timeout=_POLL)
                except Exception:  # not done yet, or cancelled: the scattered FMU was lost
                    pass
                if held.hit:
                    self.client.cancel(list(futures.values()))
                    raise KeyboardInterrupt
                for i, fut in list(futures.items()):
                    if fut.status == "finished":
                        parts[i] = fut.result()
                    elif fut.status == "pending":
                        continue
                    else:
                        last = fut
                    del futures[i]
        if any(p is None for p in parts):
            raise ExecutorLost(f"Dask could not evaluate a chunk in {1 + self.retries} rounds "
                               f"(last: {last.status if last else '?'})")
        return [ev for part in parts for ev in part]

    def close(self):
        if self._local is not None:
            self._local.close()
            self._local = None
        with _sigint_held():
            if self.client is not None:
                self.client.close()
            if self._cluster is not None:
                self._cluster.close()
