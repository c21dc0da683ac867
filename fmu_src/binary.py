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
their own references) and is only done for a binary that is already loaded.
"""
from __future__ import annotations

import atexit
import ctypes
import os
from pathlib import Path

# Binaries already registered in this process (a loaded library's state is per path).
_registered: set[str] = set()


def release_at_exit(resources: str | None) -> None:
    """Register the atexit release for the loaded binaries of the FMU whose resources are given."""
    if not resources or os.name != "posix":
        return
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
