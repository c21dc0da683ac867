"""The HalfCarSeat FMU (FMI 2.0 co-simulation) through fmpy, as a host would drive it.

Reference values are MODEL.md's table; consistency checks compare the FMU with itself
(communication step, reset, instances, FMU state) or with the model core at the same
internal step, which test_independent.py checks against an independent scipy solution.

Two problems of pythonfmu 0.7's binary shape how these tests drive the FMU:

* It turns a Python exception into ``fmi2Fatal`` and, on that path, releases its references
  to the slave object, its class and its log queue once too often; the slave balances them
  before it raises (fmu_src/pythonfmu_fixes.py; tests/optimizer/test_plant.py refuses 25
  designs in a row). FMI 2.0 allows no call after ``fmi2Fatal`` but ``fmi2FreeInstance``, so
  the bad-value tests use a fresh instance per value and never touch it again.
* Its exit-time ``finalizePythonInterpreter`` releases a static ``shared_ptr`` that exit has
  already destroyed (valgrind: "Invalid read ... inside a block free'd"); depending on the
  heap this aborted the host ("corrupted double-linked list", exit status 134). The slave
  now releases that state from ``atexit`` (fmu_src/pythonfmu_fixes.py; test_exit.py checks it under
  valgrind), and ``test_process_exit_status_of_fmpy_simulate`` runs such hosts in
  subprocesses. The module fixture keeps one instance loaded for the whole module.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_src import model, reference
from fmu_src.checks.harness import Fmu, Instance

REL = reference.load().tolerance  # 0.05 %: the printed digits
OK, WARNING, DISCARD, ERROR, FATAL = range(5)

METRICS = ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax", "tire_defl_r_absmax",
           "susp_defl_f_absmax", "susp_defl_r_absmax", "a_p_rms")
PEAKS = METRICS[:-1]
# MODEL.md, "Reference numbers" (fmu_src/reference.toml: the one copy).
REFERENCE = {name: {k: v for k, v in reference.load().numbers(name).items() if k != "F"}
             for name in ("unoptimized", "table2")}
# MODEL.md, "Parameters": the FMU's start values are the un-optimized design.
DESIGNS = {"unoptimized": {}, "table2": reference.load().designs["table2"]}

# -- host side: one harness (fmu_src/checks/harness.py), shared with the validator ----------

@pytest.fixture(scope="module")
def fmu(fmu_path: Path, tmp_path_factory) -> Fmu:
    """The session's FMU, extracted once, with one instance kept loaded (see top)."""
    f = Fmu(fmu_path, tmp_path_factory.mktemp("fmu_unzipped"))
    # The first instantiate imports the FMU's Python core into this process; this instance
    # also stays loaded so that the shared library is not unloaded between tests.
    keeper = f.instance("keeper")
    yield f
    keeper.s.fmi2FreeInstance(keeper.s.component)  # the binary stays loaded until exit


def outputs(fmu: Fmu) -> tuple[str, ...]:
    """Names of all output variables, in value-reference order."""
    return tuple(v.name for v in fmu.md.modelVariables if v.causality == "output")


def run(fmu: Fmu, steps: list[float] | None = None, values: dict[str, float] | None = None,
        exact_times: bool = True) -> dict[str, float]:
    """Run a fresh instance through ``steps`` (default one step of 3 s); all outputs at the end.

    With ``exact_times`` the communication points are formed like a careful master
    (sums of the steps computed afresh: k*h for a constant step); else accumulated t += h.
    """
    steps = [3.0] if steps is None else steps
    s = fmu.instance().init(values)
    t = 0.0
    if exact_times and len(set(steps)) == 1:
        for k in range(len(steps)):
            s.step(k * steps[0], steps[0])
    else:
        for h in steps:
            s.step(t, h)
            t += h
    out = s.get(outputs(fmu))
    s.free()
    return out


def rel_diff(a: dict[str, float], b: dict[str, float], keys: tuple[str, ...]) -> float:
    """Largest relative difference of ``a`` and ``b`` over ``keys``."""
    return max(abs(a[k] - b[k]) / abs(b[k]) for k in keys)


# -- (1) one step of 3 s reproduces MODEL.md --------------------------------------------------

@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_one_step_reproduces_reference(fmu: Fmu, name: str) -> None:
    out = run(fmu, values=DESIGNS[name])
    for key, expected in REFERENCE[name].items():
        assert out[key] == pytest.approx(expected, rel=REL), key
    # all seven peaks (and the RMS) equal the core's at the same 1 ms step; the core's
    # suspension-deflection peaks are checked against scipy in test_independent.py
    core = model.simulate(DESIGNS[name]).metrics
    assert rel_diff(out, core, METRICS) < 1e-12


