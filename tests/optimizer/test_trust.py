"""A run folder is data, and a result cannot change silently.

Run folders are crafted here as someone who shares or archives them could: a checkpoint
recomputed after an edit (its digest is a plain sha256, anyone can recompute it), links to
files outside the folder, records forged consistently with their checkpoint, a folder killed
before its first commit. A resume must run nothing from the folder, write nothing through a
link, and refuse in one line what its seed, its config and its FMU do not reproduce.
"""
from __future__ import annotations

import base64
import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from optimizer import ConfigError, config, paper_config, resume_campaign, run_campaign
from optimizer.errors import RunFolderError
from optimizer.store import _canonical

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def small(fmu_path, out, **overrides):
    base = dict(fmu=str(fmu_path), swarm_size=4, iterations=2, workers=1, out=str(out), seed=5)
    base.update(overrides)
    return paper_config().with_overrides(**base)


@pytest.fixture(scope="module")
def finished(fmu_path, tmp_path_factory):
    """A finished PSO run of the project's FMU, to craft copies of."""
    return run_campaign(small(fmu_path, tmp_path_factory.mktemp("pso")), progress=False)


@pytest.fixture(scope="module")
def pareto_run(fmu_path, tmp_path_factory):
    """A finished Pareto run (two generations of 8)."""
    cfg = config.named("pareto").with_overrides(fmu=str(fmu_path), swarm_size=8, iterations=2,
                                                workers=1, out=str(tmp_path_factory.mktemp("p")))
    return run_campaign(cfg, progress=False)


@pytest.fixture(scope="module")
def sweep_run(fmu_path, tmp_path_factory):
    cfg = config.named("seat-sweep").with_overrides(
        fmu=str(fmu_path), swarm_size=3, workers=1, out=str(tmp_path_factory.mktemp("s")))
    return run_campaign(cfg, progress=False)


def copy(run, tmp_path) -> Path:
    d = tmp_path / "copy"
    shutil.copytree(run.run_dir, d)
    return d


def forge(d: Path, edit) -> None:
    """Edit the checkpoint and give it a valid digest, as anyone can."""
    ck = json.loads((d / "checkpoint.json").read_text())
    edit(ck)
    ck.pop("digest")
    ck["digest"] = hashlib.sha256(_canonical(ck)).hexdigest()
    (d / "checkpoint.json").write_text(json.dumps(ck))


def forge_records(d: Path, edit) -> None:
    """Edit the records and count them again in a valid checkpoint."""
    rows = [json.loads(line) for line in (d / "evaluations.jsonl").read_bytes().splitlines()]
    edit(rows)
    data = b"".join(json.dumps(r).encode() + b"\n" for r in rows)
    (d / "evaluations.jsonl").write_bytes(data)
    forge(d, lambda ck: ck["records"].update(count=len(rows), bytes=len(data),
                                             sha256=hashlib.sha256(data).hexdigest()))


def refused(d: Path, expected: str, **kw) -> str:
    kw.setdefault("trust_fmu", True)
    with pytest.raises((ConfigError, RunFolderError)) as info:
        resume_campaign(d, progress=False, **kw)
    message = str(info.value)
    assert "\n" not in message and expected in message, message
    return message


# -- 1. nothing in a run folder is executed ---------------------------------------------------

