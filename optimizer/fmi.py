"""Thin wrappers over fmpy's FMI 2.0 and FMI 3.0 co-simulation slaves.

Each offers the few calls one evaluation needs, with the same meaning for both
versions, and collects the FMU's warning and error messages into a list (``log``) as
``(status, message)``, formatted with their printf arguments. fmpy raises
``FMICallException`` for a call that returns an error, and so do these; a setter's error
is :class:`Refused` (the FMU refuses a value).
"""
from __future__ import annotations

import itertools
import operator
from typing import Callable, Protocol

from . import pythonfmu_host

#: fmpy's type names of floating-point variables: FMI 2.0 Real, FMI 3.0 Float64 and Float32.
REAL_TYPES = ("Real", "Float64")
FLOAT_TYPES = REAL_TYPES + ("Float32",)
#: fmpy's type names of integer variables (an Enumeration is set as an integer too).
INTEGER_TYPES = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                 "Int64", "UInt64")
STRING_TYPES = ("String",)
BOOLEAN_TYPES = ("Boolean",)
#: FMI 3.0 Binary: set and read as bytes.
BINARY_TYPES = ("Binary",)
#: The range of each sized FMI 3.0 integer type (Integer: FMI 2.0's 32-bit int).
INTEGER_RANGES = {"Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**63, 2**63 - 1),
                  **{f"Int{n}": (-2**(n - 1), 2**(n - 1) - 1) for n in (8, 16, 32, 64)},
                  **{f"UInt{n}": (0, 2**n - 1) for n in (8, 16, 32, 64)}}

#: One value to set: ``(fmpy type name, value reference, value, before)``; ``before``: set
#: before Initialization Mode (else in it).
Setting = tuple


class Refused(Exception):
    """An fmiSet call returned an error status: the FMU refuses a value it was given (it
    knows rules its modelDescription cannot state: a mass must be > 0, not >= 0). The
    message is fmpy's; ``function`` names the call (``fmi2SetReal``)."""

    def __init__(self, error):
        super().__init__(str(error))
        self.function, self.status = error.function, error.status


class Instance(Protocol):
    """One co-simulation instance of an FMU."""

    def reset(self) -> None: ...

    def initialize(self, stop_time: float, settings: list[Setting],
                   tolerance: float | None = None) -> None:
        """Set up the experiment (``tolerance``: the relative tolerance of a variable-step
        FMU, None: undefined), set each of ``settings`` before or in Initialization Mode as
        it says, initialize."""

    def step(self, t: float, h: float) -> None: ...

    def get(self, kind: str, vrs: list[int]) -> list:
        """The values of variables of fmpy type ``kind``."""

    def free(self) -> None: ...


class _Slave:
    """What both versions do alike: reset, end (terminate, then free), typed set and get."""
    _fmu = None
    _SET: dict = {}
    _GET: dict = {}

    def reset(self) -> None:
        self._fmu.reset()

    def free(self) -> None:
        for call in (self._fmu.terminate, self._fmu.freeInstance):
            try:
                call()
            except Exception:  # after an error status only freeInstance is allowed
                pass

    def _set(self, settings) -> None:
        """Set ``settings``: one call per type, in the order the types first appear, each
        type's values in the order given (FMI gives the order of values set before or in
        Initialization Mode no meaning). A call that returns an error raises
        :class:`Refused`."""
        by_kind: dict[str, tuple[list, list]] = {}
        for kind, vr, value, _ in settings:
            vrs, values = by_kind.setdefault(kind, ([], []))
            vrs.append(vr)
            values.append(value)
        for kind, (vrs, values) in by_kind.items():
            try:
                self._set_values(kind, vrs, values)
            except Exception as e:
                from fmpy.fmi1 import FMICallException  # here: nothing on the path that works
                if isinstance(e, FMICallException):
                    raise Refused(e) from None
                raise

    def _set_values(self, kind: str, vrs: list[int], values: list) -> None:
        getattr(self._fmu, self._SET[kind])(vrs, values)

    def get(self, kind: str, vrs: list[int]) -> list:
        if not vrs:
            return []
        return list(getattr(self._fmu, self._GET[kind])(list(vrs)))

    def reader(self, kind: str, vrs: list[int]) -> Callable[[], list]:
        """``read()``: ``get(kind, vrs)``, prepared once for repeated reads."""
        return lambda: self.get(kind, vrs)

    def initializer(self, stop_time: float, layout: list[Setting],
                    tolerance: float | None = None) -> Callable[[list], None]:
        """``init(values)``: what ``initialize(stop_time, settings, tolerance)`` does for the
        settings of ``layout`` (their types, value references and ``before``; their values
        are ignored) with the values ``values``, in ``layout``'s order. Prepared once for
        calls that differ only in their values."""
        def init(values: list) -> None:
            self.initialize(stop_time, [(kind, vr, value, before) for (kind, vr, _, before), value
                                        in zip(layout, values)], tolerance)
        return init


