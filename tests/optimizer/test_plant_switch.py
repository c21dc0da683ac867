"""The plant's speed switch: ``ride_measures = 0`` where nothing a simulation reads depends on
it, on an FMU that declares it, never over a fixed value; the values read are the same bits."""
from __future__ import annotations

import math

from fmu_src import model
from optimizer import config
from optimizer.campaign import plant_spec
from optimizer.objective import Measure
from optimizer.plant import FmuPlant, OutputSwitch, PlantSpec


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


def test_a_foreign_fmu_without_the_parameter_gets_no_switch(test_fmus):
    spec = PlantSpec(str(test_fmus["early"]), ("c",), (Measure("ise", "final", "ise"),),
                     stop_time=1.0,
                     switches=(OutputSwitch("ride_measures", 0, frozenset({"a_p_w_rms"})),))
    with FmuPlant(spec) as plant:
        assert plant._setups[0].switches == () and _switch_settings(plant) == []
        assert plant.evaluate([2.0]).ok


def test_a_switch_whose_outputs_the_fmu_lacks_is_not_set(fmu_path):
    switch = OutputSwitch("ride_measures", 0, frozenset({"no_such_output"}))
    with FmuPlant(_paper(fmu_path, switches=(switch,))) as plant:
        assert _switch_settings(plant) == []
