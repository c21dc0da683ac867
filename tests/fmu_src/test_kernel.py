"""The compiled kernel (fmu_src.kernel): same results as the pure-Python path, one signature,
and a JIT cost paid once per machine (numba's on-disk cache survives FMU re-extraction)."""
from __future__ import annotations

import array
import json
import math
import os
import random
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fmu_src import model, reference

ROOT = Path(__file__).resolve().parents[2]
#: The paper's design box: the study's, not the model's (optimizer/paper.toml, [design]).
DESIGN_BOX = tomllib.loads((ROOT / "optimizer" / "paper.toml").read_text())["design"]
numba = pytest.importorskip("numba")
TABLE2 = reference.load().designs["table2"]  # the paper's published optimum

RTOL = 1e-12


def _designs():
    rng = random.Random(4)
    designs = [("unoptimized", dict(model.UNOPTIMIZED)), ("table2", dict(TABLE2))]
    for i in range(4):
        designs.append((f"random{i}", {k: rng.uniform(*DESIGN_BOX[k])
                                       for k in model.DESIGN_NAMES}))
    designs.append(("table2-ride-measures-off", {**TABLE2, "ride_measures": 0}))
    return designs


def _close(a, b):
    return a == b or abs(a - b) <= RTOL * max(abs(a), abs(b)) or (math.isnan(a) and math.isnan(b))


@pytest.fixture(scope="module")
def kernel(tmp_path_factory, monkeypatch_module):
    monkeypatch_module.setenv("HALFCAR_CACHE_DIR", str(tmp_path_factory.mktemp("kcache")))
    if os.environ.get("HALFCAR_NUMBA", "1") == "0":
        pytest.skip("numba disabled by HALFCAR_NUMBA=0")
    from fmu_src import kernel
    kernel.load()
    assert kernel.COMPILED, kernel.INFO
    return kernel


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


@pytest.mark.parametrize("name,design", _designs(), ids=[n for n, _ in _designs()])
def test_compiled_matches_pure_python(kernel, name, design):
    pure = model.simulate(design)
    fast = model.simulate(design, advance_fn=kernel.advance)
    assert pure.ok and fast.ok
    for key, value in pure.metrics.items():
        assert _close(fast.metrics[key], value), (key, fast.metrics[key], value)
    for a, b in zip(fast.y, pure.y):
        assert _close(a, b), (a, b)


def test_external_road_and_divergence_match(kernel):
    p = model.parameter_tuple({})
    r = (0.5, 0.01, 0.2, -0.01, 0.1)
    m, _ = model.start(p, 0, r, model.NO_TABLE, 0.5)
    args = (model.ZERO_STATE, m, p, 0, r, model.NO_TABLE, 0.5, 1e-3, 200)
    fast, pure = kernel.advance(*args), model.advance(*args)
    for part_fast, part_pure in zip(fast[:3], pure[:3]):
        assert all(_close(a, b) for a, b in zip(part_fast, part_pure))
    # a step far too large for the tire stiffness: both paths report divergence
    design = model.parameter_tuple({})
    rb = model.bump_road(design)
    mb, _ = model.start(design, 1, rb, model.NO_TABLE, 0.0)
    args = (model.ZERO_STATE, mb, design, 1, rb, model.NO_TABLE, 0.0, 0.5, 200)
    assert kernel.advance(*args)[3] is False
    assert model.advance(*args)[3] is False


