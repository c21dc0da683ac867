"""What the two slaves share (fmu_src/slave.py) holds in both FMUs alike.

* The fixed-parameter rule, through each FMU's binary.
* The output dependencies both modelDescriptions declare (read by fmpy), against a table
  derived here by hand from MODEL.md's equations, and against the slaves' behaviour.
* FMI 3.0 output flags: every flag pythonfmu3's wrapper can copy is set on every call.
"""
from __future__ import annotations

import re

import math

import pytest
from fmpy import read_model_description

from fmu_src import variables
from test_guard import FATAL, OK, child

STATES = ("x_p", "x_wf", "x_wr", "x_v", "theta", "v_p", "v_wf", "v_wr", "v_v", "v_theta")
INPUTS = ("u_f", "du_f", "u_r", "du_r")

# MODEL.md, "States and equations": the seat force F_p acts through d = x_v - x_p - L_p*theta
# and its rate, the front suspension F_f through x_wf - x_v + L_f*theta and its rate, the rear
# F_r through x_wr - x_v - L_r*theta and its rate; the tires through u - x_w and u' - x_w'.
F_P = {"x_v", "x_p", "theta", "v_v", "v_p", "v_theta"}
F_F = {"x_wf", "x_v", "theta", "v_wf", "v_v", "v_theta"}
F_R = {"x_wr", "x_v", "theta", "v_wr", "v_v", "v_theta"}
#: output -> (states, inputs) it depends on at the same instant
EXPECTED = {
    **{s: ({s}, set()) for s in STATES},
    "a_p": (F_P, set()),                                # m_p x_p'' = F_p
    "a_wf": (F_F, {"u_f", "du_f"}),                     # k_wf (u_f - x_wf) + c_wf (u_f' - x_wf') - F_f
    "a_wr": (F_R, {"u_r", "du_r"}),
    "a_v": (F_P | F_F | F_R, set()),                    # -F_p + F_f + F_r
    "a_theta": (F_P | F_F | F_R, set()),                # -F_f L_f + F_p L_p + F_r L_r
    "tire_defl_f": ({"x_wf"}, {"u_f"}),                 # x_wf - u_f
    "tire_defl_r": ({"x_wr"}, {"u_r"}),
    "susp_defl_f": ({"x_wf", "x_v", "theta"}, set()),   # x_wf - (x_v - L_f theta)
    "susp_defl_r": ({"x_wr", "x_v", "theta"}, set()),
    "seat_defl": ({"x_v", "theta", "x_p"}, set()),      # x_v - L_p theta - x_p
    # MODEL.md (ride) 4: k_w (u - x_w) + c_w (u' - x_w'), the dynamic tire forces
    "F_tire_f": ({"x_wf", "v_wf"}, {"u_f", "du_f"}),
    "F_tire_r": ({"x_wr", "v_wr"}, {"u_r", "du_r"}),
    # running measures: the history (peaks, sums, the Wk filter's states), no known at the
    # same instant
    **{m: (set(), set()) for m in ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax",
                                   "tire_defl_r_absmax", "susp_defl_f_absmax",
                                   "susp_defl_r_absmax", "a_p_rms", "a_p_w", "a_p_w_rms",
                                   "a_p_vdv", "a_p_mtvv", "a_p_w_crest", "DLC_f", "DLC_r",
                                   "F_tire_f_min", "F_tire_r_min", "lift_off_time_f",
                                   "lift_off_time_r", "susp_over_time_f", "susp_over_time_r")},
}


# -- defect 4: the fixed-parameter rule in both FMUs ------------------------------------------

@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_fixed_parameters_are_refused_after_initialization(kind, fmu_path, fmu3_path, tmp_path):
    r = child({"fmi2": fmu_path, "fmi3": fmu3_path}[kind], tmp_path, "fixed_parameter")
    assert r["during"] == OK and r["value"] == 20000.0
    assert r["input_after"] == OK
    assert r["after"] == FATAL
    assert any(f"parameter k_sf is fixed: set it before {kind}ExitInitializationMode" in m
               for m in r["messages"]), r["messages"]
    assert r["peak"] == pytest.approx(6.4617, rel=5e-4)