def test_one_step_table2_suspension_deflection(fmu: Fmu) -> None:
    """MODEL.md: Table 2 design, suspension deflection 0.069 m front, 0.093 m rear."""
    out = run(fmu, values=DESIGNS["table2"])
    assert out["susp_defl_f_absmax"] == pytest.approx(0.069, abs=5e-4)
    assert out["susp_defl_r_absmax"] == pytest.approx(0.093, abs=5e-4)


# -- (2) communication step independence ------------------------------------------------------

@pytest.mark.parametrize("name", ["unoptimized", "table2"])
@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_many_steps_equal_one_step(fmu: Fmu, name: str, h: float) -> None:
    """Steps that are multiples of dt: the same RK4 steps as one big step, up to rounding of
    the step start times (measured 1.6e-15)."""
    one = run(fmu, values=DESIGNS[name])
    many = run(fmu, [h] * int(round(3.0 / h)), values=DESIGNS[name])
    assert rel_diff(many, one, METRICS) < 1e-12


def test_accumulated_host_clock_stays_within_contract(fmu: Fmu) -> None:
    """A host summing t += 1 ms reaches T = 0.5 s as 0.5000000000000003, so the RK4 stages
    evaluated "at T" see the other side of the road-rate jump there (the road is inclusive
    at T). That is an O(dt) perturbation (measured 2e-5 on tire_defl_f_absmax), within the
    0.05 % contract; with exact communication points (test above) the runs agree to 1e-15."""
    one = run(fmu)
    drifting = run(fmu, [1e-3] * 3000, exact_times=False)
    assert rel_diff(drifting, one, PEAKS) < REL


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
@pytest.mark.parametrize("h,n_internal", [(7e-4, 1), (2.3e-3, 3)])
def test_odd_step(fmu: Fmu, name: str, h: float, n_internal: int) -> None:
    """A step that is not a multiple of dt is split into ceil(h/dt) equal internal steps.

    (a) exactly the core's RK4 at internal step h/ceil(h/dt) (same steps, rounding only);
    (b) against one big step (1 ms): the peaks are then sampled on a different grid. Near a
    peak the sampled maximum of a signal f is low by at most |f''| s^2/8 for sampling
    spacing s; with the fastest mode in these signals, wheel hop at
    omega = sqrt((k_wf + k_sf)/m_wf) <= sqrt(245e3/60) = 64 rad/s, s = 1 ms gives
    (omega s)^2/8 = 5e-4 relative, i.e. the 0.05 % contract. Measured: 1.6e-4.
    """
    n = int(math.ceil(3.0 / h))
    out = run(fmu, [h] * n, values=DESIGNS[name])
    core = model.simulate(DESIGNS[name], t_end=n * h, dt=h / n_internal).metrics
    assert rel_diff(out, core, METRICS) < 1e-12
    one = run(fmu, values=DESIGNS[name])
    assert rel_diff(out, one, PEAKS) < REL


# -- (3) model description and validation -----------------------------------------------------

def test_validate_fmu(fmu: Fmu) -> None:
    assert validate_fmu(str(fmu.path)) == []


def test_fmpy_validate_cli(fmu: Fmu) -> None:
    res = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmu.path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "No problems found" in res.stdout


def test_variables_documented_with_declared_units(fmu: Fmu) -> None:
    """Every variable has a description; a Real one a declared unit, the integer road code an
    enumeration type (FMI has no unit attribute for integers) whose items name its codes; the
    other integers (road class, seed, tire contact) and the road file have none."""
    declared = {u.name: u for u in fmu.md.unitDefinitions}
    types = {t.name: t for t in fmu.md.typeDefinitions}
    assert len(fmu.md.modelVariables) > 0
    for v in fmu.md.modelVariables:
        assert v.description and v.description.strip(), v.name
        if v.type == "Real":
            assert v.unit, v.name
            assert v.unit in declared, (v.name, v.unit)
        elif v.type == "Enumeration":
            items = {int(item.value): item.name for item in v.declaredType.items}
            assert v.declaredType.name in types
            assert items == {0: "external", 1: "bump", 2: "iso8608", 3: "file"}, items
        else:  # FMI 2.0 has no unit attribute on Integer or String variables
            assert v.type in ("Integer", "String"), (v.name, v.type)