def _accessors(version: int) -> tuple[dict, dict]:
    """fmpy's setter and getter method name of each type name, FMI ``version``."""
    if version == 2:
        names = {**{k: "Real" for k in REAL_TYPES}, **{k: "Integer" for k in INTEGER_TYPES},
                 "Boolean": "Boolean", "String": "String"}
    else:
        names = {**{k: k for k in INTEGER_TYPES + FLOAT_TYPES if k not in ("Real", "Integer")},
                 "Enumeration": "Int64", "Boolean": "Boolean", "String": "String",
                 "Binary": "Binary"}
    return ({k: f"set{v}" for k, v in names.items()}, {k: f"get{v}" for k, v in names.items()})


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


#: FMI 2.0 types set and read through ctypes arrays kept per list of value references:
#: ``(C type, getter, setter)`` of fmpy's FMU2Slave. fmpy's ``getReal``/``setReal`` make both
#: arrays at every call and read the values back element by element, about 3 µs each of the
#: four calls an evaluation makes (about 5 % of the paper's evaluation).
_FMI2_ARRAYS = {"Real": ("fmi2Real", "fmi2GetReal", "fmi2SetReal"),
                "Integer": ("fmi2Integer", "fmi2GetInteger", "fmi2SetInteger"),
                "Enumeration": ("fmi2Integer", "fmi2GetInteger", "fmi2SetInteger")}
#: Lists of value references whose arrays an instance keeps (a plant reads a few).
_KEPT_ARRAYS = 64
#: The FMI 2.0 functions of an evaluation, called as fmpy's ctypes functions (their argument
#: and result types set by fmpy) with fmpy's status rule (:func:`_ok`): fmpy's methods add
#: two Python calls to each, about 0.4 µs of each of the 9 calls of an evaluation.
_DIRECT = ("fmi2Reset", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
           "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2GetReal", "fmi2SetReal",
           "fmi2GetInteger", "fmi2SetInteger")


def _direct_functions(fmu) -> dict:
    """fmpy's ctypes function of each of :data:`_DIRECT`, or its method where fmpy logs the
    calls (``fmiCallLogger``) or keeps no such function (another fmpy version)."""
    functions = getattr(fmu, "_functions", None)
    if getattr(fmu, "fmiCallLogger", None) is not None or not isinstance(functions, dict):
        functions = {}
    return {name: functions.get(name) or getattr(fmu, name) for name in _DIRECT}


def _ok(function: str, status) -> None:
    """fmpy's rule: a status above warning raises ``FMICallException``."""
    if status > 1:
        from fmpy.fmi1 import FMICallException
        raise FMICallException(function=function, status=status)