class _Payload:
    """Unpickling this writes a file: what a crafted checkpoint's pickle could do."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return (Path(self.marker).write_text, ("ran",))


def test_a_pickle_in_a_pareto_checkpoint_is_never_loaded(pareto_run, tmp_path):
    d = copy(pareto_run, tmp_path)
    marker = tmp_path / "payload-ran"
    blob = base64.b64encode(pickle.dumps(_Payload(str(marker)))).decode()
    forge(d, lambda ck: ck["state"].update(search=blob))
    with pytest.raises((ConfigError, RunFolderError)):
        resume_campaign(d, progress=False, trust_fmu=True)
    assert not marker.exists()


def test_a_pareto_run_resumes_by_replaying_its_records(pareto_run, tmp_path):
    d = copy(pareto_run, tmp_path)
    ck = json.loads((d / "checkpoint.json").read_text())
    assert "search" not in ck["state"]  # data only: no pickled algorithm
    again = resume_campaign(d, progress=False, trust_fmu=True)
    assert [x.design for x in again.study.front] == [x.design for x in pareto_run.study.front]
    assert (d / "pareto.csv").read_bytes() == (pareto_run.run_dir / "pareto.csv").read_bytes()


def test_a_resume_loads_no_fmu_the_folder_names_unless_told(finished, fmu_path, tmp_path):
    d = copy(finished, tmp_path)
    evil = tmp_path / "evil.fmu"  # another FMU file, its sha256 forged into the folder
    shutil.copy(fmu_path, evil)
    with open(evil, "ab") as f:
        f.write(b"\0")
    sha = hashlib.sha256(evil.read_bytes()).hexdigest()
    forge(d, lambda ck: ck["fmu"].update(path=str(evil), sha256=sha))
    message = refused(d, "--trust-fmu", trust_fmu=False)
    assert str(evil) in message and "--fmu" in message
    # The user's own FMU is not the one the run started with (by sha256): refused too.
    refused(d, "is not the FMU this run started with", fmu=str(fmu_path), trust_fmu=False)


def test_a_resume_with_the_fmu_given_needs_no_trust(finished, fmu_path, tmp_path):
    d = copy(finished, tmp_path)
    again = resume_campaign(d, progress=False, fmu=str(fmu_path))
    assert again.best.design == finished.best.design
    p = subprocess.run([sys.executable, "-m", "optimizer", "resume", str(d), "--quiet"],
                       env=ENV, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "--trust-fmu" in p.stderr and p.stderr.count("\n") == 1


# -- 2. no link is followed, nothing written before the checkpoint is checked -------------------

@pytest.mark.parametrize("name", ["lock", "evaluations.jsonl", "history.jsonl",
                                  "checkpoint.json"])
def test_a_link_in_a_run_folder_is_refused_and_its_target_untouched(finished, tmp_path, name):
    d = copy(finished, tmp_path)
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious\n" * 100)
    if name != "lock":
        shutil.copy(d / name, victim)
    before = victim.read_bytes()
    if name == "evaluations.jsonl":  # a checkpoint counting 0 bytes would truncate it
        forge(d, lambda ck: ck["records"].update(count=0, bytes=0,
                                                 sha256=hashlib.sha256(b"").hexdigest()))
    (d / name).unlink(missing_ok=True)
    (d / name).symlink_to(victim)
    refused(d, "is a symbolic link")
    assert victim.read_bytes() == before


def test_a_refused_checkpoint_leaves_the_folder_as_it_was(finished, tmp_path):
    d = copy(finished, tmp_path)
    (d / "lock").write_text("process 1 on the archive\n")
    forge(d, lambda ck: ck.update(format=99))
    refused(d, "has format 99")
    assert (d / "lock").read_text() == "process 1 on the archive\n"


def test_a_fifo_in_a_run_folder_is_refused_without_hanging(finished, tmp_path):
    d = copy(finished, tmp_path)
    (d / "history.jsonl").unlink()
    os.mkfifo(d / "history.jsonl")
    refused(d, "history.jsonl is not a regular file")


# -- 3. what is restored is what the seed and the config give -----------------------------------

def test_a_forged_optimum_outside_the_box_is_refused(finished, tmp_path):
    d = copy(finished, tmp_path)

    def edit(ck):
        ck["state"]["gbest_x"][0] = 1e12
        ck["state"]["gbest_f"] = 0.5
    forge(d, edit)
    refused(d, "the swarm's state is not what its records give")


def test_a_forged_design_is_refused(finished, tmp_path):
    d = copy(finished, tmp_path)
    forge_records(d, lambda rows: rows[3]["design"].update(k_sf=1e12))
    refused(d, "record 3: its design is not the one the study asks there")


def test_a_forged_objective_is_refused(finished, tmp_path):
    d = copy(finished, tmp_path)
    forge_records(d, lambda rows: rows[2].update(objective=0.001))
    refused(d, "record 2: objective 0.001 is not what its metrics give")


def test_a_consistently_forged_sweep_record_is_found_by_simulating_it(sweep_run, tmp_path):
    d = copy(sweep_run, tmp_path)
    problem = config.from_dict(sweep_run.config).problem()
    best = sweep_run.best.design

    def edit(rows):
        # The worst point made the best: metrics and objective consistent with each other.
        worst = max((r for r in rows if r["design"] != best), key=lambda r: r["objective"])
        metrics = {k: v / 100 for k, v in worst["metrics"].items()}
        worst["metrics"] = metrics
        worst["objective"] = problem.rescore(worst["design"], metrics, "ok", "").objective
    forge_records(d, edit)
    before = (d / "result.json").read_bytes()
    refused(d, "but its design simulates to")
    assert (d / "result.json").read_bytes() == before


def test_a_broken_study_state_is_one_line(pareto_run, tmp_path):
    d = copy(pareto_run, tmp_path)
    forge(d, lambda ck: ck.update(state={"search": base64.b64encode(b"garbage").decode()}))
    refused(d, "is damaged: the search's state is not what its records give")


@pytest.mark.parametrize("edit, expected", [
    (lambda rows: rows[1]["metrics"].update(a_p_w_rms=[1]), "is not a number"),
    (lambda rows: rows[1].update(status="fine"), "status 'fine' is not one of"),
    (lambda rows: rows[1].update(index=7), "record 1 is not record 1 of batch 0"),
    (lambda rows: rows.pop(), "the last batch has 3 of its 4 records"),
    (lambda rows: rows.append(rows[0]), "record 12: the study was complete before it"),
])
def test_records_that_do_not_fit_are_one_line(finished, tmp_path, edit, expected):
    d = copy(finished, tmp_path)
    forge_records(d, edit)
    refused(d, expected)


# -- 4. a folder appears with its first checkpoint --------------------------------------------

KILL_BEFORE_FIRST_COMMIT = """
import os, sys
from optimizer import store
from optimizer.__main__ import main
def commit(self, body, records, history):
    os._exit(9)  # as a kill -9 between making the folder and committing in it
