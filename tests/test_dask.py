"""Campaigns on a real dask.distributed LocalCluster (loopback, 2 worker processes)."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

distributed = pytest.importorskip("distributed")

from optimizer import ConfigError, paper_config, run_campaign  # noqa: E402
from optimizer import dask_executor  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    # Workers on the pure-Python path (about 20 ms per evaluation, bit-identical results), so
    # that a worker killed "while the second swarm is being evaluated" dies inside a task.
    saved = os.environ.get("HALFCAR_NUMBA")
    os.environ["HALFCAR_NUMBA"] = "0"
    try:
        c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=None)
    finally:
        if saved is None:
            os.environ.pop("HALFCAR_NUMBA")
        else:
            os.environ["HALFCAR_NUMBA"] = saved
    with c:
        yield c


def cfg(fmu_path, tmp_path, **kw):
    base = dict(fmu=str(fmu_path), swarm_size=8, iterations=3, seed=11, out=str(tmp_path))
    base.update(kw)
    return paper_config().with_overrides(**base)


def key(result):
    return result.best.design, result.best.objective, result.history


def test_dask_campaign_equals_the_serial_one(fmu_path, tmp_path, cluster):
    serial = run_campaign(cfg(fmu_path, tmp_path / "s", workers=1), progress=False)
    on_dask = run_campaign(cfg(fmu_path, tmp_path / "d", executor="dask",
                               scheduler=cluster.scheduler_address), progress=False)
    assert key(on_dask) == key(serial)


def test_a_killed_worker_loses_no_evaluation(fmu_path, tmp_path, cluster, monkeypatch):
    with distributed.Client(cluster) as client:
        pids = set(client.run(os.getpid).values())
    killed = []
    real_map = dask_executor.DaskExecutor.map
    calls = {"n": 0}

    def map_and_kill(self, designs):
        calls["n"] += 1
        if calls["n"] == 2:  # while the second swarm is being evaluated
            victim = sorted(pids)[0]
            timer = threading.Timer(0.05, lambda: (os.kill(victim, signal.SIGKILL),
                                                   killed.append(victim)))
            timer.start()
        return real_map(self, designs)

    monkeypatch.setattr(dask_executor.DaskExecutor, "map", map_and_kill)
    c = cfg(fmu_path, tmp_path / "k", executor="dask", scheduler=cluster.scheduler_address,
            swarm_size=16)
    result = run_campaign(c, progress=False)
    assert killed, "no worker was killed"
    assert result.evaluations == 16 * 4 and result.failed_count == 0
    monkeypatch.setattr(dask_executor.DaskExecutor, "map", real_map)
    serial = run_campaign(cfg(fmu_path, tmp_path / "s", workers=1, swarm_size=16), progress=False)
    assert key(result) == key(serial)


def test_unreachable_scheduler_is_a_clear_error_within_seconds(fmu_path, tmp_path):
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"run.scheduler = 'tcp://127.0.0.1:9': no Dask scheduler "
                                          r"answered within 5 s"):
        run_campaign(cfg(fmu_path, tmp_path, scheduler="tcp://127.0.0.1:9"), progress=False)
    assert time.monotonic() - t0 < 20
    assert not list(tmp_path.iterdir()), "a run that cannot start leaves no run folder"
