"""The FMU plant: running-peak and sampled reductions, failures as outcomes, reuse."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src import model, reference
from optimizer import paper_config
from optimizer.objective import Measure
from optimizer.plant import FmuPlant, ModelInfo, PlantError, PlantSpec

NAMES = model.DESIGN_NAMES
UNOPT = [model.UNOPTIMIZED[n] for n in NAMES]
TABLE2 = [reference.load().designs["table2"][n] for n in NAMES]


def paper_objective():
    return paper_config().objective


def spec(fmu_path, measures=None, **kw):
    return PlantSpec(str(fmu_path), NAMES, measures or paper_objective().measures, **kw)


def sampled(measures):
    """The same measures without their declared running outputs: the plant samples them."""
    return tuple(Measure(m.output, m.reduction) for m in measures)


def test_sampled_reductions_equal_the_running_peaks_on_the_same_grid(fmu_path):
    # At a 1 ms output interval with dt = 1 ms the samples are the internal steps, so
    # reducing sampled signals must give the FMU's own running peaks.
    measures = paper_config().measures
    assert all(m.running_output for m in measures)
    with FmuPlant(spec(fmu_path, measures)) as running, \
            FmuPlant(spec(fmu_path, sampled(measures))) as sampling:
        for design in (UNOPT, TABLE2):
            a, b = running.evaluate(design), sampling.evaluate(design)
            assert a.ok and b.ok
            for m in measures:
                assert b.metrics[m.name] == pytest.approx(a.metrics[m.name], rel=1e-9), m.name


def test_sampled_measure_of_an_output_without_running_peak(fmu_path):
    # seat_defl has no running peak: it is sampled; compare with the core at the same grid.
    with FmuPlant(spec(fmu_path, (Measure("seat_defl", "absmax"),))) as plant:
        ev = plant.evaluate(UNOPT)
    p = model.parameter_tuple(model.UNOPTIMIZED)
    r = model.bump_road(p)
    y, m = model.ZERO_STATE, model.start(p, model.ROAD_BUMP, r, model.NO_TABLE, 0.0)[0]
    peak = 0.0
    for i in range(3000):
        y, m, _, _ = model.advance(y, m, p, model.ROAD_BUMP, r, model.NO_TABLE, i * 1e-3, 1e-3, 1)
        peak = max(peak, abs(y[3] - p[11] * y[4] - y[0]))
    assert ev.metrics["seat_defl_absmax"] == pytest.approx(peak, rel=1e-12)


def test_failures_are_outcomes_and_the_plant_recovers(fmu_path):
    obj = paper_objective()
    with FmuPlant(spec(fmu_path)) as plant:
        bad = plant.evaluate([35e3, 35e3, 55e3, -1.0, 750, 750, 750])  # k_pn < 0: refused
        assert bad.status == "fmu_error" and "k_pn = -1 is outside the allowed range [0, inf)" in bad.reason
        assert obj(bad.metrics) == math.inf
        good = plant.evaluate(UNOPT)  # a new instance after the fatal status
        assert good.ok and obj(good.metrics) == pytest.approx(
            reference.load().numbers("unoptimized")["F"], rel=5e-4)
    with FmuPlant(spec(fmu_path, parameters=(("dt", 0.05),))) as plant:
        diverged = plant.evaluate(UNOPT)
        assert diverged.status == "fmu_error" and "diverged" in diverged.reason


def test_reuse_is_bit_identical(fmu_path):
    with FmuPlant(spec(fmu_path)) as plant:
        first = plant.evaluate(TABLE2).metrics
        plant.evaluate(UNOPT)
        assert plant.evaluate(TABLE2).metrics == first


def test_signals_are_sampled_from_t0(fmu_path):
    with FmuPlant(spec(fmu_path)) as plant:
        s = plant.signals(dict(zip(NAMES, UNOPT)), ["a_p", "x_v"])
    assert s["time"][0] == 0.0 and s["time"][-1] == pytest.approx(3.0)
    assert len(s["a_p"]) == 3001 and np.max(s["a_p"]) == pytest.approx(6.3968, rel=5e-4)


@pytest.mark.parametrize("kw,message", [
    (dict(measures=(Measure("nothing", "max"),)), "objective: output 'nothing' \\(measure "
                                                  "nothing_max\\) is not a variable of the FMU"),
    (dict(measures=(Measure("a_p", "max", "a_p_peak"),)), "objective: running_output 'a_p_peak'"),
    (dict(measures=(Measure("a_p", "max", "k_sf"),)), "objective: running_output 'k_sf' .* is not "
                                                      "an output of the FMU \\(it is parameter\\)"),
    (dict(parameters=(("dt", 0.5),)), "fmu.parameters.dt = 0.5 is outside the FMU's range \\(0, 0.1\\]"),
    (dict(parameters=(("road", 1.5),)), "fmu.parameters.road = 1.5 must be an integer \\(the FMU's road is Enumeration: external = 0, bump = 1, iso8608 = 2, file = 3\\)"),
    (dict(parameters=(("road_file", 2.0),)), "fmu.parameters.road_file = 2.0 must be a string"),
    (dict(parameters=(("x_p", 1.0),)), "fmu.parameters: 'x_p' cannot be set \\(it is output, Real; settable: parameters and inputs"),
])
def test_plant_refuses_what_the_fmu_cannot_serve(fmu_path, kw, message):
    with pytest.raises(PlantError, match=message):
        FmuPlant(spec(fmu_path, **kw))


def test_not_an_fmu(tmp_path):
    bad = tmp_path / "x.fmu"
    bad.write_bytes(b"not a zip")
    with pytest.raises(PlantError, match="fmu.path = .* is not a readable FMU"):
        ModelInfo.read(bad)


def test_many_refused_designs_in_a_row_do_not_crash_the_host(fmu_path, tmp_path):
    # pythonfmu 0.7 over-releases the slave on every fmi2Fatal (fmu_src/pythonfmu_fixes.py): without
    # the balance, the second or third refused design crashes the process. Run in a child
    # so that a crash is a failed test, not a dead test session.
    import subprocess
    import sys
    script = tmp_path / "many.py"
    script.write_text(f"""
