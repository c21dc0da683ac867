"""Campaigns that survive their FMU, their workers and damaged run folders.

A foreign test FMU (tests/fmus/Faulty.py, built by pythonfmu): ``y = (x - 0.3)**2`` over ``x``
in [0, 1], which for ``x > threshold`` misbehaves as its fixed parameter ``mode`` says: 1
segfault, 2 ``_exit(3)``, 3 spin in ``doStep``, 4 spin in ``exitInitializationMode``, 5 merely
fail (``doStep`` returns an error status), 6 sleep 50 ms per step. Where a result is expected it
is compared bit for bit with the run in which the same designs merely fail (mode 5).
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import pytest

from optimizer import ConfigError, config, resume_campaign, run_campaign
from optimizer import executor as executor_mod
from optimizer.__main__ import main
from optimizer.errors import CampaignFailed, PlantError, RunFolderError
from optimizer.store import RunStore

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def faulty(test_fmus) -> Path:
    return test_fmus["Faulty"]


def study(fmu: Path, out: Path, mode: float, workers: int = 2, threshold: float = 0.8,
          **run) -> dict:
    """The campaign as TOML data (seed 3 puts one of the 6 initial particles above 0.8)."""
    return {
        "name": "faulty",
        "fmu": {"path": str(fmu), "stop_time": 1.0, "output_interval": 1.0,
                "parameters": {"mode": float(mode), "threshold": threshold}},
        "design": {"x": [0.0, 1.0]},
        "objective": {"terms": [{"output": "y", "reduction": "max", "weight": 1.0,
                                 "running_output": "y"}]},
        "pso": {"swarm_size": 6, "iterations": 2},
        "run": {"seed": 3, "workers": workers, "out": str(out), "time_limit": 1.0, **run},
        "baseline": {"x": 0.5},
    }


def cfg(*args, **kw):
    return config.from_dict(study(*args, **kw))


def toml(d: dict) -> str:
    """Enough TOML for :func:`study`'s tables."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        return repr(v)
    lines = [f"name = {value(d['name'])}"]
    for table, body in d.items():
        if not isinstance(body, dict):
            continue
        lines.append(f"[{table}]")
        lines += [f"{k} = {value(v)}" for k, v in body.items() if not isinstance(v, dict)]
        for k, v in body.items():
            if isinstance(v, dict):
                lines.append(f"[{table}.{k}]")
                lines += [f"{kk} = {value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def records(result) -> list[dict]:
    return [json.loads(line) for line in
            (result.run_dir / "evaluations.jsonl").read_text().splitlines()]


def same_but_reason(a, b) -> None:
    """Two runs are identical except the status and reason of their failed designs."""
    strip = lambda rs: [{k: v for k, v in r.items() if k not in ("status", "reason")} for r in rs]
    assert strip(records(a)) == strip(records(b))
    assert (a.best.design, a.best.objective, a.history) == (b.best.design, b.best.objective,
                                                           b.history)


@pytest.fixture(scope="module")
def merely_failed(faulty, tmp_path_factory):
    """The reference: the designs above the threshold fail with an error status."""
    return run_campaign(cfg(faulty, tmp_path_factory.mktemp("fail"), 5), progress=False)


# -- a campaign survives its FMU -----------------------------------------------------------

@pytest.mark.parametrize("mode,workers,reason", [
    (1, 2, "worker died: signal 11 (SIGSEGV)"),
    (1, 1, "worker died: signal 11 (SIGSEGV)"),   # the serial executor runs a child too
    (2, 2, "worker died: exit code 3"),
    (3, 2, "timeout after 1 s"),
    (4, 1, "timeout after 1 s"),
])
def test_a_crashing_or_hanging_fmu_is_a_scored_outcome(faulty, tmp_path, merely_failed, mode,
                                                      workers, reason):
    result = run_campaign(cfg(faulty, tmp_path, mode, workers), progress=False)
    failed = merely_failed.failed
    assert failed and result.failed_count == len(failed)
    assert [f["reason"] for f in result.failed] == [reason] * len(failed)
    assert [f["index"] for f in result.failed] == [f["index"] for f in failed]
    same_but_reason(result, merely_failed)


def test_a_crashing_or_hanging_fmu_on_dask_is_a_scored_outcome(faulty, tmp_path, merely_failed):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        for mode, reason in ((1, "worker died: signal 11 (SIGSEGV)"), (3, "timeout after 1 s")):
            result = run_campaign(cfg(faulty, tmp_path / str(mode), mode, executor="dask",
                                      scheduler=cluster.scheduler_address), progress=False)
            assert [f["reason"] for f in result.failed] == [reason] * len(merely_failed.failed)
            same_but_reason(result, merely_failed)


def test_a_killed_worker_loses_nothing(faulty, tmp_path, monkeypatch):
    # Every step sleeps 50 ms (mode 6, threshold -1): the kill lands inside an evaluation.
    killed = []
    finished = threading.Event()
    real_map = executor_mod.WorkerPool.map

    def map_and_kill(self, designs, conditions=None):
        def kill():  # as soon as a worker has designs in flight, however long that takes
            while not killed and not finished.is_set():
                busy = [w for w in self._pool if w.inflight]
                if busy:
                    killed.append(list(busy[0].inflight))
                    os.kill(busy[0].process.pid, signal.SIGKILL)
                    return
                time.sleep(0.001)
        if not killed:
            threading.Thread(target=kill, daemon=True).start()
        return real_map(self, designs, conditions)

    monkeypatch.setattr(executor_mod.WorkerPool, "map", map_and_kill)
    try:
        result = run_campaign(cfg(faulty, tmp_path / "k", 6, threshold=-1.0), progress=False)
    finally:
        finished.set()
    monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    assert killed and killed[0], "no worker was killed inside an evaluation"
    assert result.failed_count == 0
    calm = run_campaign(cfg(faulty, tmp_path / "c", 0), progress=False)
    same_but_reason(result, calm)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pids) -> list[int]:
    alive = []
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().split()[2]
        except OSError:
            continue
        if state != "Z":
            alive.append(p)
    return alive