store.RunStore.commit = commit
sys.exit(main(sys.argv[1:]))
"""


def test_a_kill_before_the_first_commit_leaves_no_unresumable_folder(fmu_path, tmp_path):
    out = tmp_path / "runs"
    args = ["--fmu", str(fmu_path), "--swarm-size", "4", "--iterations", "1", "--workers", "1",
            "--quiet", "--out", str(out)]
    p = subprocess.run([sys.executable, "-c", KILL_BEFORE_FIRST_COMMIT, *args], env=ENV,
                       capture_output=True, timeout=300)
    assert p.returncode == 9, p.stderr[-2000:]
    visible = [x for x in out.iterdir() if not x.name.startswith(".")]
    assert all((x / "checkpoint.json").is_file() for x in visible), visible
    # The next run in the same folder sweeps what the killed one left (once it is a minute
    # old: a younger one may be another run's, being made).
    [left] = [x for x in out.iterdir() if x.name.startswith(".")]
    os.utime(left, (left.stat().st_atime, left.stat().st_mtime - 120))
    result = run_campaign(small(fmu_path, out, iterations=1), progress=False)
    assert sorted(out.iterdir()) == [result.run_dir]
    assert resume_campaign(result.run_dir, progress=False, fmu=str(fmu_path)).evaluations == 8


# -- 6. data files: resolved beside the config, recorded, pinned, checked -----------------------

def write_road(path: Path, scale: float = 1.0) -> Path:
    """A measured road long enough for 1 s at 20 m/s: 2 cm waves, 0.1 m apart."""
    import math
    rows = [f"{0.1 * i:.1f},{scale * 0.02 * math.sin(0.5 * i):.6f}" for i in range(400)]
    path.write_text("distance,height\n" + "\n".join(rows) + "\n")
    return path


ROAD_TOML = """
name = "measured"
[fmu]
stop_time = 1.0
[fmu.parameters]
road = 3
road_file = "roads/road.csv"
road_x0 = 3.0
V = 20.0
[design]
k_sf = [20000.0, 50000.0]
c_sf = [500.0, 2000.0]
[objective]
terms = [{ output = "a_p", reduction = "absmax", weight = 1.0, running_output = "a_p_absmax" }]
[pso]
swarm_size = 4
iterations = 2
[run]
workers = 1
seed = 1
"""


@pytest.fixture
def road_config(tmp_path, fmu_path):
    """A study over a measured road named relative to its config file, in its own folder."""
    folder = tmp_path / "study"
    (folder / "roads").mkdir(parents=True)
    write_road(folder / "roads" / "road.csv")
    path = folder / "measured.toml"
    path.write_text(ROAD_TOML.replace("[fmu]", f"[fmu]\npath = {json.dumps(str(fmu_path))}"))
    return path


def test_a_relative_road_file_is_taken_from_the_config_files_folder(road_config, tmp_path,
                                                                    monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cfg = config.load(road_config)
    road = road_config.parent / "roads" / "road.csv"
    assert cfg.fmu.parameters["road_file"] == str(road)
    result = run_campaign(cfg.with_overrides(out=str(tmp_path / "runs")), progress=False)
    assert result.failed_count == 0
    [recorded] = result.provenance["data_files"]
    assert recorded == {"where": "fmu.parameters.road_file", "path": str(road),
                        "size": road.stat().st_size,
                        "sha256": hashlib.sha256(road.read_bytes()).hexdigest()}
    ck = json.loads((result.run_dir / "checkpoint.json").read_text())
    assert ck["provenance"]["data_files"] == [recorded]


def test_a_missing_road_file_is_refused_before_anything_runs(road_config, tmp_path):
    (road_config.parent / "roads" / "road.csv").unlink()
    out = tmp_path / "runs"
    with pytest.raises(ConfigError) as info:
        run_campaign(config.load(road_config).with_overrides(out=str(out)), progress=False)
    assert str(info.value) == (f"fmu.parameters.road_file = "
                               f"'{road_config.parent / 'roads' / 'road.csv'}': cannot be read "
                               f"(No such file or directory)")
    assert not out.exists()


def test_a_road_file_replaced_during_the_run_stops_it_and_is_refused_on_resume(
        road_config, tmp_path, monkeypatch):
    from optimizer import executor as executor_mod
    road = road_config.parent / "roads" / "road.csv"
    real_map = executor_mod.WorkerPool.map
    calls = []

    def map_then_replace(self, designs, conditions=None):
        out = real_map(self, designs, conditions)
        calls.append(1)
        if len(calls) == 2:
            write_road(road, scale=2.0)  # another road, same length
        return out

    monkeypatch.setattr(executor_mod.WorkerPool, "map", map_then_replace)
    with pytest.raises(ConfigError) as info:
        run_campaign(config.load(road_config).with_overrides(out=str(tmp_path / "runs")),
                     progress=False)
    message = str(info.value)
    assert "is not the file this run started with" in message and "\n" not in message
    assert "it changed during the run" in message
    monkeypatch.setattr(executor_mod.WorkerPool, "map", real_map)
    [run_dir] = (tmp_path / "runs").iterdir()
    assert json.loads((run_dir / "checkpoint.json").read_text())["history"]["count"] == 2
    refused(run_dir, "fmu.parameters.road_file = ")
    write_road(road)  # the run's road back: the run goes on
    resumed = resume_campaign(run_dir, progress=False, trust_fmu=True)
    full = run_campaign(config.load(road_config).with_overrides(out=str(tmp_path / "full")),
                        progress=False)
    assert (resumed.best.design, resumed.history) == (full.best.design, full.history)


def test_workers_read_the_road_files_bytes_not_the_path(road_config, tmp_path):
    """The executor ships the bytes it read at the start (to Dask workers too): the file
    may be gone, or on no worker's disk."""
    from optimizer.campaign import checked
    from optimizer.dask_executor import DaskExecutor
    from optimizer.executor import WorkerPool
    cfg = config.load(road_config)
    spec, _, _ = checked(cfg, Path(cfg.fmu.path))
    design = [[30000.0, 1000.0]]
    local = WorkerPool(spec, 1)
    dask = DaskExecutor(spec, workers=1)
    try:
        (road_config.parent / "roads" / "road.csv").unlink()
        a, = local.map(design)
        b, = dask.map(design)
    finally:
        local.close()
        dask.close()
    assert a.ok and b.ok, (a.reason, b.reason)
    assert a.metrics == b.metrics


