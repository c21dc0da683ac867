"""One FMI harness: an FMU extracted, its model description read, instances through fmpy."""
from __future__ import annotations

import math
import tempfile
import zipfile
from pathlib import Path
from typing import Optional

#: Stop time of a run when the FMU's DefaultExperiment gives none.
DEFAULT_STOP = 3.0


def _text_logger_type():
    import ctypes
    return ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                            ctypes.c_char_p, ctypes.c_void_p)


#: An FMI 2.0 logger in Python that also receives the first vararg (an untouched pointer):
#: the message is a printf format, and the FMU's binary passes its text as ``("%s", text)``.
#: On x86-64 and AArch64 Linux a first vararg travels where a sixth argument would.
FMI2_TEXT_LOGGER = _text_logger_type()


def fmi2_text_logger(callback):
    """``callback`` (a :data:`FMI2_TEXT_LOGGER`) as fmpy's ``fmi2CallbackLoggerTYPE``."""
    import ctypes
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE
    return ctypes.cast(callback, fmi2CallbackLoggerTYPE)


def fmi2_text(message: Optional[bytes], first: Optional[int]) -> bytes:
    """The text of an FMI 2.0 message: the ``"%s"`` argument, or the message itself (read as
    text, not formatted: any other argument is left alone)."""
    import ctypes
    if message == b"%s" and first:
        return ctypes.string_at(first)
    return message or b""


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
        self.types = {v.name: v.type for v in self.md.modelVariables}
        #: What instances made by :meth:`instance` logged: (instance, status, category, message).
        self.log: list[tuple[str, int, str, str]] = []
        self._callbacks = None
        # scalars only: an FMI 3.0 array output takes one value per element
        self.outputs = [v.name for v in self.md.modelVariables
                        if v.causality == "output" and v.type in ("Real", "Float64")
                        and not v.dimensions]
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
    def tolerance(self) -> Optional[float]:
        """The DefaultExperiment's tolerance (handed to the FMU at set-up, as fmpy does), or None."""
        de = self.md.defaultExperiment
        return float(de.tolerance) if de is not None and de.tolerance is not None else None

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
            inst.setupExperiment(tolerance=self.tolerance, startTime=0.0)
            inst.enterInitializationMode()
            inst.exitInitializationMode()
        else:
            inst.enterInitializationMode(tolerance=self.tolerance, startTime=0.0)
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

    def instance(self, name: Optional[str] = None) -> "Instance":
        """A new co-simulation instance with logging on, its messages recorded in :attr:`log`."""
        return Instance(self, name or self._name("inst"))

    def fmi2_callbacks(self):
        """fmi2CallbackFunctions whose logger records into :attr:`log` (kept alive here).
        Not fmpy's logger proxy: it keeps one process-wide target, so a later fmpy
        simulation in the process would redirect (and later dangle) this logger."""
        if self._callbacks is None:
            from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE,
                                   fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, free)

            def logger(env, instance_name, status, category, message, first):
                try:  # must never raise inside the C callback
                    self.log.append(((instance_name or b"").decode(), int(status),
                                     (category or b"").decode(),
                                     fmi2_text(message, first).decode()))
                except Exception:  # pragma: no cover
                    pass

            cb = fmi2CallbackFunctions()
            self._logger = FMI2_TEXT_LOGGER(logger)  # alive with the callbacks
            cb.logger = fmi2_text_logger(self._logger)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = cb
        return self._callbacks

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


class Instance:
    """One co-simulation instance (``.s``: fmpy's slave) with the usual call sequence as
    methods, instantiated with logging on; :meth:`messages` is what it logged."""

    def __init__(self, fmu: Fmu, name: str):
        self.fmu, self.name = fmu, name
        kw = dict(guid=fmu.token, unzipDirectory=str(fmu.dir),
                  modelIdentifier=fmu.cs.modelIdentifier, instanceName=name)
        if fmu.version == 2:
            from fmpy.fmi2 import FMU2Slave
            self.s = FMU2Slave(**kw)
            self.s.instantiate(callbacks=fmu.fmi2_callbacks(), loggingOn=True)
        else:
            from fmpy.fmi3 import FMU3Slave

            def log_message(env, status, category, message):  # no instance name in FMI 3.0
                try:
                    fmu.log.append((name, int(status), (category or b"").decode(),
                                    (message or b"").decode()))
                except Exception:  # pragma: no cover
                    pass

            self.s = FMU3Slave(**kw)
            self.s.instantiate(loggingOn=True, logMessage=log_message)

    def set(self, values: dict) -> None:
        """Set variables one by one, each by its declared type."""
        for key, value in values.items():
            vr, kind = [self.fmu.vr[key]], self.fmu.types[key]
            if kind in ("Integer", "Enumeration", "Int32", "Int64"):
                if self.fmu.version == 2:
                    self.s.setInteger(vr, [int(value)])
                else:
                    getattr(self.s, "setInt64" if kind in ("Int64", "Enumeration")
                            else "setInt32")(vr, [int(value)])
            elif kind == "String":
                self.s.setString(vr, [str(value)])
            else:
                (self.s.setReal if self.fmu.version == 2 else self.s.setFloat64)(
                    vr, [float(value)])

    def init(self, values: Optional[dict] = None) -> "Instance":
        """Initialization mode at t = 0 with ``values`` set, then exit it."""
        if self.fmu.version == 2:
            self.s.setupExperiment(startTime=0.0)
            self.s.enterInitializationMode()
        else:
            self.s.enterInitializationMode(startTime=0.0)
        self.set(values or {})
        self.s.exitInitializationMode()
        return self

    def step(self, t: float, h: float):
        return self.fmu.step(self.s, t, h)

    def get(self, names) -> dict:
        return dict(zip(names, self.fmu.get(self.s, names)))

    def messages(self) -> list[tuple[int, str]]:
        """(status, message) of everything this instance logged."""
        return [(st, msg) for inst, st, _, msg in self.fmu.log if inst == self.name]

    def free(self) -> None:
        """terminate and freeInstance (fmpy then unloads the binary unless another
        instance keeps it loaded)."""
        self.s.terminate()
        self.s.freeInstance()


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