def test_road_samples_in_tables_of_any_length_give_one_table_of_all_steps(kernel, monkeypatch):
    """Simulation.step hands the kernel the road sampled at the RK4 stage times (road_samples), in
    one table kept per process or in tables of at most CHUNK_STEPS steps (advance); on the
    bump, an ISO 8608 road and a road file, from t0 = 0 and from another start, compiled and
    pure Python: bit for bit the state, metrics and accelerations of one table of all steps,
    and the compiled results those of the pure-Python path (the kernel uses no fast-math
    flags)."""
    from fmu_src import iso8608
    p = model.parameter_tuple(TABLE2)
    n, h = 500, 1e-3
    wheelbase = p[model.P.L_f] + p[model.P.L_r]
    xs = [0.0, 1.0, 2.5, 4.0, 30.0]
    file_tab = array.array("d", [v for x in xs for v in (x, 0.01 * math.sin(x))])
    roads = [(1, model.bump_road(p), model.NO_TABLE),
             (2, (7.0, 22.2, wheelbase, 1 / iso8608.DX, float(iso8608.GRID)),
              iso8608.table(3, 2)),
             (3, (3.0, 10.0, wheelbase, (len(xs) - 1) / (xs[-1] - xs[0]), float(len(xs))),
              file_tab)]
    for road, r, tab in roads:
        for t0 in (0.0, 0.123):
            m, _ = model.start(p, road, r, tab, t0)
            samples, fast_samples = model.sample_table(n), model.sample_table(n)
            model.road_samples(samples, road, r, tab, t0, h, 0, n)
            kernel.road_samples(fast_samples, road, r, tab, t0, h, 0, n)
            assert fast_samples == samples
            whole = model.integrate(model.ZERO_STATE, m, p, samples, h, n)
            fast = kernel.integrate(model.ZERO_STATE, m, p, fast_samples, h, n)
            assert whole[3] and fast[3]
            for chunk in (n, 7, 1):
                monkeypatch.setattr(model, "CHUNK_STEPS", chunk)
                assert model.advance(model.ZERO_STATE, m, p, road, r, tab, t0, h, n) == whole
                assert kernel.advance(model.ZERO_STATE, m, p, road, r, tab, t0, h, n) == fast, \
                    (road, t0, chunk)
            for part_fast, part_pure in zip(fast[:3], whole[:3]):
                assert all(_close(a, b) for a, b in zip(part_fast, part_pure)), (road, t0)


def test_one_signature(kernel):
    """The slave's argument types map onto the one compiled signature: no recompilation."""
    p = model.parameter_tuple({})
    r = model.bump_road(p)
    m, _ = model.start(p, 1, r, model.NO_TABLE, 0.0)
    tab = model.sample_table(10)
    kernel.road_samples(tab, 1, r, model.NO_TABLE, 0.0, 1e-3, 0, 10)
    kernel.road_samples(tab, True, r, model.NO_TABLE, 0, 1e-3, 0, 10)  # bool/int for int/float
    kernel.integrate(model.ZERO_STATE, m, p, tab, 1e-3, 10)
    kernel.integrate(model.ZERO_STATE, m, p, tab, 1e-3, True)
    kernel.integrate((0,) * 10, m, p, tab, 1e-3, 10)          # ints inside a tuple
    for name in ("integrate", "road_samples"):
        assert len(getattr(kernel, name).signatures) == 1
        assert len(getattr(kernel, name).overloads) == 1


def _run(code: str, **env) -> dict:
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=full_env, timeout=300, cwd=ROOT)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    assert lines, out.stdout + out.stderr
    return json.loads(lines[-1])


# A fresh process that loads the FMU with fmpy (extracted into a new temp folder), runs one
# doStep of 3 s and prints the metrics and the kernel the FMU used, then leaves with os._exit
# (the exit path itself is tested in test_exit.py and test_fmu.py).
FMU_SCRIPT = r"""
import json, os, shutil, sys, tempfile
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
unzipdir = extract(fmu, tempfile.mkdtemp(prefix="halfcar_test_"))
s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="k")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
design = json.loads(sys.argv[2])
s.setReal([vr[k] for k in design], list(design.values()))
s.exitInitializationMode()
s.doStep(0.0, 3.0)
names = %r
metrics = dict(zip(names, s.getReal([vr[n] for n in names])))
k = sys.modules["halfcar_core.kernel"]
stats = {}
if k.COMPILED:
    st = k.integrate.stats
    stats = {"hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}
print(json.dumps({"metrics": metrics, "compiled": k.COMPILED, "info": k.INFO, "stats": stats}))
sys.stdout.flush()
shutil.rmtree(unzipdir, ignore_errors=True)  # the binary stays mapped; its file may go
os._exit(0)
""" % (model.METRIC_NAMES,)


def _fmu_run(fmu_path, design, **env):
    code = FMU_SCRIPT.replace("sys.argv[1]", repr(str(fmu_path))).replace(
        "sys.argv[2]", repr(json.dumps(design)))
    return _run(code, **env)


