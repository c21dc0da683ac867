"""The plant's evaluation reads its values back in the getter call after the step: a value
the FMU does not hold is still reported as before, ahead of what a failed step reports."""
import pytest

from optimizer import fmi
from optimizer import plant as plant_mod
from optimizer.objective import Measure
from optimizer.plant import FmuPlant, PlantSpec

UNFIT = ("the FMU is unfit: c = 2.0 set in Initialization Mode reads 0.5 after initialization "
         "(the FMU ignores or replaces values set where FMI allows it)")


def _failing_step(monkeypatch, status):
    """Make every doStep of the plant's FMI 2.0 instances fail with ``status`` (after the FMU
    stepped), logging nothing of its own."""
    from fmpy.fmi1 import FMICallException
    real = fmi.Fmi2Instance.step

    def step(self, t, h):
        real(self, t, h)
        raise FMICallException(function="fmi2DoStep", status=status)
    monkeypatch.setattr(fmi.Fmi2Instance, "step", step)


def _plant(fmu, late: bool, monkeypatch):
    # late: values set in Initialization Mode, too late for this FMU (it reads them at
    # enterInitializationMode): c reads back as its start value, 0.5
    if late:
        monkeypatch.setattr(plant_mod, "_before", lambda v: False)
    return FmuPlant(PlantSpec(str(fmu), ("c",), (Measure("ise", "final", "ise"),),
                              stop_time=1.0))


@pytest.mark.parametrize("status", [2, 3])
def test_a_value_not_held_is_reported_ahead_of_a_failed_step(test_fmus, monkeypatch, status):
    with _plant(test_fmus["early"], True, monkeypatch) as plant:
        _failing_step(monkeypatch, status)
        e = plant.evaluate([2.0])
    assert e.status == "fmu_error" and e.reason == UNFIT


def test_after_a_fatal_step_nothing_is_read_back(test_fmus, monkeypatch):
    # FMI allows no call after fmi2Fatal: the step's error is the reason
    with _plant(test_fmus["early"], True, monkeypatch) as plant:
        _failing_step(monkeypatch, 4)
        e = plant.evaluate([2.0])
    assert e.status == "fmu_error" and e.reason.startswith("fmi2DoStep failed with status 4")


def test_a_failed_step_of_an_fmu_that_holds_its_values_is_the_reason(test_fmus, monkeypatch):
    with _plant(test_fmus["early"], False, monkeypatch) as plant:
        held = plant.evaluate([2.0])
        _failing_step(monkeypatch, 2)
        failed = plant.evaluate([2.0])
    assert held.ok and list(held.metrics.values())[0] > 0
    assert failed.status == "fmu_error" and failed.reason.startswith(
        "fmi2DoStep failed with status 2")


def test_a_value_not_held_after_a_successful_step(test_fmus, monkeypatch):
    # the getter call after the step reads it: the same reason as a read-back before the step
    with _plant(test_fmus["early"], True, monkeypatch) as plant:
        assert plant._merged == [("Real", [plant.info.variables["c"].valueReference,
                                           plant.info.variables["ise"].valueReference])]
        e = plant.evaluate([2.0])
    assert e.status == "fmu_error" and e.reason == UNFIT