def test_default_experiment(fmu: Fmu) -> None:
    de = fmu.md.defaultExperiment
    assert float(de.startTime) == 0.0
    assert float(de.stopTime) == 3.0


def test_capabilities(fmu: Fmu) -> None:
    cs = fmu.md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize


# -- (4) bad values ---------------------------------------------------------------------------

BAD_VALUES = [  # (variable, value, text the message must contain: the allowed range)
    ("m_p", 0.0, "(0, inf)"),
    ("k_wf", -1.0, "(0, inf)"),
    ("dt", 0.0, "(0, 0.1]"),
    ("dt", float("nan"), "(0, 0.1]"),
    ("road", 7, "1 (paper bump)"),
    ("k_sf", -5.0, "(0, inf)"),
]


@pytest.mark.parametrize("name,value,allowed", BAD_VALUES,
                         ids=[f"{n}={v}" for n, v, _ in BAD_VALUES])
def test_bad_value_refused_with_message(fmu: Fmu, name: str, value: float, allowed: str) -> None:
    s = fmu.instance()
    s.s.setupExperiment(startTime=0.0)
    s.s.enterInitializationMode()
    with pytest.raises(FMICallException) as info:
        s.set({name: value})
    assert info.value.status >= ERROR
    errors = [msg for st, msg in s.messages() if st >= ERROR and msg.startswith(f"{name} = ")]
    assert errors, s.messages()
    assert allowed in errors[0], errors[0]
    if name == "road":
        assert "0 (external inputs)" in errors[0]
    # fmi2Fatal: FMI 2.0 allows no further call on this instance (see the module docstring).
    # The host survives: a fresh instance still computes MODEL.md's number.
    assert run(fmu)["a_p_max"] == pytest.approx(REFERENCE["unoptimized"]["a_p_max"], rel=REL)


def test_paper_optimum_outside_its_design_box_is_a_plain_value(fmu: Fmu) -> None:
    """The paper's own optimum has c_sr = 99.99, below its design box [100, 1500]: the FMU's
    range is where the model is valid (damping >= 0), so it is accepted without a message."""
    s = fmu.instance()
    s.init({"c_sr": 99.99})
    assert s.s.getReal([fmu.vr["c_sr"]]) == [99.99]
    assert not [m for st, m in s.messages() if st >= WARNING]
    s.step(0.0, 3.0)
    out = s.get(METRICS)
    s.free()
    assert rel_diff(out, model.simulate({"c_sr": 99.99}).metrics, METRICS) < 1e-12


# -- (5) divergence ---------------------------------------------------------------------------

def test_divergence_is_discarded_and_outputs_stay_finite(fmu: Fmu) -> None:
    """dt = 0.05 s: RK4's stability limit for the wheel-hop mode (omega ~ 61 rad/s) is about
    2.8/omega = 0.046 s, so the state blows up; doStep returns fmi2Discard and the outputs
    keep the last good communication point."""
    s = fmu.instance().init({"dt": 0.05})
    names = outputs(fmu)
    before = s.get(names)
    with pytest.raises(FMICallException) as info:
        s.step(0.0, 3.0)
    assert info.value.status == DISCARD
    after = s.get(names)
    assert all(math.isfinite(v) for v in after.values())
    assert after == before
    assert any("diverged" in msg for st, msg in s.messages() if st >= ERROR)
    s.free()


def test_divergence_with_small_communication_steps(fmu: Fmu) -> None:
    """With 0.05 s communication steps the blow-up is caught at the step where it happens:
    the outputs are those of the previous communication point, finite."""
    s = fmu.instance().init({"dt": 0.05})
    names = outputs(fmu)
    last = s.get(names)
    discarded_at = None
    for k in range(60):
        try:
            s.step(k * 0.05, 0.05)
        except FMICallException as e:
            assert e.status == DISCARD
            discarded_at = k * 0.05
            break
        last = s.get(names)
    assert discarded_at is not None and discarded_at < 3.0
    after = s.get(names)
    assert all(math.isfinite(v) for v in after.values())
    assert after == last
    s.free()


# -- (6) reset, fresh instances, two instances ------------------------------------------------

def test_reset_and_rerun_is_bit_identical(fmu: Fmu) -> None:
    names = outputs(fmu)
    s = fmu.instance().init(DESIGNS["table2"])
    for k in range(300):
        s.step(k * 0.01, 0.01)
    first = s.get(names)
    s.s.reset()
    s.init(DESIGNS["table2"])
    for k in range(300):
        s.step(k * 0.01, 0.01)
    second = s.get(names)
    s.free()
    assert second == first
    assert run(fmu, [0.01] * 300, values=DESIGNS["table2"]) == first


