"""The first run on a fresh machine: where the project's FMU lives, the kernel compiled once
while the workers evaluate, what a Ctrl-C at start-up prints, the install's extras."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import pytest

from optimizer import ConfigError, config, halfcar, paper_config, run_campaign
from optimizer import campaign as campaign_mod

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty per-user cache (FMUs and kernels), as on a fresh machine."""
    root = tmp_path / "cache"
    monkeypatch.setenv("HALFCAR_CACHE_DIR", str(root))
    return root


# -- the project's FMU ------------------------------------------------------------------------

def test_the_default_fmu_is_one_per_machine_whatever_the_working_directory(
        fmu_path, cache, tmp_path, monkeypatch, capsys):
    from fmu_src import build as fmu_build
    built = []

    def fake_build(out):  # the real build is tested elsewhere: here, where it goes
        built.append(Path(out))
        Path(out).mkdir(parents=True, exist_ok=True)
        return Path(shutil.copy(fmu_path, Path(out) / fmu_build.FMU_NAME))

    monkeypatch.setattr(fmu_build, "build", fake_build)
    paths = []
    for here in ("one", "two"):
        (tmp_path / here).mkdir()
        monkeypatch.chdir(tmp_path / here)
        paths.append(halfcar.resolve_fmu(config.paper()))
        assert not (tmp_path / here / "build").exists()
    assert paths[0] == paths[1] and paths[0].is_file() and paths[0].is_absolute()
    assert paths[0].parent == cache / f"fmu-{fmu_build.source_key()[:16]}"
    assert built == [paths[0].parent]  # built once, then found from the other folder
    err = capsys.readouterr().err
    assert err.count("building the project's FMU") == 1 and str(paths[0]) in err


def test_the_fmu_cache_key_follows_the_sources(monkeypatch):
    from fmu_src import build as fmu_build
    key = fmu_build.source_key()
    assert fmu_build.source_key() == key
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")  # another build, another FMU
    assert fmu_build.source_key() != key


# -- the kernel compiled once -----------------------------------------------------------------

CHILD = textwrap.dedent("""
    import json, sys
    from fmu_src import kernel, model
    def run():
        r = model.simulate(None, advance_fn=kernel.advance)
        return [repr(v) for v in r.y] + [repr(v) for v in r.metrics.values()]
    kernel.load()
    first = (kernel.COMPILED, kernel.INFO, run())
    print(json.dumps(first), flush=True)
    sys.stdin.readline()  # the test lets the compiling process finish
    kernel.refresh()
    print(json.dumps((kernel.COMPILED, kernel.INFO, run())), flush=True)
""")


