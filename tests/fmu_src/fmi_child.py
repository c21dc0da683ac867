"""A host for one FMI call sequence, run as a child process by tests/fmu_src/test_guard.py.

``python tests/fmu_src/fmi_child.py FMU UNZIPDIR SCENARIO`` runs ``SCENARIO`` (a function below) on
the FMU (FMI 2.0 or 3.0, co-simulation, through fmpy's thin ctypes layer) and prints one
JSON line with what it observed. A crash of the binary (a double free, a segfault) is then
the child's exit status, which the test reports, instead of the end of the test session.
Not a test module (pytest collects ``test_*.py`` only).
"""
from __future__ import annotations

import ctypes
import gc
import json
import math
import sys
import weakref

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


class Host:
    """One instance of the FMU, driven through fmpy, with its log messages recorded."""

    def __init__(self, path: str, unzipdir: str, name: str = "child"):
        self.md = read_model_description(path)
        self.version = self.md.fmiVersion[0]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        ident = self.md.coSimulation.modelIdentifier
        if self.version == "2":
            from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                                   fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, free)
            from fmu_src.checks.harness import FMI2_TEXT_LOGGER, fmi2_text, fmi2_text_logger
            self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                               modelIdentifier=ident, instanceName=name)
            cb = fmi2CallbackFunctions()
            self._logger = FMI2_TEXT_LOGGER(
                lambda env, inst, status, cat, msg, first: self.log.append(
                    (int(status), fmi2_text(msg, first).decode())))
            cb.logger = fmi2_text_logger(self._logger)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._callbacks = cb
            self.s.instantiate(callbacks=cb, loggingOn=True)
        else:
            from fmpy.fmi3 import FMU3Slave
            self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                               modelIdentifier=ident, instanceName=name)
            self.s.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg:
                               self.log.append((int(status), msg.decode())))

    def call(self, fn, *args) -> int:
        """Run an fmpy call; its FMI status (fmpy raises above warning)."""
        try:
            fn(*args)
            return OK
        except FMICallException as e:
            return e.status

    def init(self) -> int:
        if self.version == "2":
            self.s.setupExperiment(startTime=0.0)
            self.s.enterInitializationMode()
        else:
            self.s.enterInitializationMode(startTime=0.0)
        return self.call(self.s.exitInitializationMode)

    def step(self, t: float, h: float) -> int:
        return self.call(self.s.doStep, t, h)

    def get(self, *names: str) -> list[float]:
        vrs = [self.vr[n] for n in names]
        return list(self.s.getReal(vrs) if self.version == "2" else self.s.getFloat64(vrs))

    def set(self, name: str, value: float) -> int:
        setter = self.s.setReal if self.version == "2" else self.s.setFloat64
        return self.call(setter, [self.vr[name]], [value])

    def errors(self) -> list[str]:
        return [msg for status, msg in self.log if status >= ERROR]

    def free(self) -> None:
        """fmiFreeInstance, keeping the binary loaded (later instances use it)."""
        if self.version == "2":
            self.s.fmi2FreeInstance(self.s.component)
        else:
            self.s.fmi3FreeInstance(self.s.component)


def _peak(path, unzipdir) -> float:
    """A fresh instance's a_p_absmax after one 3 s step: the host is still healthy."""
    h = Host(path, unzipdir, "fresh")
    h.init()
    h.step(0.0, 3.0)
    value = h.get("a_p_absmax")[0]
    h.free()
    return value


def nan_step(path, unzipdir) -> dict:
    """Defect 1: doStep with a NaN step size, free the instance, then a fresh instance."""
    h = Host(path, unzipdir)
    h.init()
    status = h.step(0.0, math.nan)
    after = h.step(0.0, 0.5)  # the instance still steps from where it was
    errors = h.errors()
    h.free()
    return {"status": status, "after": after, "errors": errors, "peak": _peak(path, unzipdir)}


def bad_communication_points(path, unzipdir) -> dict:
    """Defect 2: gap, repeat, step back, zero and negative step sizes, each after a good step."""
    h = Host(path, unzipdir)
    h.init()
    names = ("a_p", "x_v", "a_p_absmax")
    results = {"first": h.step(0.0, 0.5)}
    before = h.get(*names)
    for label, t, step in (("gap", 0.6, 0.5), ("repeat", 0.0, 0.5), ("back", 0.25, 0.5),
                           ("zero", 0.5, 0.0), ("negative", 0.5, -0.1), ("inf", 0.5, math.inf),
                           ("nan time", math.nan, 0.5)):
        n = len(h.errors())
        status = h.step(t, step)
        results[label] = {"status": status, "messages": h.errors()[n:],
                          "unchanged": h.get(*names) == before}
    results["continue"] = h.step(0.5, 2.5)
    results["end"] = h.get(*names)
    h.free()
    clean = Host(path, unzipdir, "clean")
    clean.init()
    clean.step(0.0, 0.5)
    clean.step(0.5, 2.5)
    results["clean_end"] = clean.get(*names)
    clean.free()
    return results


def _slave_objects():
    """The FMU's slave instances in this process (pythonfmu runs them in our interpreter)."""
    gc.collect()
    return [o for o in gc.get_objects()
            if type(o).__name__ == "HalfCarSeat" and hasattr(o, "log_queue")]


def _counts(slave) -> list[int]:
    return [sys.getrefcount(o) for o in (slave, type(slave), slave.log_queue)]