class Fmi2Instance(_Slave):
    """An FMI 2.0 co-simulation instance (fmpy ``FMU2Slave``)."""
    _SET, _GET = _accessors(2)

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
        self._c = _direct_functions(self._fmu)
        self._component = self._fmu.component
        if python_fmu:
            pythonfmu_host.release_at_exit(unzip_dir)

    def free(self) -> None:
        super().free()
        release_callbacks(self._callbacks)

    def _arrays(self, kind: str, vrs) -> tuple:
        """``(value references, values, count, getter, setter)`` for ``vrs`` of ``kind``: the
        ctypes arrays made once per list of value references, and the FMI functions' names."""
        key = (kind, tuple(vrs))
        kept = self.__dict__.setdefault("_kept", {})
        arrays = kept.get(key)
        if arrays is None:
            from fmpy import fmi2
            ctype, getter, setter = _FMI2_ARRAYS[kind]
            n = len(key[1])
            if len(kept) >= _KEPT_ARRAYS:
                kept.clear()
            arrays = kept[key] = ((fmi2.fmi2ValueReference * n)(*key[1]),
                                  (getattr(fmi2, ctype) * n)(), n, getter, setter)
        return arrays

    def get(self, kind: str, vrs: list[int]) -> list:
        if kind not in _FMI2_ARRAYS or not vrs:
            return super().get(kind, vrs)
        refs, values, n, getter, _ = self._arrays(kind, vrs)
        _ok(getter, self._c[getter](self._component, refs, n, values))
        return values[:]

    def reader(self, kind, vrs):
        if kind not in _FMI2_ARRAYS or not vrs:
            return super().reader(kind, vrs)
        refs, values, n, getter, _ = self._arrays(kind, vrs)
        call, component = self._c[getter], self._component

        def read() -> list:
            _ok(getter, call(component, refs, n, values))
            return values[:]
        return read

    def _set_values(self, kind: str, vrs: list[int], values: list) -> None:
        if kind not in _FMI2_ARRAYS:
            return super()._set_values(kind, vrs, values)
        refs, buffer, n, _, setter = self._arrays(kind, vrs)
        buffer[:] = values
        _ok(setter, self._c[setter](self._component, refs, n, buffer))

    def reset(self) -> None:
        _ok("fmi2Reset", self._c["fmi2Reset"](self._component))

    def initializer(self, stop_time, layout, tolerance=None):
        # The calls of initialize, each type's values gathered by one itemgetter into a kept
        # array: an evaluation's set-up without forming and grouping its settings.
        if any(kind not in _FMI2_ARRAYS for kind, _, _, _ in layout):
            return super().initializer(stop_time, layout, tolerance)
        c, component = self._c, self._component
        setup = (c["fmi2SetupExperiment"], (component, 0 if tolerance is None else 1,
                 0.0 if tolerance is None else tolerance, 0.0, 0 if stop_time is None else 1,
                 0.0 if stop_time is None else stop_time))
        enter, leave = c["fmi2EnterInitializationMode"], c["fmi2ExitInitializationMode"]
        groups = ([], [])  # before Initialization Mode, in it: (name, call, arrays, pick)
        for when, calls in zip((True, False), groups):
            kinds: dict[str, list[int]] = {}
            for i, (kind, _, _, b) in enumerate(layout):
                if bool(b) is when:
                    kinds.setdefault(kind, []).append(i)
            for kind, index in kinds.items():
                refs, buffer, n, _, setter = self._arrays(kind, [layout[i][1] for i in index])
                pick = (operator.itemgetter(*index) if n > 1
                        else (lambda values, i=index[0]: (values[i],)))
                calls.append((setter, c[setter], refs, buffer, n, pick))

        def set_all(calls, values: list) -> None:
            for setter, call, refs, buffer, n, pick in calls:
                buffer[:] = pick(values)
                status = call(component, refs, n, buffer)
                if status > 1:
                    from fmpy.fmi1 import FMICallException
                    raise Refused(FMICallException(function=setter, status=status))

        before, after = groups

        def init(values: list) -> None:
            _ok("fmi2SetupExperiment", setup[0](*setup[1]))
            set_all(before, values)
            _ok("fmi2EnterInitializationMode", enter(component))
            if after:
                set_all(after, values)
            _ok("fmi2ExitInitializationMode", leave(component))
        return init

    def initialize(self, stop_time, settings, tolerance=None):
        # Values go in before enterInitializationMode wherever FMI allows it (fmpy does the
        # same): some exporters read them only then and ignore later ones silently.
        # setupExperiment's arguments as fmpy's FMU2Slave.setupExperiment forms them.
        c, component = self._c, self._component
        _ok("fmi2SetupExperiment", c["fmi2SetupExperiment"](
            component, 0 if tolerance is None else 1, 0.0 if tolerance is None else tolerance,
            0.0, 0 if stop_time is None else 1, 0.0 if stop_time is None else stop_time))
        self._set([s for s in settings if s[3]])
        _ok("fmi2EnterInitializationMode", c["fmi2EnterInitializationMode"](component))
        self._set([s for s in settings if not s[3]])
        _ok("fmi2ExitInitializationMode", c["fmi2ExitInitializationMode"](component))

    def step(self, t, h):
        # noSetFMUStatePriorToCurrentPoint = fmi2True, as fmpy's FMU2Slave.doStep passes it
        _ok("fmi2DoStep", self._c["fmi2DoStep"](self._component, t, h, 1))


class Fmi3Instance(_Slave):
    """An FMI 3.0 co-simulation instance (fmpy ``FMU3Slave``)."""
    _SET, _GET = _accessors(3)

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

    def initialize(self, stop_time, settings, tolerance=None):
        fmu = self._fmu
        self._set([s for s in settings if s[3]])
        fmu.enterInitializationMode(tolerance=tolerance, startTime=0.0, stopTime=stop_time)
        self._set([s for s in settings if not s[3]])
        fmu.exitInitializationMode()

    def step(self, t, h):
        _, terminate, early, last = self._fmu.doStep(currentCommunicationPoint=t,
                                                     communicationStepSize=h)
        if terminate or early:
            raise RuntimeError(f"the FMU stopped the step at t = {last:g} s "
                               f"({'terminateSimulation' if terminate else 'earlyReturn'})")


def instantiate(fmi_version: str, guid: str, model_identifier: str, unzip_dir: str,
                log: list) -> Instance:
    """A co-simulation instance of the FMU extracted in ``unzip_dir``."""
    cls = Fmi3Instance if fmi_version.startswith("3.") else Fmi2Instance
    return cls(guid, model_identifier, unzip_dir, log)