def test_reset_restores_start_values(fmu: Fmu) -> None:
    """After reset, the parameters are the start values again (un-optimized design)."""
    s = fmu.instance().init(DESIGNS["table2"])
    s.step(0.0, 3.0)
    s.s.reset()
    s.init()
    s.step(0.0, 3.0)
    out = s.get(outputs(fmu))
    s.free()
    assert out == run(fmu)


def test_two_instances_interleaved_are_independent(fmu: Fmu) -> None:
    names = outputs(fmu)
    a = fmu.instance().init(DESIGNS["unoptimized"])
    b = fmu.instance().init(DESIGNS["table2"])
    traj_a, traj_b = [], []
    for k in range(1000):
        a.step(k * 1e-3, 1e-3)
        b.step(k * 1e-3, 1e-3)
        traj_a.append(a.get(("a_p", "x_v", "a_p_max")))
        traj_b.append(b.get(("a_p", "x_v", "a_p_max")))
    for s, design, traj in ((a, "unoptimized", traj_a), (b, "table2", traj_b)):
        final = s.get(names)
        s.free()
        solo = fmu.instance().init(DESIGNS[design])
        solo_traj = []
        for k in range(1000):
            solo.step(k * 1e-3, 1e-3)
            solo_traj.append(solo.get(("a_p", "x_v", "a_p_max")))
        assert solo_traj == traj
        assert solo.get(names) == final
        solo.free()
    assert traj_a != traj_b


# -- (7) FMU state ----------------------------------------------------------------------------

def _continue(s: Instance, k0: int, k1: int, h: float = 1e-3) -> list[dict[str, float]]:
    """Steps k0..k1-1 of size h; outputs after each."""
    names = outputs(s.fmu)
    traj = []
    for k in range(k0, k1):
        s.step(k * h, h)
        traj.append(s.get(names))
    return traj


def test_get_set_fmu_state(fmu: Fmu) -> None:
    s = fmu.instance().init(DESIGNS["table2"])
    _continue(s, 0, 1000)
    state = s.s.getFMUstate()
    first = _continue(s, 1000, 3000)
    s.s.setFMUstate(state)
    second = _continue(s, 1000, 3000)
    s.s.freeFMUstate(state)
    s.free()
    assert second == first
    assert first[-1] == run(fmu, [1e-3] * 3000, values=DESIGNS["table2"])


def test_serialized_fmu_state_restores_in_another_instance(fmu: Fmu) -> None:
    s = fmu.instance().init(DESIGNS["table2"])
    _continue(s, 0, 1000)
    state = s.s.getFMUstate()
    blob = s.s.serializeFMUstate(state)
    s.s.freeFMUstate(state)
    first = _continue(s, 1000, 3000)
    # same instance, after it has moved on
    restored = s.s.deSerializeFMUstate(blob)
    s.s.setFMUstate(restored)
    s.s.freeFMUstate(restored)
    again = _continue(s, 1000, 3000)
    s.free()
    assert isinstance(blob, bytes) and len(blob) > 0
    assert again == first
    # a different, freshly initialized instance (default design) takes over the state
    other = fmu.instance().init()
    restored = other.s.deSerializeFMUstate(blob)
    other.s.setFMUstate(restored)
    other.s.freeFMUstate(restored)
    elsewhere = _continue(other, 1000, 3000)
    other.free()
    assert elsewhere == first


# -- (8) external road ------------------------------------------------------------------------

H, WAVELENGTH, V, L_F, L_R = 0.05, 11.1, 22.2, 1.2, 1.7  # MODEL.md, "Road" and Table 1


def paper_bump(t: float) -> tuple[float, float, float, float]:
    """MODEL.md eqs. 7-8: (u_f, du_f, u_r, du_r) at time t (inclusive intervals, exact rates)."""
    omega, T, xi = 2.0 * math.pi * V / WAVELENGTH, WAVELENGTH / V, (L_F + L_R) / V
    front, rear = 0.0 <= t <= T, 0.0 <= t - xi <= T
    return (H * math.sin(omega * t) if front else 0.0,
            H * omega * math.cos(omega * t) if front else 0.0,
            H * math.sin(omega * (t - xi)) if rear else 0.0,
            H * omega * math.cos(omega * (t - xi)) if rear else 0.0)


