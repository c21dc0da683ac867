"""Evaluations on a dask.distributed cluster (an existing scheduler, or a LocalCluster).

The FMU's bytes are scattered to the cluster once, so workers need no shared
filesystem; each worker process writes them to a private temp file and keeps one
plant per thread, keyed by the FMU's hash and the plant spec: extraction and
instantiation happen once per worker, not per task. Designs go out in a few chunks per
worker, and come back in order, so a campaign on Dask equals the local one bit for bit.
A worker that dies mid-task has its chunk rerun elsewhere by the scheduler.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import math
import os
import tempfile
import threading
from pathlib import Path

from .config import ConfigError
from .plant import Evaluation, FmuPlant, PlantSpec

# Per worker process: FMU files written from scattered bytes, and one plant per thread.
_files: dict[str, str] = {}
_files_lock = threading.Lock()
_local = threading.local()
_plants: list[FmuPlant] = []  # every thread's plants, closed when the worker process exits


@atexit.register
def _cleanup() -> None:
    for plant in _plants:
        plant.close()
    for path in _files.values():
        try:
            os.remove(path)
        except OSError:
            pass


def _plant(spec: PlantSpec, fmu_bytes: bytes, digest: str) -> FmuPlant:
    plants = getattr(_local, "plants", None)
    if plants is None:
        plants = _local.plants = {}
    key = (digest, dataclasses.replace(spec, fmu_path=""))
    plant = plants.get(key)
    if plant is None:
        with _files_lock:
            path = _files.get(digest)
            if path is None:
                fd, path = tempfile.mkstemp(prefix=f"halfcar_{digest[:12]}_", suffix=".fmu")
                with os.fdopen(fd, "wb") as f:
                    f.write(fmu_bytes)
                _files[digest] = path
        plant = plants[key] = FmuPlant(dataclasses.replace(spec, fmu_path=path))
        with _files_lock:
            _plants.append(plant)
    return plant


def _evaluate_chunk(payload: tuple, designs: list[list[float]]) -> list[Evaluation]:
    spec, fmu_bytes, digest = payload
    plant = _plant(spec, fmu_bytes, digest)
    return [plant.evaluate(d) for d in designs]


class DaskExecutor:
    """Maps designs over a Dask cluster; starts a loopback LocalCluster if no address is given."""

    def __init__(self, spec: PlantSpec, scheduler: str = "", workers: int = 0,
                 connect_timeout: float = 5.0, retries: int = 3):
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - distributed is a declared dependency
            raise ConfigError("run.executor = 'dask' needs dask.distributed: "
                              "pip install 'dask[distributed]'") from None
        self._cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError) as e:
                raise ConfigError(f"run.scheduler = {scheduler!r}: no Dask scheduler answered "
                                  f"within {connect_timeout:g} s ({type(e).__name__})") from None
        else:
            self._cluster = LocalCluster(n_workers=max(workers, 1), threads_per_worker=1,
                                         processes=True, host="127.0.0.1",
                                         dashboard_address=None)
            self.client = Client(self._cluster)
        self.retries = retries
        data = Path(spec.fmu_path).read_bytes()
        payload = (spec, data, hashlib.sha256(data).hexdigest())
        [self._payload] = self.client.scatter([payload], broadcast=True, hash=False)
        self.workers = max(1, len(self.client.scheduler_info()["workers"]))

    def map(self, designs):
        designs = [list(map(float, d)) for d in designs]
        workers = max(1, len(self.client.scheduler_info()["workers"]))
        size = max(1, math.ceil(len(designs) / (workers * 2)))
        chunks = [designs[i:i + size] for i in range(0, len(designs), size)]
        futures = [self.client.submit(_evaluate_chunk, self._payload, chunk, pure=False,
                                      retries=self.retries) for chunk in chunks]
        out: list[Evaluation] = []
        for part in self.client.gather(futures):
            out.extend(part)
        return out

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
