"""Thin wrappers over fmpy's FMI 2.0 and FMI 3.0 co-simulation slaves.

Each offers the few calls one evaluation needs, with the same meaning for both
versions, and collects the FMU's warning and error messages into a list (``log``) as
``(status, message)``, formatted with their printf arguments. fmpy raises
``FMICallException`` for a call that returns an error, and so do these.
"""
from __future__ import annotations

import itertools
from typing import Callable, Protocol

from . import pythonfmu_host

#: fmpy's type names of 64-bit floating-point variables, FMI 2.0 and FMI 3.0.
REAL_TYPES = ("Real", "Float64")
#: fmpy's type names of integer variables (an Enumeration is set as an integer too).
INTEGER_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                 "Int64", "UInt64")
STRING_TYPES = ("String",)


class Instance(Protocol):
    """One co-simulation instance of an FMU."""

    def reset(self) -> None: ...

    def initialize(self, stop_time: float, vrs: list[int], values: list[float],
                   typed: tuple = ()) -> None:
        """Set up, set the Real ``values`` and the ``typed`` ``(type, vr, value)`` ones (Integer,
        Enumeration, String parameters), initialize."""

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


def _set_typed(fmu, typed, setters: dict) -> None:
    """Set ``(fmpy type, vr, value)`` triples with the setter of each type."""
    for kind, vr, value in typed:
        getattr(fmu, setters[kind])([vr], [value])


_FMI2_SETTERS = {**{k: "setInteger" for k in INTEGER_TYPES}, "String": "setString"}
_FMI3_SETTERS = {"Enumeration": "setInt64", "String": "setString",
                 **{k: f"set{k}" for k in INTEGER_TYPES if k not in ("Integer", "Enumeration")}}


def _recorder(log: list):
    """A function appending ``(status, message)`` for warnings and worse to ``log``."""
    def record(status, message) -> None:
        if status >= 1:
            log.append((int(status), message.decode("utf-8", "replace") if message else ""))
    return record


# FMI 2.0 log messages are printf formats with varargs, which a ctypes callback cannot
# receive. fmpy's C proxy (fmpy.logging.addLoggerProxy) formats them and then calls ONE
# process-wide Python target. That target is this dispatcher, alive as long as the module
# (never a dangling callback), routing each message by its componentEnvironment to the
# instance that logged it; messages of other fmpy hosts in the process go to fmpy's printer.
_targets: dict[int, Callable] = {}
_keys = itertools.count(1)


def _dispatch(env, instance, status, category, message) -> None:
    target = _targets.get(env or 0)
    if target is not None:
        target(status, message)
    else:
        from fmpy.fmi2 import printLogMessage
        printLogMessage(env, instance, status, category, message)


_dispatcher = None


def _fmi2_logger():
    global _dispatcher
    if _dispatcher is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE
        _dispatcher = fmi2CallbackLoggerTYPE(_dispatch)
    return _dispatcher


def fmi2_callbacks(log: list, formatted: bool):
    """FMI 2.0 callbacks whose logger appends ``(status, message)`` to ``log``; ``formatted``:
    through fmpy's formatting proxy (``callbacks.componentEnvironment`` is the dispatch key,
    to be released with :func:`release_callbacks`)."""
    from ctypes import byref

    from fmpy.fmi1 import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    record = _recorder(log)
    callbacks = fmi2CallbackFunctions()
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    if formatted:
        from fmpy.logging import addLoggerProxy
        key = next(_keys)
        _targets[key] = record
        callbacks.componentEnvironment = key
        callbacks.logger = _fmi2_logger()
        addLoggerProxy(byref(callbacks))  # (re)claims the proxy's one target for _dispatch
    else:
        def logger(component, instance, status, category, message):
            record(status, message)
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    return callbacks


def release_callbacks(callbacks) -> None:
    _targets.pop(callbacks.componentEnvironment or 0, None)


class Fmi2Instance(_Slave):
    """An FMI 2.0 co-simulation instance (fmpy ``FMU2Slave``)."""

    def __init__(self, guid: str, model_identifier: str, unzip_dir: str, log: list):
        from fmpy.fmi2 import FMU2Slave

        python_fmu = pythonfmu_host.is_pythonfmu(unzip_dir)
        # pythonfmu passes the slave's (already formatted) text as the format string, without
        # arguments: formatting it would read missing arguments at any '%' in the text. A shim
        # in front of it passes ("%s", text), which must be formatted.
        formatted = not python_fmu or pythonfmu_host.passes_text_as_argument(unzip_dir)
        self._callbacks = fmi2_callbacks(log, formatted=formatted)  # alive with the instance
        self._fmu = FMU2Slave(guid=guid, unzipDirectory=unzip_dir,
                              modelIdentifier=model_identifier, instanceName="plant")
        self._fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        if python_fmu:
            pythonfmu_host.release_at_exit(unzip_dir)

    def free(self) -> None:
        super().free()
        release_callbacks(self._callbacks)

    def initialize(self, stop_time, vrs, values, typed=()):
        fmu = self._fmu
        fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        fmu.enterInitializationMode()
        _set_typed(fmu, typed, _FMI2_SETTERS)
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
        self._fmu.instantiate(loggingOn=True, logMessage=logger)  # FMI 3.0: already formatted
        if pythonfmu_host.is_pythonfmu(unzip_dir):
            pythonfmu_host.release_at_exit(unzip_dir)

    def initialize(self, stop_time, vrs, values, typed=()):
        fmu = self._fmu
        fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        _set_typed(fmu, typed, _FMI3_SETTERS)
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