import gc
from optimizer.plant import FmuPlant, PlantSpec
from optimizer import paper_config
spec = PlantSpec({str(fmu_path)!r}, {NAMES!r}, paper_config().measures)
with FmuPlant(spec) as plant:
    for i in range(25):
        bad = plant.evaluate([35e3, 35e3, 55e3, -1.0 - i, 750, 750, 750])
        assert bad.status == "fmu_error", bad
        gc.collect()
        assert plant.evaluate({UNOPT!r}).ok
print("ok")
""")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=str(tmp_path), env={**__import__("os").environ,
                                               "PYTHONPATH": str(__import__("pathlib").Path(__file__).parents[2])})
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-2000:]


def test_an_fmi3_fmu_is_a_plant_too(fmu_path, fmu3_path):
    # The FMI 3.0 FMU runs the same core: its running peaks equal the FMI 2.0 FMU's, bit
    # for bit; a refused value is an outcome there too, and the plant recovers.
    with FmuPlant(spec(fmu_path)) as two, FmuPlant(spec(fmu3_path)) as three:
        assert three.info.fmi_version.startswith("3.")
        for design in (UNOPT, TABLE2):
            a, b = two.evaluate(design), three.evaluate(design)
            assert a.ok and b.ok and a.metrics == b.metrics
        bad = three.evaluate([35e3, 35e3, 55e3, -1.0, 750, 750, 750])
        assert bad.status == "fmu_error" and "k_pn = -1 is outside the allowed range [0, inf)" in bad.reason
        assert three.evaluate(UNOPT).metrics == two.evaluate(UNOPT).metrics
    with FmuPlant(spec(fmu3_path, (Measure("seat_defl", "absmax"),))) as sampling:
        assert sampling.evaluate(UNOPT).ok


def test_fixed_parameters_are_refused_after_initialization(fmu_path, tmp_path):
    # variability="fixed": a parameter set after exitInitializationMode would silently not
    # apply, so the FMU refuses it (and says when it may be set).
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fixed")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["k_sf"]], [20000.0])          # allowed in initialization mode
    fmu.exitInitializationMode()
    fmu.setReal([vr["u_f"]], [0.01])              # inputs may change at any time
    with pytest.raises(FMICallException) as info:
        fmu.setReal([vr["k_sf"]], [30000.0])
    assert info.value.status == 4
    fmu.freeInstance()


def test_fmi2_log_messages_are_formatted_with_their_arguments():
    # FMI 2.0 messages are printf formats with varargs. Call the logger the plant gives a
    # non-pythonfmu FMU the way a C FMU does (ctypes passes the varargs in the registers a
    # variadic call uses on x86-64) and read what reaches the plant's log.
    import ctypes
    from optimizer import fmi
    log = []
    callbacks = fmi.fmi2_callbacks(log, formatted=True)
    variadic = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                                ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int,
                                ctypes.c_double)
    call = variadic(ctypes.cast(callbacks.logger, ctypes.c_void_p).value)
    call(callbacks.componentEnvironment, b"plant", 3, b"logStatusError",
         b"variable %s = %d out of range (max %g)", b"dt", 7, 0.1)
    assert log == [(3, "variable dt = 7 out of range (max 0.1)")]
    # pythonfmu passes the slave's own text as the format: it must arrive as it is.
    literal = []
    callbacks = fmi.fmi2_callbacks(literal, formatted=False)
    call = variadic(ctypes.cast(callbacks.logger, ctypes.c_void_p).value)
    call(None, b"plant", 3, b"", b"100%s done", b"x", 0, 0.0)
    assert literal == [(3, "100%s done")]


def test_integer_and_string_fixed_parameters_reach_both_fmus(fmu_path, fmu3_path, tmp_path):
    """``[fmu.parameters]`` may hold the FMU's Integer, Enumeration and String parameters: a
    class-C random road through the plant equals fmpy's own run with the same start values,
    and a road file by name gives that road in both FMUs."""
    from fmpy import simulate_fmu
    road = (("road", 2), ("road_class", 3), ("road_seed", 7), ("V", 20.0))
    measures = (Measure("a_p_w_rms", "final", running_output="a_p_w_rms"),
                Measure("DLC_f", "final", running_output="DLC_f"))
    direct = simulate_fmu(str(fmu_path), start_values={**dict(road), **model.UNOPTIMIZED},
                          stop_time=3.0, step_size=3.0, output_interval=3.0,
                          output=["a_p_w_rms", "DLC_f"])
    for path in (fmu_path, fmu3_path):
        with FmuPlant(spec(path, measures, parameters=road)) as plant:
            ev = plant.evaluate(UNOPT)
            assert ev.ok, ev.reason
            assert ev.metrics["a_p_w_rms_final"] == float(direct["a_p_w_rms"][-1])
            assert ev.metrics["DLC_f_final"] == float(direct["DLC_f"][-1])
    csv = tmp_path / "flat.csv"
    csv.write_text("distance,height\n" + "".join(f"{x},0.0\n" for x in range(0, 200, 5)))
    for path in (fmu_path, fmu3_path):
        with FmuPlant(spec(path, measures, parameters=(("road", 3), ("road_file", str(csv)),
                                                        ("road_x0", 10.0)))) as plant:
            ev = plant.evaluate(UNOPT)
            assert ev.ok, ev.reason
            assert ev.metrics["a_p_w_rms_final"] == 0.0  # a flat road: the car stays at rest
