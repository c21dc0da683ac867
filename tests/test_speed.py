"""What makes an evaluation cheap changes no value: the slave's base attributes set without
pythonfmu's uuid, and the plant's speed switch (``ride_measures = 0`` where nothing read
depends on it)."""
from __future__ import annotations

import math

import pytest

from fmu_src import model, pythonfmu_fixes
from optimizer import config
from optimizer.campaign import plant_spec
from optimizer.objective import Measure
from optimizer.plant import FmuPlant, OutputSwitch, PlantSpec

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


def _switch_settings(plant: FmuPlant, condition: int = 0) -> list:
    return plant._switches[condition]


def _paper(fmu_path, **replace) -> PlantSpec:
    import dataclasses
    return dataclasses.replace(plant_spec(config.paper(), fmu_path), **replace)


DESIGNS = [dict(zip(model.DESIGN_NAMES, x)) for x in (
    (35e3, 35e3, 55e3, 5.5e6, 750.0, 750.0, 750.0),
    (18e3, 22e3, 40e3, 1.0e6, 1800.0, 1400.0, 400.0),
    (50e3, 10e3, 90e3, 9.0e6, 300.0, 2900.0, 1200.0))]


def test_the_paper_study_switches_the_ride_measures_off_and_reads_the_same_bits(fmu_path):
    on = FmuPlant(_paper(fmu_path, switches=()))
    off = FmuPlant(_paper(fmu_path))
    try:
        assert _switch_settings(on) == []
        assert [st[2] for st in _switch_settings(off)] == [0]
        for design in DESIGNS:
            a, b = on.evaluate(design), off.evaluate(design)
            assert a.ok and b.ok
            assert a.metrics.keys() == b.metrics.keys() and a.metrics == b.metrics
            assert all(math.copysign(1, a.metrics[k]) == math.copysign(1, b.metrics[k])
                       for k in a.metrics)
        # what the switch leaves out reads 0 there: the plant read none of it
        series = off.signals(DESIGNS[1], ["a_p", "a_p_w_rms"])
        assert series["a_p_w_rms"][-1] > 0.0  # a ride output asked for: the switch stays off
    finally:
        on.close()
        off.close()


def test_a_study_that_reads_a_ride_measure_keeps_them_on(fmu_path):
    measures = config.paper().measures + (Measure("a_p_w", "rms", "a_p_w_rms"),)
    with FmuPlant(_paper(fmu_path, measures=measures)) as plant:
        assert _switch_settings(plant) == []
        ev = plant.evaluate(DESIGNS[0])
        assert ev.ok and ev.metrics["a_p_w_rms"] > 0.0


def test_a_ride_measures_value_the_config_fixes_is_left_as_it_is(fmu_path):
    spec = _paper(fmu_path)
    with FmuPlant(_paper(fmu_path, parameters=spec.parameters + (("ride_measures", 1),))) as plant:
        assert _switch_settings(plant) == []


def test_a_foreign_fmu_without_the_parameter_gets_no_switch(c_fmus):
    spec = PlantSpec(str(c_fmus["early"]), ("c",), (Measure("ise", "final", "ise"),),
                     stop_time=1.0,
                     switches=(OutputSwitch("ride_measures", 0, frozenset({"a_p_w_rms"})),))
    with FmuPlant(spec) as plant:
        assert plant._setups[0].switches == () and _switch_settings(plant) == []
        assert plant.evaluate([2.0]).ok


def test_a_switch_whose_outputs_the_fmu_lacks_is_not_set(fmu_path):
    switch = OutputSwitch("ride_measures", 0, frozenset({"no_such_output"}))
    with FmuPlant(_paper(fmu_path, switches=(switch,))) as plant:
        assert _switch_settings(plant) == []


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