# -- defect 4: the same, honest output dependencies -------------------------------------------

#: FMI 3.0 Model Exchange forms these measures from its ride states (the Wk filter and the
#: integrals of MODEL.md (ride) 3, 4), the r.m.s. ones over the elapsed time; the crest
#: factor is the largest |a_p_w| of the accepted points over the current r.m.s.
WK = {f"wk_{k}" for k in range(1, 9)}
RIDE = {"a_p_w": (WK, False), "a_p_w_rms": ({"int_a_p_w2"}, True),
        "a_p_w_crest": ({"int_a_p_w2"}, True),
        "a_p_vdv": ({"int_a_p_w4"}, False), "a_p_rms": ({"int_a_p2"}, True),
        "DLC_f": ({"int_F_tire_f2"}, True), "DLC_r": ({"int_F_tire_r2"}, True),
        "lift_off_time_f": ({"int_lift_off_f"}, False),
        "lift_off_time_r": ({"int_lift_off_r"}, False),
        "susp_over_time_f": ({"int_susp_over_f"}, False),
        "susp_over_time_r": ({"int_susp_over_r"}, False)}
RIDE_STATES = set().union(*(s for s, _ in RIDE.values())) | {"ms_a_p_w"}


def _declared(path) -> dict[str, tuple[set, set, bool, set]]:
    """output -> (states, inputs, depends on time, ride states) as the modelDescription
    declares them."""
    md = read_model_description(str(path))
    states = set(STATES)
    out = {}
    for unknown in md.outputs:
        deps = unknown.dependencies
        assert deps is not None, f"{unknown.variable.name}: no dependencies (means 'all knowns')"
        names = {d.name for d in deps}
        out[unknown.variable.name] = (names & states, names & set(INPUTS), "time" in names,
                                      names & RIDE_STATES)
        assert names <= states | set(INPUTS) | {"time"} | RIDE_STATES, names
    return out


def test_both_fmus_declare_the_same_input_dependencies(fmu_path, fmu3_path):
    two, three = _declared(fmu_path), _declared(fmu3_path)
    assert set(two) == set(three) == set(EXPECTED)
    for name, (states, inputs) in EXPECTED.items():
        assert two[name][1] == three[name][1] == inputs, name
        # FMI 2.0 CS: the knowns at a communication point are the inputs only
        assert two[name][0] == set() and not two[name][2], name
        # FMI 3.0 (also ME): the continuous states, and time through the bump road or (ME's
        # r.m.s. values) the elapsed time
        ride, timed = RIDE.get(name, (set(), False))
        assert three[name][0] == states, name
        assert three[name][2] == (bool(inputs) or timed), name
        assert three[name][3] == ride and two[name][3] == set(), name


def _slaves():
    from fmu_src.HalfCarSeat import HalfCarSeat as Two
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat as Three
    return {"fmi2": Two, "fmi3": Three}


OUTPUTS = [i for i, v in enumerate(variables.VARIABLES) if v.kind == "output"]
VR = {v.name: i for i, v in enumerate(variables.VARIABLES)}


def _outputs(s, kind):
    get = s.get_real if kind == "fmi2" else s.get_float64
    return dict(zip([variables.VARIABLES[i].name for i in OUTPUTS], get(OUTPUTS)))


