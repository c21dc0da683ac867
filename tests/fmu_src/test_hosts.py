"""Both FMUs in hosts as strict as OMSimulator and fmpy: the native C host (``native/host.c``)
with a logger that aborts on a NULL category and formats an FMI 2.0 message as the printf
format, with accumulated time (``t += h``), refusing a NaN output; and the embedded
interpreter's package order. Each case is also a check of ``python -m fmu_src validate``
(``fmu_src/checks/tools.py``), run here alone on the freshly built FMUs.
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from fmu_src import chost, reference, shim
from fmu_src.checks import PASS, run_check, tools
from fmu_src.checks.harness import Fmu, free_instance
from fmu_src.validate import Context

pytestmark = pytest.mark.slow

needs_cc = pytest.mark.skipif(shim.compiler() is None, reason="no C compiler")
pytestmark = needs_cc

_REF = reference.load()


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return chost.compile_host(tmp_path_factory.mktemp("host") / "host")


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def fmu(request, fmu_path, fmu3_path, tmp_path) -> Fmu:
    loaded = Fmu(fmu_path if request.param == 2 else fmu3_path, tmp_path)
    if not (loaded.binary.parent / shim.INNER_NAME).is_file():
        pytest.skip("FMU built without the native shim")
    return loaded


def _refusals(host: Path, fmu: Fmu, road_file: str, case: str) -> chost.HostRun:
    spec = chost.refusals_spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token, fmu.vr,
                               road_file)
    return chost.run(host, "refusals", [spec, case], timeout=120)


def test_refusals_reach_a_logger_that_aborts_on_a_null_category(host, fmu, tmp_path):
    """OMSimulator builds a std::string from the category: pythonfmu 0.7's NULL on its fatal
    status aborts it (SIGABRT) at every refusal unless the shim relays a category. Every
    message must arrive with a category of the modelDescription's LogCategories, and the host
    live."""
    declared = {c.name for c in fmu.md.logCategories}
    for case in ("V", "dt", "terminate"):
        run = _refusals(host, fmu, str(tmp_path / "road.csv"), case)
        assert run.returncode == 0, run.tail()
        status = int(run.stdout.split()[2])
        assert status >= 3, run.stdout  # fmiError or fmiFatal: refused
        seen = tools._categories(fmu, run.log)[0]
        assert seen and set(seen) <= declared, (case, seen)


def test_a_percent_in_a_road_file_path_reaches_a_printf_logger_as_text(host, fmu, tmp_path):
    """fmpy (debug logging) and OMSimulator format an FMI 2.0 message with its varargs: a
    message passed as the format crashes them on a '%' in the road_file path (SIGSEGV)."""
    road_file = str(tmp_path / "100 %s %% %d" / "road.csv")
    run = _refusals(host, fmu, road_file, "road_file")
    assert f"road_file '{road_file}': cannot be read" in run.log, run.tail()
    assert run.returncode == 0 and int(run.stdout.split()[2]) >= 3, run.tail()


_FMPY_DEBUG = """
import sys, fmpy
try:
    fmpy.simulate_fmu(sys.argv[1], debug_logging=True, stop_time=0.1,
                      start_values={"road": 3, "road_file": sys.argv[2]})
except Exception as e:
    print("refused:", e)
