"""Optional numba support: one decorator, so the model source stays plain Python.

``jitable`` marks a helper that the compiled kernel may call. With numba importable it
is numba's ``register_jitable`` (the function still runs as plain Python when called
from Python); without numba it returns the function unchanged.
"""
from __future__ import annotations

import os

try:  # numba is optional: the FMU needs only a Python 3 interpreter
    if os.environ.get("HALFCAR_NUMBA", "1") == "0":
        raise ImportError("numba disabled by HALFCAR_NUMBA=0")
    from numba.extending import register_jitable as jitable
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised by the pure-Python CI path
    HAVE_NUMBA = False

    def jitable(func):
        return func
