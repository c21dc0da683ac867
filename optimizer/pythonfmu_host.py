"""What a Python host must do for an FMU built with pythonfmu or pythonfmu3 (and only then).

Such an FMU embeds the host's own interpreter. Both wrappers keep their interpreter state in
a static ``std::shared_ptr`` and also reset it from an ``__attribute__((destructor))``
(``finalizePythonInterpreter``): at process exit the state is released twice, and depending on
the heap the host aborts after all its work is done ("corrupted double-linked list").
Calling the exported ``finalizePythonInterpreter`` from ``atexit``, while Python is alive,
releases it once and turns both exit-time paths into no-ops. Other FMUs are left alone.

The campaign's worker processes end with ``os._exit`` and never reach either path; this is
for a process that keeps a plant until it exits normally (the Python API, the tests).
"""
from __future__ import annotations

import atexit
import ctypes
import os
import re
import sys
from pathlib import Path

_registered: set[str] = set()  # binaries whose release is registered in this process

#: The message pythonfmu's C wrapper logs after any exception in the slave, whatever it was
#: ("Fatal py exception encountered: [setReal] PyObject_CallMethod unknown error"): it
#: names the wrapper's call, the slave's own message before it names the problem.
_GENERIC = re.compile(r"Fatal py exception encountered|PyObject_CallMethod unknown error")


def is_generic(message: str) -> bool:
    """Whether ``message`` is pythonfmu's generic trailer of an exception, not the FMU's own."""
    return bool(_GENERIC.search(message))


def is_pythonfmu(unzip_dir: str | os.PathLike) -> bool:
    """Whether the extracted FMU was built with pythonfmu / pythonfmu3: both ship the slave's
    module name in ``resources/slavemodule.txt``."""
    return (Path(unzip_dir) / "resources" / "slavemodule.txt").is_file()


def passes_text_as_argument(unzip_dir: str | os.PathLike) -> bool:
    """Whether the extracted pythonfmu FMU's binary is a shim in front of pythonfmu's library
    (``libpythonfmu-export.so`` beside the model's binary, as this project builds it): the
    shim passes every FMI 2.0 message as ``("%s", text)``, so formatting reads it right."""
    for folder in Path(unzip_dir).glob("binaries/*"):
        names = {p.name for p in folder.glob("*.so")}
        if "libpythonfmu-export.so" in names and len(names) > 1:
            return True
    return False


def release_at_exit(unzip_dir: str | os.PathLike) -> None:
    """Register the exit-time release for the loaded binaries of a pythonfmu FMU."""
    if os.name != "posix" or not sys.orig_argv:
        return  # not a Python-started host: the binary finalizes the Python it started
    for lib in Path(unzip_dir).glob("binaries/*/*.so"):
        key = str(lib.resolve())
        if key in _registered:
            continue
        try:  # RTLD_NOLOAD: a handle only if the host has loaded this binary
            finalize = ctypes.CDLL(key, mode=os.RTLD_NOLOAD | os.RTLD_NOW).finalizePythonInterpreter
        except (OSError, AttributeError):
            continue
        _registered.add(key)
        atexit.register(finalize)
