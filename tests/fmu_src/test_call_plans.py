"""The slave's prepared calls: a setReal of Real parameters checked all at once, and a
getReal answered by a plan per list of value references, agree with the checks and reads
value by value."""
import math
import random

import pytest

from fmu_src import model, slave, variables
from fmu_src.HalfCarSeat import HalfCarSeat

VR = {v.name: vr for vr, v in enumerate(variables.VARIABLES)}


def _slave():
    return HalfCarSeat(instance_name="plans", resources="", logger=None, visible=False)


def _admissible(v, value) -> bool:
    """The rule a Real parameter's value obeys (written here): a float, finite, above its min
    (strictly for a positive one) and at most its max."""
    if type(value) is not float or not -math.inf < value < math.inf:
        return False
    if v.min is not None and not (value > v.min if v.positive else value >= v.min):
        return False
    return v.max is None or value <= v.max


def test_the_batch_check_is_the_range_rule_on_random_values():
    rnd = random.Random(20)
    rows = list(slave._REAL_PARAMETER_RANGES.items())
    edges = [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, -5e-324, 1e308, -1.0, 1.0]
    for _ in range(20000):
        picked = rnd.sample(rows, rnd.randint(1, 6))
        values = []
        for vr, _ in picked:
            v = variables.VARIABLES[vr]
            c = rnd.random()
            if c < 0.3:
                x = rnd.choice(edges)
            elif c < 0.5 and v.min is not None:
                x = rnd.choice([v.min, math.nextafter(v.min, math.inf),
                                math.nextafter(v.min, -math.inf)])
            elif c < 0.6 and v.max is not None:
                x = rnd.choice([v.max, math.nextafter(v.max, math.inf),
                                math.nextafter(v.max, -math.inf)])
            elif c < 0.65:
                x = rnd.choice([1, True, "1.0", None])
            else:
                x = rnd.uniform(-1e4, 1e4) * 10.0 ** rnd.randint(-6, 6)
            values.append(x)
        want = all(_admissible(variables.VARIABLES[vr], x) for (vr, _), x in zip(picked, values))
        assert slave._SetPlan([row for _, row in picked]).admits(values) is want, values


def test_a_refused_value_in_a_batch_is_refused_as_alone_and_the_earlier_ones_are_set():
    s = _slave()
    vrs = [VR["k_sf"], VR["m_p"], VR["c_p"]]
    with pytest.raises(ValueError, match="m_p = -1 is outside the allowed range"):
        s.set_real(vrs, [30000.0, -1.0, 900.0])
    assert s.k_sf == 30000.0 and s.c_p == model.UNOPTIMIZED["c_p"]


def test_a_batch_sets_what_value_by_value_sets():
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