@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_an_input_changes_exactly_the_outputs_declared_to_depend_on_it(kind):
    """After a step on the external road, setting one input changes the outputs that
    declare it, and only those (in both co-simulation slaves alike)."""
    cls = _slaves()[kind]
    s = cls(instance_name="deps")
    if kind == "fmi2":
        s.setup_experiment(0.0)
    s.enter_initialization_mode()
    (s.set_integer if kind == "fmi2" else s.set_int64)([VR["road"]], [0])
    s.exit_initialization_mode()
    set_real = s.set_real if kind == "fmi2" else s.set_float64
    set_real([VR[n] for n in INPUTS], [0.01, 0.3, -0.02, 0.2])
    s.do_step(0.0, 0.05)
    # the host's inputs at t = 0.05 (the step's outputs used the inputs held as lines)
    set_real([VR[n] for n in INPUTS], [0.01, 0.3, -0.02, 0.2])
    before = _outputs(s, kind)
    for i, name in enumerate(INPUTS):
        set_real([VR[name]], [[0.01, 0.3, -0.02, 0.2][i] + 0.001])
        after = _outputs(s, kind)
        changed = {k for k in after if after[k] != before[k]}
        assert changed == {k for k, (_, inputs) in EXPECTED.items() if name in inputs}, name
        before = after


def test_a_state_changes_exactly_the_outputs_declared_to_depend_on_it():
    """FMI 3.0 Model Exchange: fmi3SetContinuousStates, one state at a time."""
    s = _slaves()["fmi3"](instance_name="me")
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    from fmu_src.HalfCarSeat_fmi3 import ME_STATES
    y = [0.011, -0.007, 0.013, 0.005, 0.0031, 0.07, -0.05, 0.09, 0.02, -0.013]
    y += [0.2 + 0.01 * k for k in range(len(ME_STATES) - len(STATES))]  # the ride states
    s.set_time(0.1)
    s.set_continuous_states(y)
    from fmu_src.HalfCarSeat_fmi3 import ACCEPTED_POINT_VR
    s.set_float64([ACCEPTED_POINT_VR], [0.0])  # an accepted point: the extrema are not all 0
    before = _outputs(s, "fmi3")
    for i, name in enumerate(ME_STATES):
        y[i] += 1e-3
        s.set_continuous_states(y)
        after = _outputs(s, "fmi3")
        changed = {k for k in after if after[k] != before[k] and not
                   (math.isnan(after[k]) and math.isnan(before[k]))}
        expected = {k for k, (states, _) in EXPECTED.items() if name in states}
        expected |= {k for k, (ride, _) in RIDE.items() if name in ride}
        assert changed == expected, name
        before = after


# -- FMI 3.0 output flags ----------------------------------------------------------------------

#: The flags pythonfmu3 0.3.4's wrapper copies from update_discrete_states' result, by exact
#: name (pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp, UpdateDiscreteStates).
DISCRETE_FLAGS = ("discreteStatesNeedUpdate", "terminateSimulation",
                  "nominalContinuousStatesChanged", "valuesOfContinuousStatesChanged",
                  "nextEventTimeDefined")


def test_update_discrete_states_sets_every_flag_on_every_call():
    """A host that pre-sets discreteStatesNeedUpdate = true must read false back: the result
    must carry every FMI name (pythonfmu3's own result class misspells two)."""
    s = _slaves()["fmi3"](instance_name="flags")
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    T, xi = 11.1 / 22.2, (1.2 + 1.7) / 22.2  # MODEL.md: bump length and rear delay
    seen = []
    for t in (0.0, 0.2, T, 0.6, xi + T, 2.0):
        s.set_time(t)
        r = s.update_discrete_states()
        for flag in DISCRETE_FLAGS:
            assert isinstance(getattr(r, flag), bool), (t, flag)
        assert r.discreteStatesNeedUpdate is False and r.terminateSimulation is False
        assert r.nominalContinuousStatesChanged is False
        assert r.valuesOfContinuousStatesChanged is False
        assert isinstance(r.nextEventTime, float)
        seen.append((r.nextEventTimeDefined, r.nextEventTime if r.nextEventTimeDefined else None))
    # the bump's kinks: t = xi (rear starts, 0.13 s), T (front ends), xi + T; none after
    assert seen == [(True, xi), (True, T), (True, xi + T), (True, xi + T), (False, None),
                    (False, None)]


