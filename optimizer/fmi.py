"""Thin wrappers over fmpy's FMI 2.0 and FMI 3.0 co-simulation slaves.

Each offers the few calls one evaluation needs, with the same meaning for both
versions, and collects the FMU's warning and error messages into a list (``log``) as
``(status, message)``. fmpy raises ``FMICallException`` for a call that returns an error,
and so do these.
"""
from __future__ import annotations

import os
from typing import Protocol

from fmu_src.binary import release_at_exit

#: fmpy's type names of 64-bit floating-point variables, FMI 2.0 and FMI 3.0.
REAL_TYPES = ("Real", "Float64")


class Instance(Protocol):
    """One co-simulation instance of an FMU."""

    def reset(self) -> None: ...

    def initialize(self, stop_time: float, vrs: list[int], values: list[float]) -> None: ...

    def step(self, t: float, h: float) -> None: ...

    def get(self, vrs: list[int]) -> list[float]: ...

    def free(self) -> None: ...


class _Slave:
    """What both versions do alike: reset, and end (terminate, then free)."""
    _fmu = None

    def reset(self) -> None:
        self._fmu.reset()

    def free(self) -> None:
        for call in (self._fmu.terminate, self._fmu.freeInstance):
            try:
                call()
            except Exception:  # after an error status only freeInstance is allowed
                pass


def _recorder(log: list):
    """A function appending ``(status, message)`` for warnings and worse to ``log``."""
    def record(status, message) -> None:
        if status >= 1:
            log.append((int(status), message.decode("utf-8", "replace") if message else ""))
    return record


class Fmi2Instance(_Slave):
    """An FMI 2.0 co-simulation instance (fmpy ``FMU2Slave``)."""

    def __init__(self, guid: str, model_identifier: str, unzip_dir: str, log: list):
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)

        record = _recorder(log)

        def logger(component, instance, status, category, message):
            record(status, message)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # No fmpy.logging.addLoggerProxy: it keeps ONE process-wide target, so a second host
        # in the process (fmpy.simulate_fmu, another plant) would redirect our messages and
        # leave a dangling callback behind once it is freed. Messages arrive unformatted.
        self._callbacks = callbacks  # kept alive as long as the instance
        self._fmu = FMU2Slave(guid=guid, unzipDirectory=unzip_dir,
                              modelIdentifier=model_identifier, instanceName="plant")
        self._fmu.instantiate(callbacks=callbacks, loggingOn=True)
        # Any pythonfmu-built FMU (not only ours) double-frees its state at exit: release it
        # from this host's atexit instead (no-op for other FMUs).
        release_at_exit(os.path.join(unzip_dir, "resources"))

    def initialize(self, stop_time, vrs, values):
        fmu = self._fmu
        fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        fmu.enterInitializationMode()
        fmu.setReal(vrs, values)
        fmu.exitInitializationMode()

    def step(self, t, h):
        self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def get(self, vrs):
        return self._fmu.getReal(vrs)


class Fmi3Instance(_Slave):
    """An FMI 3.0 co-simulation instance (fmpy ``FMU3Slave``)."""

    def __init__(self, guid: str, model_identifier: str, unzip_dir: str, log: list):
        from fmpy.fmi3 import FMU3Slave

        record = _recorder(log)

        def logger(env, status, category, message):
            record(status, message)

        self._fmu = FMU3Slave(guid=guid, unzipDirectory=unzip_dir,
                              modelIdentifier=model_identifier, instanceName="plant")
        self._fmu.instantiate(loggingOn=True, logMessage=logger)
        release_at_exit(os.path.join(unzip_dir, "resources"))

    def initialize(self, stop_time, vrs, values):
        fmu = self._fmu
        fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        fmu.setFloat64(vrs, values)
        fmu.exitInitializationMode()

    def step(self, t, h):
        _, terminate, early, last = self._fmu.doStep(currentCommunicationPoint=t,
                                                     communicationStepSize=h)
        if terminate or early:
            raise RuntimeError(f"the FMU stopped the step at t = {last:g} s "
                               f"({'terminateSimulation' if terminate else 'earlyReturn'})")

    def get(self, vrs):
        return self._fmu.getFloat64(vrs)


def instantiate(fmi_version: str, guid: str, model_identifier: str, unzip_dir: str,
                log: list) -> Instance:
    """A co-simulation instance of the FMU extracted in ``unzip_dir``."""
    cls = Fmi3Instance if fmi_version.startswith("3.") else Fmi2Instance
    return cls(guid, model_identifier, unzip_dir, log)
