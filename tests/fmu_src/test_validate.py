"""Cross-tool validation of both FMUs, and the FMI 3.0 ME derivatives against the core.

The validation runs as ``python -m fmu_src validate`` in a subprocess: the checks load the
FMU binaries (and a Python interpreter inside them) into the validating process, and the
command's exit status must come from the checks alone.
"""
from __future__ import annotations

import ctypes
import random
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_src import model
from fmu_src.road import ROAD_BUMP

import pythonfmu3  # noqa: F401  (a dependency: the FMI 3.0 FMU must be built in CI, not skipped)

pytestmark = pytest.mark.slow

#: Checks that may print SKIP, and why: libcosim reads FMI 1.0/2.0 only.
NOT_APPLICABLE = {"fmi3": {"libcosim"}, "fmi2": set()}
REQUIRED = {
    "fmi2": {"fmpy-validate", "fmutool-check", "variables", "cs-bump", "libcosim", "c-host",
             "c-host-refusals", "c-host-accumulated-time", "c-host-finite", "c-host-no-python", "c-host-other-python", "one-process", "reset-rerun", "host-exit",
             "capability canGetAndSetFMUstate (CS)", "capability canSerializeFMUstate (CS)",
             "capability canHandleVariableCommunicationStepSize (CS)"},
    "fmi3": {"fmpy-validate", "fmutool-check", "variables", "cs-bump", "cs-fmi2-vs-fmi3",
             "me-vs-cs", "me-derivatives", "c-host", "c-host-me", "c-host-refusals",
             "c-host-accumulated-time", "c-host-finite", "c-host-me-finite", "c-host-no-python",
             "c-host-other-python", "one-process", "reset-rerun", "host-exit",
             "capability canGetAndSetFMUState (CS)", "capability canSerializeFMUState (CS)",
             "capability canHandleVariableCommunicationStepSize (CS)",
             "capability canGetAndSetFMUState (ME)", "capability canSerializeFMUState (ME)",
             "capability needsCompletedIntegratorStep (ME)"},
}


def _validate(*args) -> tuple[int, dict, str]:
    proc = subprocess.run([sys.executable, "-m", "fmu_src", "validate", *map(str, args)],
                          capture_output=True, text=True, timeout=600,
                          cwd=Path(__file__).resolve().parents[2])
    results = {}
    for line in proc.stdout.splitlines():
        status, _, rest = line.partition(" ")
        if status in ("PASS", "FAIL", "SKIP"):
            name, _, detail = rest.partition(": ")
            results[name] = (status, detail)
    return proc.returncode, results, proc.stdout + proc.stderr


@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_validate(kind, fmu_path, fmu3_path):
    if kind == "fmi2":
        rc, results, text = _validate(fmu_path, "--partner", fmu3_path)
    else:
        rc, results, text = _validate(fmu3_path, "--reference", fmu_path)
    failed = {n: d for n, (s, d) in results.items() if s == "FAIL"}
    assert not failed, text
    skipped = {n: d for n, (s, d) in results.items()
               if s == "SKIP" and n not in NOT_APPLICABLE[kind]}
    assert not skipped, f"checks that must run in CI were skipped: {skipped}"
    missing = REQUIRED[kind] - {n for n, (s, _) in results.items() if s == "PASS"}
    assert not missing, f"required checks did not pass: {missing}\n{text}"
    assert rc == 0, text


# -- unit level: the ME interface computes fmu_src.model.derivative --------------------------

def _random_state(rng):
    return tuple(rng.uniform(-0.05, 0.05) for _ in range(5)) + tuple(
        rng.uniform(-0.5, 0.5) for _ in range(5))


def _get(slave, name):
    """One Float64 output of the slave class, through its FMI entry (fmi3GetFloat64)."""
    from fmu_src import variables
    return slave.get_float64([[v.name for v in variables.VARIABLES].index(name)])[0]


def test_slave_me_derivatives_equal_model():
    """The slave class itself (no binary): derivatives and outputs in ME; the peaks are
    over accepted points only (here the initial sample, at rest)."""
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat
    slave = HalfCarSeat(instance_name="unit")
    slave.enter_initialization_mode()
    slave.k_p = 80000.0
    slave.exit_initialization_mode()
    p = model.parameter_tuple({"k_p": 80000.0})
    r = model.bump_road(p)
    rng = random.Random(5)
    for _ in range(6):
        y, t = _random_state(rng), rng.uniform(0.0, 1.0)
        z = tuple(rng.uniform(0.0, 0.5) for _ in model.RIDE_STATE_NAMES)  # ME's ride states
        slave.set_time(t)
        slave.set_continuous_states(list(y + z))
        u = model.road_at(ROAD_BUMP, r, t)
        assert slave.get_continuous_states() == list(y + z)
        k = model.derivative(y, p, u)
        assert slave.get_continuous_state_derivatives() == list(k) + list(
            model.ride_rates(z, y, p, u, k[5]))
        a = model.accelerations(y, p, *u)
        assert [_get(slave, n) for n in model.ACCELERATION_NAMES] == list(a)
        assert _get(slave, "a_p_absmax") == 0.0  # set_time/set_continuous_states accept nothing
        assert _get(slave, "a_p_vdv") == z[9] ** 0.25  # an integral: from the ride states


def test_binary_me_derivatives_equal_model(fmu3_path, tmp_path):
    """Through the FMU's binary (fmpy, fmi3GetContinuousStateDerivatives) at random states."""
    import fmpy
    from fmpy.fmi3 import FMU3Model
    from fmu_src.checks.harness import free_instance
    md = fmpy.read_model_description(str(fmu3_path))
    unzip = fmpy.extract(str(fmu3_path), str(tmp_path / "x"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inst = FMU3Model(guid=md.guid, unzipDirectory=unzip,
                     modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    inst.instantiate()
    try:
        inst.setFloat64([vr["c_p"]], [300.0])
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        inst.updateDiscreteStates()
        inst.enterContinuousTimeMode()
        nx = len(model.STATE_NAMES + model.RIDE_STATE_NAMES)  # mechanics, then ride states
        assert inst.getNumberOfContinuousStates() == nx
        p = model.parameter_tuple({"c_p": 300.0})
        r = model.bump_road(p)
        rng = random.Random(11)
        for _ in range(5):
            y, t = _random_state(rng), rng.uniform(0.0, 1.0)
            z = tuple(rng.uniform(-0.5, 0.5) for _ in model.RIDE_STATE_NAMES)
            inst.setTime(t)
            inst.setContinuousStates((ctypes.c_double * nx)(*y, *z), nx)
            dx = (ctypes.c_double * nx)()
            inst.getContinuousStateDerivatives(dx, nx)
            u = model.road_at(ROAD_BUMP, r, t)
            k = model.derivative(y, p, u)
            assert list(dx) == list(k) + list(model.ride_rates(z, y, p, u, k[5]))
        inst.terminate()
    finally:
        free_instance(inst)  # keeps the binary loaded: see fmu_src.checks.tools.check_host_exit


def test_slave_cs_matches_core():
    """CS in the slave class: one step of 3 s gives the core's running peaks."""
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat
    slave = HalfCarSeat(instance_name="unit")
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, model.T_END).status == 0
    expect = model.simulate().metrics
    assert {n: _get(slave, n) for n in model.METRIC_NAMES} == pytest.approx(expect, rel=1e-12)
