"""Work around pythonfmu's and pythonfmu3's costs and faults: an exit-time double free in
their binaries (:func:`release_at_exit`), an over-release on an exception
(:func:`balance_fatal_release`), the uuid drawn at every reset (:func:`init_base`).

Both wrappers keep their interpreter state in a static ``std::shared_ptr`` and also reset
it from an ``__attribute__((destructor))`` (``finalizePythonInterpreter``). At process
exit the static's destructor runs first and frees the state; the destructor function
then releases the same pointer again (valgrind: "Invalid read ... inside a block free'd"
in ``finalizePythonInterpreter``), and depending on the heap the host aborts with
"corrupted double-linked list" after all its work is done.

Calling the exported ``finalizePythonInterpreter`` from a Python ``atexit`` handler, while
the interpreter is still alive, releases the state once and leaves an empty pointer, so
both exit-time paths become no-ops. It is safe with instances still alive (they hold
their own references) and is only done for a binary that is already loaded, in a Python
host (a C host that lets the binary start Python finalizes it from that destructor).
"""
from __future__ import annotations

import atexit
import ctypes
import os
import sys
import uuid
from collections import OrderedDict
from pathlib import Path

# Binaries already registered in this process (a loaded library's state is per path).
_registered: set[str] = set()


def release_at_exit(resources: str | None) -> None:
    """Register the atexit release for the loaded binaries of the FMU whose resources are given."""
    if not resources or os.name != "posix" or resources in _registered:
        return
    if _embedded():
        # Python was started inside a C host (by pythonfmu's binary, which finalizes it from
        # the very destructor this works around, so a handler here would re-enter it; or by
        # the FMU's native shim, which never finalizes it and releases the state itself).
        return
    _registered.add(resources)  # looked at once per FMU location (reset re-creates slaves)
    for lib in Path(resources).parent.glob("binaries/*/*.so"):
        key = str(lib.resolve())
        if key in _registered:
            continue
        try:  # RTLD_NOLOAD: a handle only if the host has loaded it (not at build time)
            handle = ctypes.CDLL(key, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
            finalize = handle.finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        _registered.add(key)
        atexit.register(finalize)


def _embedded() -> bool:
    """True when no Python executable started this interpreter (it runs inside a C host)."""
    orig = getattr(sys, "orig_argv", None)  # 3.10+: the executable's own command line
    if orig is not None:
        return not orig
    return not getattr(sys, "argv", None) or sys.argv == [""]  # 3.8/3.9: an embedded argv


#: pythonfmu / pythonfmu3 over-release on a Python exception: ``PySlaveInstance::
#: handle_py_exception`` calls ``cleanPyObject()``, which ``Py_XDECREF``s ``pClass_``,
#: ``pInstance_`` and ``pMessages_`` without clearing them; ``~PySlaveInstance``
#: (fmi2FreeInstance) and ``initialize`` (fmi2Reset) release them again. Upstream source:
#: https://github.com/NTNU-IHB/PythonFMU and https://github.com/stephensmith25/PythonFMU3,
#: ``pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp``. Measured in pythonfmu 0.7.0 and
#: pythonfmu3 0.3.4 by tests/fmu_src/test_guard.py::test_reference_counts_survive_a_refused_call
#: (which fails once an installed version no longer over-releases). First fixed release of
#: each (None: none known); from that version on the balance is not applied.
FIXED_IN: dict[str, str | None] = {"pythonfmu": None, "pythonfmu3": None}


def wrapper_of(slave) -> tuple[str, str]:
    """``(package, version)`` of the pythonfmu flavour whose slave class ``slave`` extends."""
    for cls in type(slave).__mro__:
        package = cls.__module__.split(".")[0]
        if package in ("pythonfmu", "pythonfmu3"):
            from importlib import import_module
            return package, import_module(package + "._version").__version__
    return "", ""


def _release(version: str) -> tuple:
    return tuple(int(part) if part.isdigit() else 0 for part in version.split(".")[:3])


def over_releases(package: str, version: str) -> bool:
    """Whether the C++ wrapper of ``package`` ``version`` over-releases on an exception."""
    if package not in FIXED_IN:
        return False
    fixed = FIXED_IN[package]
    return fixed is None or _release(version) < _release(fixed)


def balance_fatal_release(slave) -> None:
    """Call just before an exception leaves the slave for pythonfmu's C++ wrapper.

    On that path pythonfmu 0.7 and pythonfmu3 0.3.4 (``handle_py_exception`` ->
    ``cleanPyObject``) release their references to the slave, its class and its log queue
    without forgetting them, and release them again when the instance is freed or reset:
    one release too many each. Without this, the slave (no reference cycles keep it alive)
    is freed twice and the host crashes in ``fmi2FreeInstance``; with it, every reference
    count stays true. Only for the wrapper versions :func:`over_releases` says need it.
    """
    if not over_releases(*wrapper_of(slave)):
        return
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    for obj in (slave, type(slave), slave.log_queue):
        incref(obj)


#: What the base ``__init__`` of pythonfmu's ``Fmi2Slave`` / pythonfmu3's ``Fmi3SlaveBase``
#: sets, per slave class and keyword names (in order): ``(constants, fresh containers, taken
#: from the keywords)``, or None where it sets something else (then it runs every time).
_BASE_ATTRIBUTES: dict = {}
#: Values an instance may share with the others of its class (immutable).
_CONSTANT_TYPES = (type(None), bool, int, float, str, uuid.UUID)
#: Containers the base ``__init__`` creates empty, one per instance.
_FRESH_TYPES = (list, dict, OrderedDict)


def init_base(slave, base: type, kwargs: dict) -> None:
    """``base.__init__(slave, **kwargs)`` for pythonfmu's / pythonfmu3's slave base, at a
    fraction of its cost.

    Both wrappers call the slave class again at every fmi2Reset / fmi3Reset (an optimizer
    resets once per evaluation), and the base ``__init__`` draws a ``uuid1`` there, 8 of its
    11 µs. That uuid is only the ``guid`` pythonfmu writes into a modelDescription at build
    time, which :mod:`fmu_src.build` replaces by the content-derived one; nothing reads it at
    run time. So the first construction per class runs the real ``__init__`` and records
    what it set: the keyword values, empty containers (made anew for every instance) and
    constants (the uuid among them, shared by the instances of the process). Later ones set
    the same. Anything else it sets (a newer pythonfmu) makes every construction run it.
    """
    key = (type(slave), tuple(kwargs))
    if key not in _BASE_ATTRIBUTES:
        base.__init__(slave, **kwargs)
        _BASE_ATTRIBUTES[key] = _recorded(slave.__dict__, kwargs)
        return
    known = _BASE_ATTRIBUTES[key]
    if known is None:
        base.__init__(slave, **kwargs)
        return
    constants, fresh, given = known
    d = slave.__dict__
    d.update(constants)
    for name, make in fresh:
        d[name] = make()
    for name in given:
        d[name] = kwargs[name]


def _recorded(values: dict, kwargs: dict):
    """:data:`_BASE_ATTRIBUTES`' entry for the attributes ``values`` a base ``__init__``
    set from ``kwargs``, or None if one is neither a keyword, an empty container nor a
    constant."""
    constants, fresh, given = {}, [], []
    for name, value in values.items():
        if name in kwargs and value is kwargs[name]:
            given.append(name)
        elif type(value) in _FRESH_TYPES and not value:
            fresh.append((name, type(value)))
        elif type(value) in _CONSTANT_TYPES:
            constants[name] = value
        else:
            return None
    return constants, tuple(fresh), tuple(given)