@pytest.mark.parametrize("name,design", _designs()[:3], ids=[n for n, _ in _designs()[:3]])
def test_fmu_paths_agree(fmu_path, tmp_path, name, design):
    cache = str(tmp_path / "cache")
    fast = _fmu_run(fmu_path, design, HALFCAR_CACHE_DIR=cache)
    pure = _fmu_run(fmu_path, design, HALFCAR_CACHE_DIR=cache, HALFCAR_NUMBA="0")
    assert fast["compiled"] is True, fast["info"]
    assert pure["compiled"] is False and "HALFCAR_NUMBA=0" in pure["info"]
    for key, value in pure["metrics"].items():
        assert _close(fast["metrics"][key], value), (key, fast["metrics"][key], value)
    ref = model.simulate(design).metrics
    for key, value in ref.items():
        assert _close(pure["metrics"][key], value), key


def test_cache_survives_fmu_reextraction(fmu_path, tmp_path):
    """First process compiles and writes the cache; a second one (new extraction) only loads."""
    cache = tmp_path / "cache"
    first = _fmu_run(fmu_path, model.UNOPTIMIZED, HALFCAR_CACHE_DIR=str(cache))
    assert first["compiled"] and first["stats"] == {"hits": 0, "misses": 1}, first
    index = list(cache.glob("*/halfcar_kernel_*/__pycache__/model.integrate-*.nbi"))
    data = list(cache.glob("*/halfcar_kernel_*/__pycache__/model.integrate-*.nbc"))
    assert len(index) == 1 and len(data) == 1, sorted(map(str, cache.rglob("*")))
    second = _fmu_run(fmu_path, model.UNOPTIMIZED, HALFCAR_CACHE_DIR=str(cache))
    assert second["stats"] == {"hits": 1, "misses": 0}, second
    assert second["metrics"] == first["metrics"]
    # the development tree shares the cache folder (same sources, same key)
    dev = _run("import json; from fmu_src import kernel; kernel.load(); st = kernel.integrate.stats;"
               "print(json.dumps({'hits': sum(st.cache_hits.values()),"
               " 'misses': sum(st.cache_misses.values())}))", HALFCAR_CACHE_DIR=str(cache))
    assert dev == {"hits": 1, "misses": 0}


def test_cache_key_follows_sources(tmp_path):
    """The cache folder is named by the sources' hash and written atomically (no temp left)."""
    from fmu_src import kernel
    key = kernel.source_digest()[:16]
    package = kernel._stage_sources(tmp_path, key)
    assert package == tmp_path / key / f"halfcar_kernel_{key}"
    again = kernel._stage_sources(tmp_path, key)
    assert again == package
    assert sorted(p.name for p in tmp_path.iterdir()) == [key]
    for name in kernel.SOURCES:
        assert (package / name).stat().st_mtime == kernel.FIXED_MTIME
    (package / "model.py").write_text("# tampered\n")
    with pytest.raises(OSError):
        kernel._stage_sources(tmp_path, key)


def test_pure_path_flag():
    out = _run("import json; from fmu_src import kernel;"
               "print(json.dumps({'c': kernel.COMPILED, 'same': kernel.integrate is"
               " __import__('fmu_src.model', fromlist=['x']).integrate, 'info': kernel.INFO}))",
               HALFCAR_NUMBA="0")
    assert out["c"] is False and out["same"] is True and "HALFCAR_NUMBA=0" in out["info"]


def test_fmu_without_numba(fmu_path, tmp_path):
    """numba unimportable in the host Python (as if not installed): the FMU runs pure Python."""
    code = "import sys; sys.modules['numba'] = None\n" + FMU_SCRIPT.replace(
        "sys.argv[1]", repr(str(fmu_path))).replace(
        "sys.argv[2]", repr(json.dumps(TABLE2)))
    out = _run(code, HALFCAR_CACHE_DIR=str(tmp_path / "cache"))
    assert out["compiled"] is False and "not importable" in out["info"], out["info"]
    ref = model.simulate(TABLE2).metrics
    assert all(_close(out["metrics"][k], v) for k, v in ref.items())