ROAD_INPUTS = ("u_f", "du_f", "u_r", "du_r")


def _external_run(fmu: Fmu, design: dict[str, float]) -> dict[str, float]:
    """road = 0 driven through FMU2Slave with the paper bump, 1 ms communication step."""
    s = fmu.instance()
    s.s.setupExperiment(startTime=0.0)
    s.s.enterInitializationMode()
    s.set({"road": 0, **design, **dict(zip(ROAD_INPUTS, paper_bump(0.0)))})
    s.s.exitInitializationMode()
    for k in range(3000):
        t = k * 1e-3
        s.set(dict(zip(ROAD_INPUTS, paper_bump(t))))
        s.step(t, 1e-3)
    out = s.get(outputs(fmu))
    s.free()
    return out


@pytest.mark.parametrize("name", ["unoptimized", "table2"])
def test_external_road_matches_internal_bump(fmu: Fmu, name: str) -> None:
    """Between communication points the FMU holds the road as the line u + u' (t - t_k):
    an O(h^2) error in u and O(h) in u' (the small tire damping c_w sees it). Measured:
    6.5e-4 at most (front tire deflection); the contract for this mode is 0.5 %."""
    external = _external_run(fmu, DESIGNS[name])
    internal = run(fmu, [1e-3] * 3000, values=DESIGNS[name])
    assert rel_diff(external, internal, PEAKS) < 5e-3


def test_external_road_through_simulate_fmu(fmu: Fmu) -> None:
    """fmpy.simulate_fmu with an input table on the 1 ms grid: fmpy applies the inputs at
    each communication point by linear interpolation in the table, which at the table's
    own time points returns its values up to rounding, so this is the FMU2Slave run above."""
    grid = np.arange(3001) * 1e-3
    signals = np.array([(t, *paper_bump(t)) for t in grid],
                       dtype=[("time", np.float64)] + [(n, np.float64) for n in ROAD_INPUTS])
    res = fmpy.simulate_fmu(str(fmu.path), start_values={"road": 0}, input=signals,
                            output=list(METRICS), output_interval=1e-3, stop_time=3.0)
    assert len(res) == 3001 and res["time"][-1] == pytest.approx(3.0, abs=1e-12)
    final = {k: float(res[k][-1]) for k in METRICS}
    assert rel_diff(final, _external_run(fmu, {}), METRICS) < 1e-9
    internal = run(fmu, [1e-3] * 3000)
    assert rel_diff(final, internal, PEAKS) < 5e-3


# -- process health ---------------------------------------------------------------------------

def _fmpy_simulate_cli(fmu: Fmu, csv: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``python -m fmpy simulate`` of the FMU in a fresh process, results to ``csv``."""
    return subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmu.path),
                           "--output-variables", "a_p_max", "--output-file", str(csv)],
                          capture_output=True, text=True, timeout=300, env=env)


def _last_a_p_max(csv: Path) -> float:
    """a_p_max in the last row of fmpy's result CSV (columns "time","a_p_max")."""
    header, *rows = csv.read_text().strip().splitlines()
    assert header.replace('"', "").split(",") == ["time", "a_p_max"], header
    return float(rows[-1].split(",")[1])


def test_process_exit_status_of_fmpy_simulate(fmu: Fmu, tmp_path: Path) -> None:
    """A plain host (the fmpy CLI in a fresh process) simulates the FMU, writes MODEL.md's
    peak and exits with status 0 -- three times, as an abort at exit depends on heap layout."""
    for i in range(3):
        csv = tmp_path / f"run{i}.csv"
        res = _fmpy_simulate_cli(fmu, csv, dict(os.environ))
        assert res.returncode == 0, (res.returncode, res.stderr[-500:])
        assert _last_a_p_max(csv) == pytest.approx(REFERENCE["unoptimized"]["a_p_max"], rel=REL)


def test_pure_python_path_gives_the_same_result(fmu: Fmu, tmp_path: Path) -> None:
    """With HALFCAR_NUMBA=0 the FMU runs its plain-Python core: same peak to the last bit.
    (The exit status is the business of the test above; the CSV is written before exit.)"""
    results = []
    for flag in ("0", "1"):
        csv = tmp_path / f"numba{flag}.csv"
        _fmpy_simulate_cli(fmu, csv, {**os.environ, "HALFCAR_NUMBA": flag})
        results.append(_last_a_p_max(csv))
    assert results[0] == results[1]
    assert results[0] == pytest.approx(REFERENCE["unoptimized"]["a_p_max"], rel=REL)