# -- 5. a derived time limit scores designs, not a cold worker -----------------------------------


@pytest.fixture(scope="module")
def slow_fmu(test_fmus) -> Path:
    return test_fmus["Slow"]


def slow_study(fmu: Path, out: Path, **parameters) -> dict:
    return {"name": "slow",
            "fmu": {"path": str(fmu), "stop_time": 1.0, "output_interval": 1.0,
                    "parameters": {"cold": 0.0, "slow": 0.0, "threshold": 2.0, **parameters}},
            "design": {"x": [0.0, 1.0]},
            "objective": {"terms": [{"output": "y", "reduction": "max", "weight": 1.0,
                                     "running_output": "y"}]},
            "pso": {"swarm_size": 6, "iterations": 3},
            "run": {"seed": 3, "workers": 1, "out": str(out)},
            "baseline": {"x": 0.5}}


@pytest.fixture
def short_limits(monkeypatch):
    """A derived limit of 0.5 s (the floor: 1 x a millisecond median is less), a cold
    evaluation allowed 6 s."""
    from optimizer import executor as executor_mod
    monkeypatch.setattr(executor_mod.TimeLimit, "FLOOR", 0.5)
    monkeypatch.setattr(executor_mod.TimeLimit, "FACTOR", 1.0)
    monkeypatch.setattr(executor_mod.TimeLimit, "START", 6.0)
    return executor_mod


