"""Work around an exit-time double free in the pythonfmu / pythonfmu3 binaries.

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


def balance_fatal_release(slave) -> None:
    """Call just before an exception leaves the slave for pythonfmu's C++ wrapper.

    On that path pythonfmu 0.7 (``handle_py_exception`` -> ``cleanPyObject``) releases its
    references to the slave, its class and its log queue without forgetting them, and
    releases them again when the instance is freed or reset: one release too many each.
    Without this, the slave (no reference cycles keep it alive) is freed twice and the
    host crashes in ``fmi2FreeInstance``; with it, every reference count stays true.
    """
    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    for obj in (slave, type(slave), slave.log_queue):
        incref(obj)
