"""What makes an FMU evaluation cheap changes no value: the slave's base attributes set
without pythonfmu's uuid, and the flush of tiny values decided in one pass."""
from __future__ import annotations

import pytest

from fmu_src import model, pythonfmu_fixes

KWARGS = dict(instance_name="speed", resources="/nonexistent/resources", logger=0, visible=0)


def _slave_classes():
    from pythonfmu import Fmi2Slave
    from pythonfmu3 import Fmi3SlaveBase
    from fmu_src import HalfCarSeat, HalfCarSeat_fmi3
    return [(HalfCarSeat.HalfCarSeat, Fmi2Slave), (HalfCarSeat_fmi3.HalfCarSeat, Fmi3SlaveBase)]


@pytest.mark.parametrize("cls, base", _slave_classes(), ids=["fmi2", "fmi3"])
def test_a_slave_has_what_the_wrapper_base_init_sets(cls, base):
    # the base __init__ run on a bare object is the reference; the slaves set the same
    reference = object.__new__(cls)
    base.__init__(reference, **KWARGS)
    first, second = cls(**KWARGS), cls(**{**KWARGS, "instance_name": "other", "visible": 1})
    for name, value in reference.__dict__.items():
        assert name in first.__dict__ and name in second.__dict__, name
        if isinstance(value, (list, dict)):  # containers: empty and each instance's own
            assert first.__dict__[name] == value == second.__dict__[name]
            assert first.__dict__[name] is not second.__dict__[name], name
    assert (second.instance_name, second.visible) == ("other", 1)
    assert first.instance_name == "speed" and first.resources == KWARGS["resources"]
    assert first.modelName == second.modelName == cls.__name__
    assert first.log_queue is not second.log_queue and first.vars is not second.vars


def test_a_base_setting_something_else_runs_at_every_construction():
    class Base:
        def __init__(self, **kwargs):
            self.own = object()  # neither a keyword, an empty container nor a constant
            self.instance_name = kwargs["instance_name"]

    class Slave(Base):
        def __init__(self, **kwargs):
            pythonfmu_fixes.init_base(self, Base, kwargs)

    a, b = Slave(**KWARGS), Slave(**KWARGS)
    assert a.own is not b.own and a.instance_name == b.instance_name == "speed"



def test_the_flush_of_tiny_values_follows_its_rule_on_any_mix():
    # the rule, written here: state and accelerations below TINY in magnitude read +0.0 (-0.0
    # too); in the metrics only the decaying slots, and only if one of them is tiny and not 0
    import random
    from fmu_src import cosim
    tiny, decaying = cosim.TINY, set(cosim._DECAYING)

    def rule(y, m, a):
        flat = lambda vs: tuple(0.0 if abs(v) < tiny else v for v in vs)  # noqa: E731
        if any(i in decaying and 0.0 < abs(v) < tiny for i, v in enumerate(m)):
            m = tuple(0.0 if i in decaying and abs(v) < tiny else v for i, v in enumerate(m))
        return flat(y), tuple(m), flat(a)

    rng = random.Random(7)
    pool = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 0.99e-280, -1.01e-280, 1.0, -2.5, 1e-200]
    for _ in range(5000):
        y = tuple(rng.choice(pool) for _ in range(10))
        a = tuple(rng.choice(pool) for _ in range(5))
        m = tuple(rng.choice(pool) if rng.random() < 0.3 else 0.0
                  for _ in range(len(model.METRIC_SLOT_NAMES)))
        got, want = cosim._flushed(y, m, a), rule(y, m, a)
        assert [[repr(v) for v in part] for part in got] == \
            [[repr(v) for v in part] for part in want], (y, m, a)