def test_a_resumed_run_does_not_time_out_its_cold_workers(slow_fmu, tmp_path, short_limits,
                                                         monkeypatch):
    # Each worker process spends 2 s on its first evaluation: 4 x the derived limit.
    d = slow_study(slow_fmu, tmp_path / "full", cold=2.0)
    full = run_campaign(config.from_dict(d), progress=False)
    assert full.failed_count == 0 and full.best.status == "ok"
    real_map = short_limits.WorkerPool.map
    calls = []

    def interrupting(self, designs, conditions=None):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real_map(self, designs, conditions)

    monkeypatch.setattr(short_limits.WorkerPool, "map", interrupting)
    with pytest.raises(Exception) as info:
        run_campaign(config.from_dict({**d, "run": {**d["run"], "out": str(tmp_path / "cut")}}),
                     progress=False)
    monkeypatch.setattr(short_limits.WorkerPool, "map", real_map)
    resumed = resume_campaign(info.value.run_dir, progress=False, trust_fmu=True)
    rows = [json.loads(x) for x in (resumed.run_dir / "evaluations.jsonl").read_text().splitlines()]
    assert [r["status"] for r in rows] == ["ok"] * len(rows)
    assert resumed.best.status == resumed.baseline.status == "ok"
    assert (resumed.best.design, resumed.history) == (full.best.design, full.history)


