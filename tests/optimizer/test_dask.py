"""Campaigns on a real dask.distributed LocalCluster (loopback, 2 worker processes)."""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

import pytest

pytestmark = pytest.mark.dask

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


def test_killed_workers_lose_no_evaluation(fmu_path, tmp_path, cluster, monkeypatch):
    # One worker killed during the second swarm, the other during the third: the second kill
    # also takes the last copy of the scattered FMU (the first worker came back without it).
    watcher = distributed.Client(cluster)
    address = {pid: addr for addr, pid in watcher.run(os.getpid).items()}
    victims = sorted(address)
    killed = []  # (pid, keys the scheduler had assigned to it)
    real_map = dask_executor.DaskExecutor.map
    calls = {"n": 0}

    def kill_when_busy(pid):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            keys = watcher.processing().get(address[pid])
            if keys:
                os.kill(pid, signal.SIGKILL)
                killed.append((pid, list(keys)))
                return
            time.sleep(0.002)

    def map_and_kill(self, designs, conditions=None):
        calls["n"] += 1
        if calls["n"] in (2, 3):
            threading.Thread(target=kill_when_busy, args=(victims[calls["n"] - 2],)).start()
        return real_map(self, designs, conditions)

    scatters = {"n": 0}
    real_scatter = dask_executor.DaskExecutor._scatter

    def counted_scatter(self):
        scatters["n"] += 1
        return real_scatter(self)

    monkeypatch.setattr(dask_executor.DaskExecutor, "map", map_and_kill)
    monkeypatch.setattr(dask_executor.DaskExecutor, "_scatter", counted_scatter)
    c = cfg(fmu_path, tmp_path / "k", executor="dask", scheduler=cluster.scheduler_address,
            swarm_size=16)
    try:
        result = run_campaign(c, progress=False)
        assert [pid for pid, _ in killed] == victims, "the workers were not killed while busy"
        # Every task a dead worker held ran again: rerun by the scheduler, or (when the
        # scattered FMU was lost with the workers that held it) scattered again and
        # resubmitted by the executor.
        for _, keys in killed:
            for k in keys:
                story = watcher.run_on_scheduler(
                    lambda dask_scheduler, k=k: [t[2] for t in dask_scheduler.story(k)])
                rerun = story.count("processing") >= 2 and "memory" in story
                assert rerun or ("forgotten" in story and scatters["n"] >= 2), (k, story)
    finally:
        watcher.close()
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


def test_a_scheduler_without_workers_is_a_clear_error_and_no_run_folder(fmu_path, tmp_path):
    # It was "error: No valid workers found; results already committed stay resumable"
    # (from the FMU's scatter), with no run folder at all.
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=":0") as empty:
        t0 = time.monotonic()
        with pytest.raises(ConfigError, match=r"run.scheduler = 'tcp://.*' has no workers after "
                                              r"5 s: start some \(dask worker tcp://"):
            run_campaign(cfg(fmu_path, tmp_path, scheduler=empty.scheduler_address),
                         progress=False)
        assert time.monotonic() - t0 < 20
    assert not list(tmp_path.iterdir()), "a run that cannot start leaves no run folder"


def test_dask_spreads_design_x_scenario_simulations_and_equals_the_local_run(fmu_path, tmp_path,
                                                                             cluster):
    from optimizer import config
    robust = config.named("robust")
    kw = dict(fmu=str(fmu_path), swarm_size=2, iterations=1, seed=3)
    local = run_campaign(robust.with_overrides(**kw, workers=2, out=str(tmp_path / "l")),
                         progress=False)
    on_dask = run_campaign(robust.with_overrides(**kw, out=str(tmp_path / "d"), executor="dask",
                                                 scheduler=cluster.scheduler_address),
                           progress=False)
    assert on_dask.simulations == 4 * 12
    assert ((on_dask.run_dir / "evaluations.csv").read_bytes()
            == (local.run_dir / "evaluations.csv").read_bytes())


def test_ctrl_c_while_the_loop_is_busy_raises_cleanly_and_cancels(fmu_path, tmp_path, cluster,
                                                                  caplog):
    # distributed's sync() logs a NameError traceback for a KeyboardInterrupt that arrives
    # before the loop starts its coroutine (distributed 2026.11; CI saw it once). Keep the
    # client's loop busy so that a SIGINT lands in exactly that window, every time.
    from optimizer.campaign import plant_spec
    ex = dask_executor.DaskExecutor(plant_spec(cfg(fmu_path, tmp_path), fmu_path),
                                    scheduler=cluster.scheduler_address)
    main = threading.main_thread().ident
    go, held = threading.Event(), threading.Event()

    def in_sync() -> bool:  # the main thread waits in distributed's sync() for the loop
        frame = sys._current_frames().get(main)
        while frame is not None:
            if frame.f_code.co_name == "sync" and "distributed" in frame.f_code.co_filename:
                return True
            frame = frame.f_back
        return False

    def hold_the_loop():
        # Events, not delays: once the main thread waits in sync() for this loop, interrupt
        # it while the loop is still held here, before it can start sync's coroutine.
        go.wait(60)
        deadline = time.monotonic() + 60
        while not in_sync() and time.monotonic() < deadline:
            time.sleep(0.001)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.3)
        held.set()

    def loop_idle():  # every callback queued before this one has run
        done = threading.Event()
        ex.client.loop.add_callback(done.set)
        assert done.wait(60)

    try:
        design = list(paper_config().baseline.values())
        [ok] = ex.map([design])
        ex.client.loop.add_callback(hold_the_loop)
        sent = time.monotonic()
        with caplog.at_level("ERROR"), pytest.raises(KeyboardInterrupt):
            go.set()
            ex.map([design] * 40)
        assert time.monotonic() - sent < 60  # a last guard: the interrupt is the event
        assert held.wait(60)
        loop_idle()
        loop_idle()  # a late callback of the interrupted map has logged by now
        assert not [r for r in caplog.records if r.levelname == "ERROR"], caplog.text
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        [again] = ex.map([design])  # the cancelled chunks left nothing behind
        assert again.metrics == ok.metrics
    finally:
        ex.close()


def test_ctrl_c_on_a_dask_campaign_saves_and_resumes_to_the_same_result(fmu_path, tmp_path):
    # A real SIGINT to a real `python -m optimizer --executor dask` process (its own
    # LocalCluster), sent once it has committed an iteration.
    import json
    import subprocess
    import sys
    from pathlib import Path
    args = ["--fmu", str(fmu_path), "--swarm-size", "8", "--iterations", "400", "--seed", "4",
            "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    out = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "optimizer", *args, "--executor", "dask",
                             "--workers", "2", "--out", str(out)], env=env,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            cks = list(out.glob("*/checkpoint.json"))
            if cks:
                try:
                    if json.loads(cks[0].read_text())["history"]["count"] >= 2:
                        break
                except ValueError:  # being replaced right now
                    pass
            time.sleep(0.05)
        else:
            pytest.fail("the Dask campaign committed no iteration within 120 s")
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted after iteration" in err and "python -m optimizer resume" in err
    assert "Traceback" not in err
    assert took < 15, f"Ctrl-C took {took:.1f} s"
    [run_dir] = out.iterdir()
    assert not (run_dir / "result.json").exists()
    from optimizer import resume_campaign
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True, workers=2, executor="local")
    full = run_campaign(paper_config().with_overrides(
        fmu=str(fmu_path), swarm_size=8, iterations=400, seed=4, workers=2,
        out=str(tmp_path / "full")), progress=False)
    assert key(resumed) == key(full)