@pytest.mark.skipif(os.environ.get("HALFCAR_NUMBA", "1") == "0", reason="numba disabled")
def test_a_cold_kernel_compiles_in_one_process_while_another_runs_pure_python(cache):
    from fmu_src import kernel
    package = kernel.cache_package()
    assert not kernel.is_cached(package)
    lock = kernel._take_lock(kernel.lock_path(package))
    assert lock is not None
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # In this order, whatever the machine's speed: the other process finds the lock held
    # (by the test), then the compiler takes it over and finishes, then the other switches.
    other = subprocess.Popen([sys.executable, "-c", CHILD], env=env, stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        try:
            compiled, info, before = json.loads(other.stdout.readline())
            compiler = subprocess.Popen([sys.executable, "-c",
                                         "from fmu_src import kernel; kernel.compile_now()"],
                                        pass_fds=[lock], env=env)
        finally:
            os.close(lock)  # the compiler holds it now
        assert compiler.wait(timeout=600) == 0
        assert not compiled and "while another process compiles" in info
        assert kernel.is_cached(package)
        other.stdin.write("\n")
        other.stdin.flush()
        compiled, info, after = json.loads(other.stdout.readline())
        assert compiled and info.startswith("numba") and "cached in" in info
        assert after == before  # the two paths agree to the last bit
    finally:
        other.kill()
        other.wait()


@pytest.mark.skipif(os.environ.get("HALFCAR_NUMBA", "1") == "0", reason="numba disabled")
def test_the_campaign_says_it_compiles_and_the_result_is_that_of_a_warm_cache(
        fmu_path, cache, tmp_path, capsys):
    from fmu_src import kernel
    cfg = paper_config().with_overrides(fmu=str(fmu_path), swarm_size=4, iterations=2,
                                        workers=2, out=str(tmp_path / "cold"))
    cold = run_campaign(cfg, progress=False)
    err = capsys.readouterr().err
    assert err.count("compiling the kernel once for this machine") == 1
    package = kernel.cache_package()
    assert str(package) in err
    # The compiling process finishes by itself; wait for its lock, then run warm.
    deadline = time.monotonic() + 600
    while not kernel._lock_free(kernel.lock_path(package)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert kernel.is_cached(package)
    warm = run_campaign(cfg.with_overrides(out=str(tmp_path / "warm")), progress=False)
    assert "compiling" not in capsys.readouterr().err
    assert (warm.best.design, warm.best.objective, warm.history) == \
        (cold.best.design, cold.best.objective, cold.history)


def test_no_compile_is_started_for_a_foreign_fmu(cache, tmp_path):
    other = tmp_path / "other.fmu"
    import zipfile
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
    assert halfcar.kernel_warmup(other, say=pytest.fail) is None


# -- Ctrl-C at start-up -----------------------------------------------------------------------

def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                out.append(int(entry))
    return out


def _importing_numpy(pid: int) -> bool:
    """Whether process ``pid`` has mapped numpy's core library (it is importing modules)."""
    try:
        return "_multiarray_umath" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def test_ctrl_c_while_the_workers_start_prints_one_line(fmu_path, tmp_path):
    # A terminal's Ctrl-C signals the whole foreground process group: sent here the moment
    # a worker is importing its modules (an event, not a guessed delay).
    p = subprocess.Popen([sys.executable, "-m", "optimizer", "--fmu", str(fmu_path), "--out",
                          str(tmp_path), "--workers", "2", "--quiet"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, env={**os.environ, "HALFCAR_NUMBA": "0"})
    try:
        while p.poll() is None and not any(map(_importing_numpy, _children(p.pid))):
            time.sleep(0.002)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("interrupted"), err


def test_workers_are_not_in_the_campaign_s_process_group(fmu_path):
    from optimizer.executor import WorkerPool
    pool = WorkerPool(campaign_mod.plant_spec(config.paper(), fmu_path), 1)
    try:
        assert os.getpgid(pool._pool[0].process.pid) != os.getpgid(0)
    finally:
        pool.close()


def test_ctrl_c_after_the_first_checkpoint_gives_the_resume_hint(fmu_path, tmp_path,
                                                                 monkeypatch):
    import tqdm

    def interrupted(*args, **kwargs):  # Ctrl-C while the progress bar starts
        raise KeyboardInterrupt
    monkeypatch.setattr(tqdm, "tqdm", interrupted)
    cfg = paper_config().with_overrides(fmu=str(fmu_path), swarm_size=3, iterations=1,
                                        workers=1, out=str(tmp_path))
    stopped = _interrupted(lambda: run_campaign(cfg, progress=False))
    assert "continue with: python -m optimizer resume" in str(stopped)
    assert (stopped.run_dir / "checkpoint.json").is_file()
    monkeypatch.undo()
    resumed = campaign_mod.resume(stopped.run_dir, progress=False, fmu=str(fmu_path))
    assert resumed.evaluations == 3 * 2


def _interrupted(call) -> campaign_mod.CampaignInterrupted:
    """What ``call`` raises on a Ctrl-C; a bare KeyboardInterrupt (no hint) fails the test
    instead of stopping pytest."""
    try:
        call()
    except KeyboardInterrupt:
        pytest.fail("a bare KeyboardInterrupt: the user gets no resume hint")
    except campaign_mod.CampaignInterrupted as e:
        return e
    pytest.fail("no interruption")


def test_ctrl_c_while_a_resume_starts_its_workers_gives_the_resume_hint(fmu_path, tmp_path,
                                                                        monkeypatch):
    cfg = paper_config().with_overrides(fmu=str(fmu_path), swarm_size=3, iterations=1,
                                        workers=1, out=str(tmp_path))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(campaign_mod, "_iterate", interrupted)
    first = _interrupted(lambda: run_campaign(cfg, progress=False))
    monkeypatch.setattr(campaign_mod, "make_executor", interrupted)
    again = _interrupted(lambda: campaign_mod.resume(first.run_dir, progress=False,
                                                     fmu=str(fmu_path)))
    assert f"continue with: python -m optimizer resume {first.run_dir}" in str(again)


# -- output to a pipe that closes -------------------------------------------------------------

@pytest.mark.parametrize("argv", [["fmu_src", "variables"], ["optimizer", "config"],
                                  ["optimizer", "studies"]])
def test_a_reader_that_stops_early_gets_no_broken_pipe_traceback(argv):
    p = subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()  # like `| head` that has read enough: every write finds no reader
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert err == "" and p.returncode == 0


# -- road files -------------------------------------------------------------------------------

def test_a_semicolon_csv_gets_a_hint_on_the_separator(tmp_path):
    from fmu_src import road
    path = tmp_path / "excel.csv"
    path.write_text("distance;height\n0;0\n1,5;0,01\n")
    with pytest.raises(road.RoadFileError) as info:
        road.read_road_file(str(path))
    assert str(info.value) == (f"road_file {str(path)!r} line 1: no column 'distance' in the "
                               f"header (need distance, height); the header is separated by "
                               f"';': columns must be separated by commas")


# -- what `pip install .` installs ------------------------------------------------------------

def _project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_paper_campaign_needs_none_of_the_study_libraries(fmu_path, tmp_path):
    names = {d.split(">")[0].split("<")[0].split("=")[0].strip().lower()
             for d in _project()["dependencies"]}
    assert not names & {"scipy", "pymoo", "salib", "distributed", "pandas"}
    code = ("import sys; from optimizer.__main__ import main; rc = main(['--swarm-size', '2', "
            "'--iterations', '0', '--workers', '1', '--quiet', '--out', sys.argv[2], '--fmu', "
            "sys.argv[1]]); print(rc, [m for m in ('scipy', 'pymoo', 'SALib', 'distributed', "
            "'pandas') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code, str(fmu_path), str(tmp_path)],
                         capture_output=True, text=True, timeout=300,
                         env={**os.environ, "HALFCAR_NUMBA": "0"})
    assert out.stdout.splitlines()[-1] == "0 []", out.stderr


def test_the_test_extra_installs_every_extra():
    extras = _project()["optional-dependencies"]
    assert "halfcar-pso[studies,dask,validate]" in extras["test"]
    assert {"studies", "dask"} <= set(extras)


def test_a_study_without_its_library_is_a_one_line_error(monkeypatch):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pymoo" else real(name, *a))
    with pytest.raises(ConfigError) as info:
        run_campaign(config.named("pareto"), progress=False)
    assert str(info.value) == ("study.kind = 'pareto' needs pymoo, which is not installed: pip "
                               "install 'halfcar-pso[studies]' (or \".[studies]\" in a clone)")


def test_a_wheel_build_keeps_setuptools_out_of_the_fmus_build_folder(tmp_path):
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    src = tmp_path / "src"
    for name in files:
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    # As `pip install .` builds: in an isolated environment with the declared setuptools.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w",
                    str(tmp_path / "dist"), "."], cwd=src, check=True, capture_output=True)
    assert list((tmp_path / "dist").glob("halfcar_pso-*.whl"))
    assert sorted(p.name for p in (src / "build").iterdir()) == ["setuptools"]