def test_a_slow_design_gets_a_longer_second_try_and_a_hang_is_scored(slow_fmu, short_limits):
    from optimizer.campaign import plant_spec
    from optimizer.executor import TimeLimit, WorkerPool
    cfg = config.from_dict(slow_study(slow_fmu, Path("."), slow=1.5, threshold=0.8))
    limit = TimeLimit.create(0)
    pool = WorkerPool(plant_spec(cfg, slow_fmu), 1, limit)
    try:
        assert all(ev.ok for ev in pool.map([[0.1 + 0.01 * i] for i in range(12)]))
        assert limit.current == 0.5
        # 1.5 s is past the derived limit: tried again with 10 x 0.5 s, it is scored.
        [ev] = pool.map([[0.9]])
        assert ev.ok and list(ev.metrics.values()) == [(0.9 - 0.3) ** 2]
    finally:
        pool.close()
    cfg = config.from_dict(slow_study(slow_fmu, Path("."), slow=60.0, threshold=0.8))
    limit = TimeLimit.create(0)
    pool = WorkerPool(plant_spec(cfg, slow_fmu), 1, limit)
    try:
        pool.map([[0.1 + 0.01 * i] for i in range(12)])
        [ev] = pool.map([[0.9]])  # 60 s: past both tries
        # The second try runs in a fresh (cold) worker: the larger of 10 x 0.5 s and START.
        assert (ev.status, ev.reason) == ("timeout", "timeout after 6 s")
    finally:
        pool.close()


# -- 7. no read without end; 10. one line for values that make no road --------------------------

def cli(argv, capsys) -> tuple[int, str, str]:
    from optimizer.__main__ import main
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_an_fmu_that_is_a_device_or_a_fifo_is_refused_in_one_line(tmp_path, capsys):
    fifo = tmp_path / "fifo.fmu"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        code, out, err = cli(["simulate", "--fmu", path], capsys)
        assert (code, out, err) == (2, "", f"error: fmu.path = '{path}': not a regular file\n")


@pytest.mark.parametrize("kind", ["device", "fifo", "folder"])
def test_a_road_file_that_is_not_a_regular_file_is_refused_in_one_line(fmu_path, tmp_path,
                                                                       capsys, kind):
    from fmu_src.road import RoadFileError, read_road_file
    path = {"device": Path("/dev/zero"), "fifo": tmp_path / "road.csv",
            "folder": tmp_path}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    code, out, err = cli(["simulate", "--fmu", str(fmu_path), "road=3", f"road_file={path}"],
                         capsys)
    assert (code, out) == (2, "")
    assert err == f"error: fmu.parameters.road_file = '{path}': not a regular file\n"
    with pytest.raises(RoadFileError, match="not a regular file"):  # the FMU's own reader
        read_road_file(str(path))


def test_a_road_file_above_the_cap_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from fmu_src import road
    from optimizer import datafiles
    path = write_road(tmp_path / "road.csv")
    monkeypatch.setattr(road, "ROAD_FILE_MAX", 1000)
    with pytest.raises(road.RoadFileError, match="more than the 0 MB a road file may have"):
        road.read_road_file(str(path))
    with pytest.raises(datafiles.DataFileError, match="bytes, more than the 0 MB"):
        datafiles.read(path, "road_file", cap=1000)


def test_a_road_file_that_is_not_utf8_names_its_line(tmp_path):
    from fmu_src.road import RoadFileError, read_road_file
    path = tmp_path / "latin1.csv"
    path.write_bytes("distance,height\n0,0\n1,0.01\n2,0.02 # Straße\n".encode("latin-1"))
    with pytest.raises(RoadFileError) as info:
        read_road_file(str(path))
    assert str(info.value) == (f"road_file {str(path)!r} line 4: byte 0xdf at column 14 is not "
                               f"UTF-8 (save the file as UTF-8 CSV)")


