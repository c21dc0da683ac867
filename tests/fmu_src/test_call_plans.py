"""The slave's fast paths: a setReal of parameters before initialization, and a getReal
answered by a plan per list of value references, agree with the checks and reads value by
value."""
import pytest

from fmu_src import model, slave, variables
from fmu_src.HalfCarSeat import HalfCarSeat

VR = {v.name: vr for vr, v in enumerate(variables.VARIABLES)}


def _slave():
    return HalfCarSeat(instance_name="plans", resources="", logger=None, visible=False)


def test_a_refused_value_in_a_list_is_refused_as_alone_and_the_earlier_ones_are_set():
    s = _slave()
    vrs = [VR["k_sf"], VR["m_p"], VR["c_p"]]
    with pytest.raises(ValueError, match="m_p = -1 is outside the allowed range"):
        s.set_real(vrs, [30000.0, -1.0, 900.0])
    assert s.k_sf == 30000.0 and s.c_p == model.UNOPTIMIZED["c_p"]


def test_a_list_sets_what_value_by_value_sets():
    a, b = _slave(), _slave()
    names = list(model.DESIGN_NAMES) + ["dt", "m_p"]
    values = [1.5 * model.UNOPTIMIZED[n] for n in model.DESIGN_NAMES] + [0.002, 80.0]
    a.set_real([VR[n] for n in names], values)
    for n, x in zip(names, values):
        b.set_real([VR[n]], [x])
    assert all(getattr(a, n) == getattr(b, n) == x for n, x in zip(names, values))


def test_a_read_plan_answers_in_the_order_asked():
    s = _slave()
    s.set_real([VR[n] for n in model.DESIGN_NAMES], [40000.0, 30000.0, 5e4, 1e6, 2000.0,
                                                     1500.0, 800.0])
    s.setup_experiment(0.0, 1.0, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    s.do_step(0.0, 0.5)
    names = ["a_p_max", "k_sf", "x_p", "a_p_rms", "c_p", "a_p", "a_p_max"]
    got = s.get_real([VR[n] for n in names])
    # each alone, through a fresh slave's getattr (outputs formed when first read)
    assert got == [float(getattr(s, n)) for n in names]
    assert got[1] == 40000.0 and got[4] == 800.0 and got[0] == got[-1]
    assert s.get_real([VR["a_p_max"]]) == [got[0]]