import os; os._exit(0)
"""


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_a_percent_in_a_road_file_path_in_fmpy_with_debug_logging(version, fmu_path, fmu3_path,
                                                                  tmp_path):
    """fmpy's debug logging formats the message with its C logger: a message passed as the
    format kills the process there (exit 139)."""
    import subprocess
    import sys
    road_file = str(tmp_path / "no such %s %s %s" / "road.csv")
    proc = subprocess.run([sys.executable, "-c", _FMPY_DEBUG,
                           str(fmu_path if version == 2 else fmu3_path), road_file],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-500:]
    assert f"road_file '{road_file}': cannot be read" in proc.stdout
    assert "refused:" in proc.stdout


def _check(fn, path: Path, **kwargs) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        result = run_check(fn.__name__, fn, Context(path, Path(tmp), **kwargs))
    assert result.status == PASS, result.detail
    return result.detail


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_accumulated_host_time_gives_the_peaks_of_counted_time(version, fmu_path, fmu3_path):
    """A host that adds its step (0.49999999999998 after 500 steps of 1 ms) starts an RK4 step
    just before the bump's end; unsnapped, the step straddles the kink and a_v's peak reads
    7.369540062809 instead of 7.369542314842. The C host and fmpy, accumulated and counted,
    agree bit for bit, and with MODEL.md."""
    detail = _check(tools.check_c_host_accumulated_time, fmu_path if version == 2 else fmu3_path)
    a_v = float(detail.split("a_v_absmax ")[1].split()[0].rstrip(","))
    printed = _REF.printed["unoptimized"]["a_v_absmax"]
    assert f"{a_v:.{len(printed.split('.')[1])}f}" == printed


def test_accumulated_time_at_another_speed_in_fmpy(fmu_path, tmp_path):
    """At V = 15 m/s an unsnapped accumulated grid moves the seat's peak by 1.7e-6 (fmpy's
    low-level API, 1 ms steps): accumulated = counted, bit for bit."""
    fmu = Fmu(fmu_path, tmp_path)
    names = ["a_p_absmax", "a_p_max", "a_v_absmax", "a_p_w_crest", "F_tire_r_min"]
    got = {}
    for counted in (True, False):
        inst = fmu.slave({"V": 15.0})
        try:
            t, h = 0.0, 1e-3
            for k in range(3000):
                fmu.step(inst, t, h)
                t = (k + 1) * h if counted else t + h
            got[counted] = fmu.get(inst, names)
        finally:
            inst.terminate()
            free_instance(inst)
    assert abs(t - 3.0) > 1e-14  # the accumulated grid did drift
    assert got[False] == got[True]


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_no_output_is_nan_in_a_host_that_refuses_nan(version, fmu_path, fmu3_path):
    """OMSimulator takes a NaN from getReal as an error and writes no sample: co-simulation
    with the defaults and with ride_measures = 0 (its measures read 0, not computed), and
    FMI 3.0 Model Exchange (the peaks, MTVV, crest and minimum tire forces are running
    extrema over the accepted points there)."""
    path = fmu_path if version == 2 else fmu3_path
    assert "also with ride_measures = 0" in _check(tools.check_c_host_finite, path)
    if version == 3:
        _check(tools.check_c_host_me_finite, path)


def test_model_exchange_peaks_in_the_c_host_agree_with_co_simulation(fmu3_path, fmu_path):
    """The running extrema of Model Exchange (RK4 at 1 ms in the C host, over its accepted
    points) against co-simulation's over its internal 1 ms steps, on the bump: within
    ME_TOLERANCE (the ME host cuts its steps at the bump's kinks, co-simulation does not)."""
    from fmu_src.checks.halfcar import ME_TOLERANCE
    with tempfile.TemporaryDirectory() as tmp:
        ctx = Context(fmu3_path, Path(tmp), reference=fmu_path)
        result = run_check("me-finite", tools.check_c_host_me_finite, ctx)
        assert result.status == PASS, result.detail
        me = ctx._cache["c_host_me_outputs"]
        cs = ctx.cs_outputs(ctx.reference())
    for name in ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax", "a_p_mtvv",
                 "F_tire_f_min", "F_tire_r_min"):
        assert me[name] == pytest.approx(cs[name], rel=ME_TOLERANCE), name


def test_the_c_host_loads_the_build_environments_numpy(host, fmu_path, tmp_path):
    """The build environment's site-packages come before the base installation's in the
    shim's interpreter: numpy (which numba runs against) is the build environment's, where
    both have one."""
    fmu = Fmu(fmu_path, tmp_path)
    sites = shim.recorded_sites(fmu.dir / "resources")
    run = chost.run(host, "cs", [chost.spec(2, fmu.binary, fmu.dir / "resources", fmu.token,
                                            fmu.vr)], cwd=tmp_path)
    assert run.returncode == 0, run.tail()
    numpy_dir = tools._numpy_dir(run.kernel)
    if not numpy_dir:
        pytest.skip("the FMU's integration path loads no numpy here")
    assert numpy_dir in sites, (numpy_dir, sites)


def test_a_communication_point_within_the_tolerance_of_the_grid_or_a_kink_is_taken_as_it():
    """The snap (fmu_src.cosim.Simulation.snapped) on its own, on the FMU's slave class: the grid
    t_init + k dt, the bump's kinks off that grid (xi, xi + T), and points that are not near
    either (a host's own variable step) left as they are."""
    from fmu_src import model
    from fmu_src.HalfCarSeat import HalfCarSeat
    from fmu_src.slave import TIME_TOLERANCE
    s = HalfCarSeat(instance_name="snap")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    _, T, xi = model.bump_constants(22.2, 11.1, 1.2, 1.7)  # MODEL.md's bump, Table 1
    accumulated = 0.0
    for _ in range(500):
        accumulated += 1e-3
    assert accumulated != 0.5 and s._sim.snapped(accumulated, TIME_TOLERANCE) == 500 * 1e-3
    for kink in (xi, xi + T):
        assert kink != round(kink / 1e-3) * 1e-3  # not on the 1 ms grid
        for off in (-3e-15, 3e-15):
            assert s._sim.snapped(kink + off, TIME_TOLERANCE) == kink
    for t in (0.0123456, xi + 1e-9, 0.5 + 1e-10):
        assert s._sim.snapped(t, TIME_TOLERANCE) == t
