"""One FMI harness: an FMU extracted, its model description read, instances through fmpy."""
from __future__ import annotations

import math
import tempfile
import zipfile
from pathlib import Path
from typing import Optional

#: Stop time of a run when the FMU's DefaultExperiment gives none.
DEFAULT_STOP = 3.0


class Fmu:
    """An FMU extracted into ``workdir``, with its model description and value references."""

    def __init__(self, path: Path | str, workdir: Path):
        import fmpy
        self.path = Path(path)
        self.md = fmpy.read_model_description(str(self.path))
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.dir = Path(tempfile.mkdtemp(prefix=f"fmi{self.version}_", dir=workdir))
        with zipfile.ZipFile(self.path) as zf:
            zf.extractall(self.dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables
                        if v.causality == "output" and v.type in ("Real", "Float64")]
        self.cs = self.md.coSimulation
        self.me = self.md.modelExchange
        self.token = self.md.guid
        self.label = f"FMI {self.md.fmiVersion}"
        self._serial = 0

    @property
    def stop_time(self) -> float:
        """The DefaultExperiment's stop time, else :data:`DEFAULT_STOP`."""
        de = self.md.defaultExperiment
        return float(de.stopTime) if de is not None and de.stopTime is not None else DEFAULT_STOP

    @property
    def binary(self) -> Path:
        ident = (self.cs or self.me).modelIdentifier
        platform = "linux64" if self.version == 2 else "x86_64-linux"
        return self.dir / "binaries" / platform / f"{ident}.so"

    def _name(self, prefix):
        self._serial += 1
        return f"{prefix}{self._serial}"

    # Co-Simulation through fmpy

    def slave(self, params: Optional[dict] = None, name: str = "cs"):
        """An initialized co-simulation instance with ``params`` set."""
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave
            inst = FMU2Slave(guid=self.token, unzipDirectory=str(self.dir),
                             modelIdentifier=self.cs.modelIdentifier,
                             instanceName=self._name(name))
            inst.instantiate()
        else:
            from fmpy.fmi3 import FMU3Slave
            inst = FMU3Slave(guid=self.token, unzipDirectory=str(self.dir),
                             modelIdentifier=self.cs.modelIdentifier,
                             instanceName=self._name(name))
            inst.instantiate()
        self.initialize(inst, params)
        return inst

    def initialize(self, inst, params: Optional[dict] = None):
        params = params or {}
        if params:
            self.set(inst, params)
        if self.version == 2:
            inst.setupExperiment(startTime=0.0)
            inst.enterInitializationMode()
            inst.exitInitializationMode()
        else:
            inst.enterInitializationMode(startTime=0.0)
            inst.exitInitializationMode()

    def set(self, inst, values: dict):
        vrs = [self.vr[n] for n in values]
        if self.version == 2:
            inst.setReal(vrs, list(values.values()))
        else:
            inst.setFloat64(vrs, list(values.values()))

    def get(self, inst, names) -> list:
        vrs = [self.vr[n] for n in names]
        return list(inst.getReal(vrs) if self.version == 2 else inst.getFloat64(vrs))

    def step(self, inst, t, h):
        if self.version == 2:
            status = inst.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        else:
            status = inst.doStep(t, h)
        return status

    def run(self, params: Optional[dict] = None, steps=((0.0, DEFAULT_STOP),)) -> dict:
        """Outputs after the given ``(t, h)`` steps from a fresh instance."""
        inst = self.slave(params)
        try:
            for t, h in steps:
                self.step(inst, t, h)
            return dict(zip(self.outputs, self.get(inst, self.outputs)))
        finally:
            inst.terminate()
            free_instance(inst)

    # Model Exchange through fmpy (FMI 3.0)

    def model_instance(self, name: str = "me"):
        """An FMI 3.0 ME instance, initialized and in continuous-time mode."""
        from fmpy.fmi3 import FMU3Model
        inst = FMU3Model(guid=self.token, unzipDirectory=str(self.dir),
                         modelIdentifier=self.me.modelIdentifier, instanceName=self._name(name))
        inst.instantiate()
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        inst.updateDiscreteStates()
        inst.enterContinuousTimeMode()
        return inst


def free_instance(inst):
    """``fmiFreeInstance`` without unloading the binary (see :func:`check_host_exit`)."""
    if hasattr(inst, "fmi2FreeInstance"):
        inst.fmi2FreeInstance(inst.component)
    else:
        inst.fmi3FreeInstance(inst.component)


def chunks(n: int, h: float):
    return tuple((i * h, h) for i in range(n))


def differing(a: dict, b: dict) -> list:
    """Names whose values differ (bitwise; NaN equals NaN)."""
    return [k for k in a if not (a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])))]


def relative_error(a, b):
    return abs(a - b) / abs(b)