@pytest.mark.parametrize("args, message", [
    (["road=2", "road_x0=nan"],
     "fmu.parameters.road_x0 = nan must be a finite number (the FMU's range is [-1e+09, 1e+09])"),
    (["V=inf"], "fmu.parameters.V = inf must be a finite number (the FMU's range is (0, inf))"),
    (["road=2", "road_x0=-1e17"],
     "fmu.parameters.road_x0 = -1e+17 is outside the FMU's range [-1e+09, 1e+09]"),
    (["road=2", "road_x0=1e20"],
     "fmu.parameters.road_x0 = 1e+20 is outside the FMU's range [-1e+09, 1e+09]"),
    (["road=2", "road_x0=-1e20"],
     "fmu.parameters.road_x0 = -1e+20 is outside the FMU's range [-1e+09, 1e+09]"),
])
def test_values_that_make_no_road_are_one_line(fmu_path, capsys, args, message):
    code, out, err = cli(["simulate", "--fmu", str(fmu_path), *args], capsys)
    assert (code, out, err) == (2, "", f"error: {message}\n")


def test_a_road_driven_beyond_where_a_double_resolves_it_is_named(fmu_path, capsys):
    code, out, _ = cli(["simulate", "--fmu", str(fmu_path), "road=2", "V=1e9"], capsys)
    assert code == 1
    assert out.splitlines()[-1].endswith(
        "road = 2: the front wheel is at 3e+09 m at t = 3 s (road_x0 = 0 m, V = 1e+09 m/s); "
        "a profile road is resolved only within +-1e+09 m (a double's spacing at 3e+09 m is "
        "4.76837e-07 m)")


# -- 8. a campaign's memory does not grow with its designs ----------------------------------------

def test_a_campaigns_memory_does_not_grow_with_its_designs(fmu_path, tmp_path, monkeypatch):
    """Python memory held at each commit (tracemalloc): what a campaign keeps per design
    lives in its run folder. A record of the paper study is about 3 kB in memory."""
    import tracemalloc
    from optimizer import store
    held = []
    real = store.RunStore.commit

    def commit(self, body, records, history):
        real(self, body, records, history)
        held.append(tracemalloc.get_traced_memory()[0])

    monkeypatch.setattr(store.RunStore, "commit", commit)
    tracemalloc.start()
    try:
        run_campaign(small(fmu_path, tmp_path, swarm_size=20, iterations=10), progress=False)
    finally:
        tracemalloc.stop()
    # From the third commit (everything imported, the limit derived) to the last: 160 designs.
    per_design = (held[-1] - held[3]) / (20 * (len(held) - 4))
    print(f"{per_design:.0f} bytes per design")
    assert per_design < 500, f"{per_design:.0f} bytes per design"


def test_a_workers_first_evaluation_in_a_new_scenario_is_not_timed_by_another(slow_fmu,
                                                                             short_limits):
    """A scenario whose first evaluation in a worker is slow (a long road file to read) is
    not held to the limit derived from another scenario's warm evaluations."""
    from dataclasses import replace
    from optimizer.campaign import plant_spec
    from optimizer.executor import TimeLimit, WorkerPool
    from optimizer.plant import Condition
    cfg = config.from_dict(slow_study(slow_fmu, Path("."), cold=2.0))
    spec = replace(plant_spec(cfg, slow_fmu), conditions=(
        Condition((("road", 1.0),)), Condition((("road", 2.0),))))
    limit = TimeLimit.create(0)
    pool = WorkerPool(spec, 1, limit)
    try:
        assert all(ev.ok for ev in pool.map([[0.1 + 0.01 * i] for i in range(12)], [0] * 12))
        assert limit.current == 0.5
        evs = pool.map([[0.1 + 0.01 * i] for i in range(4)], [1] * 4)
        assert [ev.status for ev in evs] == ["ok"] * 4, evs[0].reason
    finally:
        pool.close()


@pytest.mark.parametrize("value, is_file", [
    ("road.csv", True), ("roads/r", True), ("/abs/r", True),
    ("", False), ("abc", False), ("iso8608", False), ("v1.2", False), ("0.5", False),
])
def test_which_string_values_are_data_files(value, is_file, tmp_path):
    from optimizer.datafiles import looks_like_file
    assert looks_like_file(value, tmp_path) is is_file
    (tmp_path / "plain").write_text("x")  # an existing file is one whatever its name
    assert looks_like_file("plain", tmp_path)