def test_model_exchange_writes_every_flag_a_host_pre_set(fmu3_path, tmp_path):
    """Through the binary, every flag pre-set to true (the FMI 3.0 reference host's habit):
    fmi3UpdateDiscreteStates writes all five flags (and the next event time while one is
    left); fmi3CompletedIntegratorStep's flags are written by pythonfmu3's C side."""
    r = child(fmu3_path, tmp_path, "me_flags")
    xi = (1.2 + 1.7) / 22.2  # MODEL.md: the rear tire meets the bump first kink at xi
    assert r["update at 0.0"] == [False, False, False, False, True, pytest.approx(xi)]
    assert r["update at 0.7"][:5] == [False] * 5  # after xi + T: no event left
    assert r["completed"] == [False, False]


def test_do_step_result_carries_status_and_every_flag():
    """pythonfmu3 reads ``status`` and ``terminateSimulation`` from do_step's result (and never
    writes eventHandlingNeeded / earlyReturn itself): all are set, on success and refusal."""
    s = _slaves()["fmi3"](instance_name="step")
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    for result, status in ((s.do_step(0.0, 0.1), OK), (s.do_step(0.5, 0.1), 3)):
        assert int(result.status) == status
        assert result.terminateSimulation is False
        assert result.eventHandlingNeeded is False and result.earlyReturn is False


# -- units: the declared BaseUnits against SI, from the unit symbols alone -------------------

#: SI: the newton in base units; kg, m, s and rad are base units of FMI's BaseUnit.
SI = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1},
      "N": {"kg": 1, "m": 1, "s": -2}}


def _dimension(symbol: str) -> dict[str, int]:
    """Base-unit exponents of a symbol like ``N.s/m`` or ``kg.m2``, worked out from SI.

    Grammar of the symbols used (Modelica style): factors joined by ``.``, an optional
    ``/`` before the denominator's factors, an integer exponent after a factor.
    """
    out: dict[str, int] = {}
    if symbol == "1":  # dimensionless (a ratio: DLC, crest factor)
        return out
    numerator, _, denominator = symbol.partition("/")
    for sign, part in ((1, numerator), (-1, denominator)):
        for factor in filter(None, part.split(".")):
            name = factor.rstrip("0123456789")
            power = int(factor[len(name):] or 1)
            for base, e in SI[name].items():
                out[base] = out.get(base, 0) + sign * power * e
    return {k: e for k, e in out.items() if e}


def test_dimension_parser_knows_its_units():
    assert _dimension("1") == {}
    assert _dimension("N.s/m") == {"kg": 1, "s": -1}
    assert _dimension("N/m3") == {"kg": 1, "m": -2, "s": -2}
    assert _dimension("rad/s2") == {"rad": 1, "s": -2}


@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_declared_units_have_their_si_dimensions(kind, fmu_path, fmu3_path):
    """The BaseUnit exponents in each modelDescription (as fmpy reads them) equal those worked
    out from the unit's symbol and SI's newton; every Real variable's unit is declared."""
    md = read_model_description(str({"fmi2": fmu_path, "fmi3": fmu3_path}[kind]))
    declared = {}
    for u in md.unitDefinitions:
        if re.search(r"[A-Za-z]\d*\.\d", u.name):
            # a non-integer exponent (VDV's m/s1.75): FMI's BaseUnit cannot express it
            assert u.baseUnit is None, u.name
            declared[u.name] = None
            continue
        declared[u.name] = {k: getattr(u.baseUnit, k) for k in ("kg", "m", "s", "rad")
                            if getattr(u.baseUnit, k, 0)}
        assert declared[u.name] == _dimension(u.name), u.name
    used = {v.unit for v in md.modelVariables if v.type in ("Real", "Float64")}
    assert used == set(declared)