def refcounts(path, unzipdir, balance: str = "on") -> dict:
    """Reference counts of the slave, its class and its log queue around refused calls.

    ``balance = "off"`` disables the workaround in this child first (to measure the
    wrapper's over-release itself); the child then exits without freeing (that would crash).
    """
    h = Host(path, unzipdir)
    (slave,) = _slave_objects()
    binary = sys.modules["halfcar_core.pythonfmu_fixes"]  # the FMU's copy of fmu_src/pythonfmu_fixes.py
    if balance == "off":
        binary.FIXED_IN = {}
    alive = weakref.ref(slave)
    before = _counts(slave)
    # a refused value (Refused path) and an internal error (an FMU state whose fields have
    # the right names but not the right types: the generic exception path)
    refused = h.set("m_p", -1.0)
    after_refused = _counts(slave)
    result = {"refused": refused, "before": before, "after_refused": after_refused}
    if balance == "off":
        print(json.dumps(result), flush=True)
        import os
        os._exit(0)
    del slave
    h.free()
    gc.collect()  # the FMI 3.0 slave's variable getters close over it (a cycle)
    result["freed"] = alive() is None
    result["peak"] = _peak(path, unzipdir)
    return result


def reframe(real: bytes, payload: bytes) -> bytes:
    """``payload`` in the frame of the serialized FMU state ``real`` (fmu_src/native/guard.c:
    32 bytes, the payload length at 16 and an FNV-1a 64 checksum of bytes 0-23 and the
    payload at 24, little-endian), so that the binary passes it on to the slave."""
    head = bytearray(real[:24])
    head[16:24] = len(payload).to_bytes(8, "little")
    h = 0xcbf29ce484222325
    for byte in bytes(head) + payload:
        h = ((h ^ byte) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return bytes(head) + h.to_bytes(8, "little") + payload


def bad_state(path, unzipdir) -> dict:
    """An FMU state with the right fields but a wrong type inside (the guard's generic path)."""
    h = Host(path, unzipdir)
    h.init()
    (slave,) = _slave_objects()
    state = slave._get_fmu_state()
    state["simulation"]["y"] = 5  # tuple(5) raises TypeError inside _set_fmu_state
    if h.version == "2":
        real = h.s.serializeFMUstate(h.s.getFMUstate())
    else:
        real = h.s.serializeFMUState(h.s.getFMUState())
    blob = reframe(bytes(real), json.dumps(state).encode())
    before = _counts(slave)
    if h.version == "2":
        restored = h.s.deSerializeFMUstate(blob)
        status = h.call(h.s.setFMUstate, restored)
    else:
        restored = h.s.deserializeFMUState(blob)
        status = h.call(h.s.setFMUState, restored)
    after = _counts(slave)
    alive = weakref.ref(slave)
    del slave
    h.free()
    gc.collect()
    return {"status": status, "before": before, "after": after, "freed": alive() is None,
            "errors": h.errors(), "peak": _peak(path, unzipdir)}


def fixed_parameter(path, unzipdir) -> dict:
    """Defect 4: a parameter set after exitInitializationMode is refused in both FMUs."""
    h = Host(path, unzipdir)
    if h.version == "2":
        h.s.setupExperiment(startTime=0.0)
        h.s.enterInitializationMode()
    else:
        h.s.enterInitializationMode(startTime=0.0)
    during = h.set("k_sf", 20000.0)           # allowed in initialization mode
    h.call(h.s.exitInitializationMode)
    value = h.get("k_sf")[0]
    input_after = h.set("u_f", 0.01)          # inputs may change at any time
    n = len(h.errors())
    after = h.set("k_sf", 30000.0)
    messages = h.errors()[n:]
    h.free()
    return {"during": during, "value": value, "input_after": input_after, "after": after,
            "messages": messages, "peak": _peak(path, unzipdir)}


def me_flags(path, unzipdir) -> dict:
    """FMI 3.0 Model Exchange with every output flag pre-set to true, as the FMI 3.0
    reference host does: what the FMU writes back (left true, discreteStatesNeedUpdate would
    make such a host iterate forever at t = 0)."""
    from ctypes import byref
    from fmpy.fmi3 import FMU3Model, fmi3Boolean, fmi3Float64
    md = read_model_description(path)
    m = FMU3Model(guid=md.guid, unzipDirectory=unzipdir,
                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    m.instantiate()
    m.enterInitializationMode(startTime=0.0)
    m.exitInitializationMode()
    out = {}
    for t in (0.0, 0.7):  # before the bump's last kink, and after it
        m.setTime(t)
        flags = [fmi3Boolean(True) for _ in range(5)]
        next_time = fmi3Float64(-1.0)
        m.fmi3UpdateDiscreteStates(m.component, *[byref(f) for f in flags], byref(next_time))
        out[f"update at {t}"] = [bool(f.value) for f in flags] + [next_time.value]
    m.enterContinuousTimeMode()
    enter, terminate = fmi3Boolean(True), fmi3Boolean(True)
    m.fmi3CompletedIntegratorStep(m.component, fmi3Boolean(True), byref(enter), byref(terminate))
    out["completed"] = [bool(enter.value), bool(terminate.value)]
    m.terminate()
    m.fmi3FreeInstance(m.component)
    return out


if __name__ == "__main__":
    fmu, unzip, scenario, *rest = sys.argv[1:]
    unzip = extract(fmu, unzip)
    print(json.dumps(globals()[scenario](fmu, unzip, *rest)), flush=True)
