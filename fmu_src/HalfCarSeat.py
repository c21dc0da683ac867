"""pythonfmu slave: the half-car model as an FMI 2.0 co-simulation FMU.

A thin FMI 2.0 layer over :class:`slave.SlaveBase`, which holds the entry guard, the state
machine, the checks and the FMU state for both FMUs. This module maps pythonfmu's method
names and status enum, registers the variables for the modelDescription, which
:mod:`model_description` completes. Its variables are the rows of
:mod:`variables` (value reference = row); :mod:`cosim` advances the core's RK4 with internal
steps of ``dt`` inside each ``doStep``. Parameters are read at ``exitInitializationMode``
(pythonfmu also instantiates this class at build time, so ``__init__`` derives nothing from
them).

Inside the FMU the core is the package ``halfcar_core`` (a copy of ``fmu_src``'s model
modules, named apart so that it never clashes with an installed ``fmu_src``).
"""

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu import Fmi2Slave as _PythonFmuSlave
from pythonfmu.enums import Fmi2Status

if __package__:  # imported as fmu_src.HalfCarSeat (development)
    from . import model, model_description, pythonfmu_fixes, slave, variables
    from .slave import SETTABLE, SlaveBase, entry
else:  # loaded by the FMU's binary from resources/
    from halfcar_core import model, model_description, pythonfmu_fixes, slave, variables
    from halfcar_core.slave import SETTABLE, SlaveBase, entry

_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"parameter": Fmi2Variability.fixed, "input": Fmi2Variability.continuous,
                "output": Fmi2Variability.continuous}


class Fmi2Slave(SlaveBase, _PythonFmuSlave):
    """pythonfmu's Fmi2Slave under the shared slave base.

    Named ``Fmi2Slave`` because pythonfmu's binary finds the slave class by matching the line
    ``class <Name>(Fmi2Slave):`` in this file.
    """


class HalfCarSeat(Fmi2Slave):
    """5-DOF half-car with a cubic seat spring on the paper's road bump or an external road."""

    author = slave.AUTHOR
    description = (slave.DESCRIPTION
                   + ", RK4 with internal step dt; running ride-comfort peaks as outputs")
    license = slave.LICENSE
    version = slave.VERSION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=model.T_END,
                                           step_size=slave.DEFAULT_STEP)

    STATUS_ERROR = Fmi2Status.error
    STATUS_WARNING = Fmi2Status.warning
    # do_step: True is fmi2OK; False is fmi2Discard, for a refused step too (pythonfmu 0.7's
    # DoStep returns a bool: it cannot say fmi2Error). State and outputs keep current_time.
    STEP_OK, STEP_DISCARD, STEP_ERROR = True, False, False
    FMI_PREFIX = "fmi2"
    START_TIME_KNOWN = True

    def __init__(self, **kwargs):
        # fmi2Reset re-creates this object, once per evaluation in an optimizer: pythonfmu's
        # base attributes are set without its uuid, start values are copied in one go, and
        # the pythonfmu variable objects are made only for to_xml.
        pythonfmu_fixes.init_base(self, _PythonFmuSlave, kwargs)
        pythonfmu_fixes.release_at_exit(kwargs.get("resources"))
        self._init_core()

    # -- variables: value reference = row index in variables.VARIABLES -----------------------

    @entry()
    def get_real(self, vrs):
        return self._get_values(vrs, False)

    @entry(*SETTABLE)
    def set_real(self, vrs, values):
        self._set_values(vrs, values, False)

    @entry()
    def get_integer(self, vrs):
        return self._get_values(vrs, True)

    @entry(*SETTABLE)
    def set_integer(self, vrs, values):
        self._set_values(vrs, values, True)

    # -- modelDescription ------------------------------------------------------------------

    def _register_all(self):
        """pythonfmu's variable objects, in value-reference order (for the modelDescription)."""
        if self.vars:
            return
        for v in variables.VARIABLES:
            cls = Integer if v.integer else String if v.string else Real
            kwargs = dict(causality=_CAUSALITY[v.kind], variability=_VARIABILITY[v.kind],
                          description=v.description)
            if v.kind == "output":
                kwargs["getter"] = lambda name=v.name: getattr(self, name)
                kwargs["setter"] = None
            else:
                kwargs["setter"] = lambda value, var=v: self._set_checked(var, value)
            self.register_variable(cls(v.name, **kwargs))
        assert [sv.name for sv in self.vars.values()] == [v.name for v in variables.VARIABLES]

    def to_xml(self, model_options=dict()):
        """pythonfmu's description, completed (:func:`model_description.complete_fmi2`)."""
        self._register_all()
        return model_description.complete_fmi2(super().to_xml(model_options))