def _start_hanging_run(faulty, tmp_path) -> tuple[subprocess.Popen, Path]:
    """A campaign whose worker is spinning in ``doStep``: the worker says so with a marker
    file, so how fast a loaded machine gets there does not matter."""
    path = tmp_path / "hang.toml"
    path.write_text(toml(study(faulty, tmp_path / "runs", 3, time_limit=600.0)))
    markers = tmp_path / "hangs"
    markers.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "optimizer", "run", str(path), "--quiet"],
                            env={**ENV, "FAULTY_HANG_DIR": str(markers)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300  # a last guard only: the marker is the event
    while time.monotonic() < deadline and proc.poll() is None:
        hung = [int(f.name.split("-")[1]) for f in markers.iterdir()]
        if hung and set(hung) <= set(_children(proc.pid)):
            return proc, tmp_path / "runs"
        time.sleep(0.05)
    proc.kill()
    pytest.fail(f"no worker started to hang: {proc.communicate()[1][-2000:]}")


def _gone(pids, seconds: float = 60.0) -> list[int]:
    """The processes of ``pids`` still alive once they all died, or after ``seconds``."""
    deadline = time.monotonic() + seconds
    while _alive(pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return _alive(pids)


def test_ctrl_c_ends_the_campaign_within_seconds_while_a_worker_hangs(faulty, tmp_path):
    proc, runs = _start_hanging_run(faulty, tmp_path)
    kids = _children(proc.pid)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 5
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1].startswith("interrupted before the first iteration")
    assert not _gone(kids), "a worker outlived the campaign"


def test_kill_9_leaves_no_worker_and_the_litter_is_swept(faulty, tmp_path):
    proc, _ = _start_hanging_run(faulty, tmp_path)
    kids = _children(proc.pid)
    proc.kill()
    proc.wait()
    assert not _gone(kids), "a worker (or the resource tracker) outlived its campaign"
    litter = list(Path(tempfile.gettempdir()).glob(f"optimizer-{proc.pid}-*"))
    assert litter, "the killed campaign's worker folder was expected to stay behind"
    executor_mod.sweep_workdirs()
    assert not any(p.exists() for p in litter)


# -- a run folder never lies ---------------------------------------------------------------

def _interrupted(c, monkeypatch, at: int = 2) -> Path:
    """A run folder interrupted (Ctrl-C) during its ``at``-th swarm evaluation."""
    real_map = executor_mod.WorkerPool.map
    calls = {"n": 0}

    def interrupting(self, designs, conditions=None):
        calls["n"] += 1
        if calls["n"] == at:
            raise KeyboardInterrupt
        return real_map(self, designs, conditions)

    monkeypatch.setattr(executor_mod.WorkerPool, "map", interrupting)
    try:
        with pytest.raises(Exception) as info:
            run_campaign(c, progress=False)
    finally:
        monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    return info.value.run_dir


@pytest.fixture(scope="module")
def finished(faulty, tmp_path_factory):
    """A finished run (mode 0) to damage copies of."""
    return run_campaign(cfg(faulty, tmp_path_factory.mktemp("done"), 0, workers=1),
                        progress=False)


def test_a_second_process_on_a_run_folder_gets_one_line(finished, tmp_path):
    store, _ = RunStore.open(finished.run_dir)
    try:
        p = subprocess.run([sys.executable, "-m", "optimizer", "resume", str(finished.run_dir)],
                           env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        store.close()
    assert p.returncode == 3  # RunFolderError
    assert p.stderr == (f"error: run folder {str(finished.run_dir)!r} is in use by process "
                        f"{os.getpid()} on {os.uname().nodename}\n")


def _edit_checkpoint(d: Path, edit) -> None:
    ck = json.loads((d / "checkpoint.json").read_text())
    edit(ck)
    (d / "checkpoint.json").write_text(json.dumps(ck))


def _rehash(edit):
    """Edit the checkpoint and give it a valid digest (a checkpoint that is whole but wrong)."""
    def apply(ck):
        edit(ck)
        from optimizer.store import _canonical
        ck.pop("digest")
        ck["digest"] = hashlib.sha256(_canonical(ck)).hexdigest()
    return apply


def _cut_last_byte(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[:-1])


DAMAGE = {
    "half a record line": (lambda d: os.truncate(d / "evaluations.jsonl",
                                                 (d / "evaluations.jsonl").stat().st_size - 40),
                           "evaluations.jsonl has"),
    "counted line without its newline": (lambda d: _cut_last_byte(d / "evaluations.jsonl"),
                                         "evaluations.jsonl has"),
    "empty records": (lambda d: (d / "evaluations.jsonl").write_bytes(b""),
                      "evaluations.jsonl has 0 of the"),
    "records deleted": (lambda d: (d / "evaluations.jsonl").unlink(),
                        "evaluations.jsonl is missing"),
    "records are a directory": (lambda d: ((d / "evaluations.jsonl").unlink(),
                                           (d / "evaluations.jsonl").mkdir()),
                                "evaluations.jsonl: Is a directory"),
    "an edited record": (lambda d: (d / "evaluations.jsonl").write_bytes(
        (d / "evaluations.jsonl").read_bytes().replace(b'"iteration": 1', b'"iteration": 7', 1)),
                         "evaluations.jsonl differs from what its checkpoint counts"),
    "random bytes checkpoint": (lambda d: (d / "checkpoint.json").write_bytes(os.urandom(64)),
                                "checkpoint.json is not readable JSON"),
    "empty checkpoint": (lambda d: (d / "checkpoint.json").write_bytes(b""),
                         "checkpoint.json is not readable JSON"),
    "half a checkpoint": (lambda d: _cut_last_byte(d / "checkpoint.json") or os.truncate(
        d / "checkpoint.json", 100), "checkpoint.json is not readable JSON"),
    "{} checkpoint": (lambda d: (d / "checkpoint.json").write_text("{}"),
                      "checkpoint.json is not a checkpoint of this program"),
    "an edited seed": (lambda d: _edit_checkpoint(d, lambda ck: ck["config"]["run"].update(
        seed=8)), "checkpoint.json was changed after it was written"),
    "a key missing": (lambda d: _edit_checkpoint(d, _rehash(lambda ck: ck.pop("state"))),
                      "checkpoint.json lacks 'state'"),
    "checkpoint is a directory": (lambda d: ((d / "checkpoint.json").unlink(),
                                             (d / "checkpoint.json").mkdir()),
                                  "has no checkpoint.json"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_run_folder_is_a_one_line_error(finished, tmp_path, damage):
    d = tmp_path / "copy"
    shutil.copytree(finished.run_dir, d)
    spoil, expected = DAMAGE[damage]
    spoil(d)
    with pytest.raises((ConfigError, RunFolderError)) as info:
        resume_campaign(d, progress=False, trust_fmu=True)
    message = str(info.value)
    assert "\n" not in message and str(d) in message
    assert expected in message, message


def test_an_undamaged_copy_resumes_to_the_same_result(finished, tmp_path):
    d = tmp_path / "copy"
    shutil.copytree(finished.run_dir, d)
    again = resume_campaign(d, progress=False, trust_fmu=True)
    assert (again.best.design, again.best.objective, again.history) == \
        (finished.best.design, finished.best.objective, finished.history)


def test_a_config_without_baseline_resumes(faulty, tmp_path, monkeypatch):
    d = study(faulty, tmp_path / "cut", 0)
    del d["baseline"]
    run_dir = _interrupted(config.from_dict(d), monkeypatch)
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    full = run_campaign(config.from_dict({**d, "run": {**d["run"], "out": str(tmp_path / "f")}}),
                        progress=False)
    assert resumed.baseline is None
    same_but_reason(resumed, full)


def test_resume_refuses_flags_that_cannot_apply(finished):
    for flags, message in ((["--seed", "8"], "error: resume: --seed cannot apply"),
                           (["--fmu", "/nonexistent.fmu"],
                            "error: the run's FMU '/nonexistent.fmu' does not exist")):
        p = subprocess.run([sys.executable, "-m", "optimizer", "resume", str(finished.run_dir),
                            *flags], env=ENV, capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and p.stderr.startswith(message), p.stderr
        assert p.stderr.count("\n") == 1


def test_resume_from_another_working_directory(faulty, tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shutil.copy(faulty, tmp_path / "a" / "Faulty.fmu")
    monkeypatch.chdir(tmp_path / "a")
    c = cfg(Path("Faulty.fmu"), Path("runs"), 0)
    run_dir = _interrupted(c, monkeypatch).resolve()
    monkeypatch.chdir(tmp_path / "b")
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    monkeypatch.chdir(tmp_path / "a")
    full = run_campaign(c, progress=False)
    same_but_reason(resumed, full)
    assert resumed.fmu["path"] == str(tmp_path / "a" / "Faulty.fmu")


# -- errors are one line -------------------------------------------------------------------

def test_a_first_iteration_that_fails_entirely_is_an_error(faulty, tmp_path):
    with pytest.raises(CampaignFailed, match=r"^every evaluation of the first iteration failed "
                                          r"\(6 of 6; first: fmu_error: fmi2DoStep failed"):
        run_campaign(cfg(faulty, tmp_path, 5, threshold=-1.0), progress=False)


def _without(fmu: Path, dest: Path, prefix: str) -> Path:
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w") as out:
        for item in src.infolist():
            if not item.filename.startswith(prefix):
                out.writestr(item, src.read(item))
    return dest


def _wrong_binary(fmu: Path, dest: Path) -> Path:
    """The Linux binary replaced by the Windows one (not an ELF file)."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(dest, "w") as out:
        dll = src.read(next(n for n in src.namelist() if n.endswith(".dll")))
        for item in src.infolist():
            out.writestr(item, dll if item.filename.endswith(".so") else src.read(item))
    return dest


@pytest.mark.parametrize("prefix,message", [
    ("binaries/", "cannot be instantiated"),
    ("resources/", "while loading the FMU"),
    ("", "cannot be instantiated"),  # a binary that is not an ELF shared object
])
def test_a_broken_fmu_is_a_one_line_error_for_run_and_simulate(faulty, tmp_path, prefix,
                                                               message):
    broken = (_without(faulty, tmp_path / "broken.fmu", prefix) if prefix
              else _wrong_binary(faulty, tmp_path / "broken.fmu"))
    path = tmp_path / "s.toml"
    path.write_text(toml(study(broken, tmp_path / "runs", 0)))
    for cmd in (["run", str(path)], ["simulate", str(path), "x=0.5"]):
        p = subprocess.run([sys.executable, "-m", "optimizer", *cmd, "--quiet"], env=ENV,
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2, (cmd, p.returncode, p.stderr[-1000:])
        assert p.stderr.count("\n") == 1 and message in p.stderr, p.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("root", ['fmiVersion="2.0" modelName="m" guid="{x}"',
                                  'modelName="m"'])
def test_a_minimal_model_description_is_a_one_line_error(tmp_path, root):
    fmu = tmp_path / "minimal.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", f'<?xml version="1.0"?>\n<fmiModelDescription '
                   f'{root}><ModelVariables/></fmiModelDescription>')
    with pytest.raises((ConfigError, PlantError)) as info:
        run_campaign(cfg(fmu, tmp_path / "runs", 0), progress=False)
    assert "\n" not in str(info.value) and "minimal.fmu" in str(info.value)


def test_a_full_disk_is_one_line_and_the_run_stays_resumable(faulty, tmp_path, monkeypatch,
                                                            capsys):
    from optimizer import outputs

    def full(path, *args, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    path = tmp_path / "s.toml"
    path.write_text(toml(study(faulty, tmp_path / "runs", 0, workers=1)))
    monkeypatch.setattr(outputs, "write_csv", full)
    assert main(["run", str(path), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "evaluations.csv" in err
    monkeypatch.undo()
    [run_dir] = (tmp_path / "runs").iterdir()
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    assert resumed.evaluations == 18 and (run_dir / "evaluations.csv").exists()


def test_ctrl_c_while_the_results_are_written_is_resumable(faulty, tmp_path, monkeypatch):
    from optimizer import outputs
    from optimizer.campaign import CampaignInterrupted

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "write_report", interrupted)
    with pytest.raises(CampaignInterrupted, match="while the results were written") as info:
        run_campaign(cfg(faulty, tmp_path / "cut", 0, workers=1), progress=False)
    monkeypatch.undo()
    resumed = resume_campaign(info.value.run_dir, progress=False, trust_fmu=True)
    full = run_campaign(cfg(faulty, tmp_path / "full", 0, workers=1), progress=False)
    same_but_reason(resumed, full)
    assert (info.value.run_dir / "report.md").exists()


# -- scale ----------------------------------------------------------------------------------

def test_the_checkpoint_does_not_grow_with_the_iterations(faulty, tmp_path):
    sizes = {}
    for iterations in (1, 12):
        d = study(faulty, tmp_path / str(iterations), 0, workers=1)
        d["pso"]["iterations"] = iterations
        r = run_campaign(config.from_dict(d), progress=False)
        sizes[iterations] = (r.run_dir / "checkpoint.json").stat().st_size
    assert sizes[12] < 1.05 * sizes[1], sizes


def test_ctrl_c_while_the_modules_load_is_one_line(tmp_path):
    """A Ctrl-C during ``python -m optimizer``'s imports (numpy, fmpy, the plant): one line,
    exit 130, no traceback. The package imports its modules lazily, so they load inside the
    command's guard."""
    import signal
    import subprocess
    import sys
    # A sitecustomize that sends the signal while the optimizer's modules import (no timing).
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import os, signal, sys\n"
        "class _Hook:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'optimizer.campaign':\n"
        "            sys.meta_path.remove(self)\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "        return None\n"
        "sys.meta_path.insert(0, _Hook())\n")
    env = {**__import__("os").environ, "PYTHONPATH": str(site)}
    p = subprocess.run([sys.executable, "-m", "optimizer", "--quiet"], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=120)
    assert "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines()[-1] == "interrupted during start-up"
    assert p.returncode in (130, -signal.SIGINT)


def test_an_executor_that_loses_a_batch_is_one_line_and_resumable(fmu_path, tmp_path,
                                                                   monkeypatch, capsys):
    # What the Dask executor raises when a chunk is lost round after round.
    real_map = executor_mod.WorkerPool.map
    calls = {"n": 0}

    def losing(self, designs, conditions=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise executor_mod.ExecutorLost("Dask could not evaluate a chunk in 4 rounds "
                                            "(last: lost)")
        return real_map(self, designs, conditions)

    monkeypatch.setattr(executor_mod.WorkerPool, "map", losing)
    args = ["--fmu", str(fmu_path), "--swarm-size", "4", "--iterations", "4", "--workers", "1",
            "--out", str(tmp_path), "--quiet"]
    assert main(args) == 1
    err = capsys.readouterr().err.strip()
    assert err == ("error: Dask could not evaluate a chunk in 4 rounds (last: lost); the "
                   "committed batches stay resumable")
    monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    [run_dir] = tmp_path.iterdir()
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    full = run_campaign(config.paper().with_overrides(
        fmu=str(fmu_path), swarm_size=4, iterations=4, workers=1, out=str(tmp_path / "full")),
        progress=False)
    assert resumed.best.objective == full.best.objective and resumed.history == full.history


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs (needs root, as CI's machine gives; skipped elsewhere)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)],
                          capture_output=True, text=True)
    if proc.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_really_full_disk_is_one_line_and_resumes_after_space_is_freed(fmu_path, small_disk,
                                                                         tmp_path):
    # No monkeypatching: the run folder is on a filesystem that fills up mid-campaign.
    args = ["--fmu", str(fmu_path), "--swarm-size", "30", "--iterations", "40", "--workers",
            "1", "--quiet", "--out", str(small_disk)]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    proc = subprocess.run([sys.executable, "-m", "optimizer", *args], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr[-2000:]
    [run_dir] = small_disk.iterdir()
    assert proc.stderr == (f"error: run folder {run_dir}: No space left on device; the "
                           f"committed batches stay resumable: python -m optimizer resume "
                           f"{run_dir}\n")
    assert not (run_dir / "result.json").exists()
    ck = json.loads((run_dir / "checkpoint.json").read_text())
    assert 0 < ck["history"]["count"] < 41  # stopped part way, on a committed iteration
    subprocess.run(["mount", "-o", "remount,size=16m", str(small_disk)], check=True)
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    full = run_campaign(config.paper().with_overrides(
        fmu=str(fmu_path), swarm_size=30, iterations=40, workers=1, out=str(tmp_path / "full")),
        progress=False)
    assert resumed.best.objective == full.best.objective and resumed.history == full.history
    assert ((run_dir / "evaluations.csv").read_bytes()
            == (full.run_dir / "evaluations.csv").read_bytes())
