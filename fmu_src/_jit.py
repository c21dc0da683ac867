"""Optional numba support: one decorator, so the model source stays plain Python.

``jitable`` marks a helper that the compiled kernel may call (``inlined`` one whose body
numba copies into its callers). With numba importable it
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

    def inlined(func):
        """``jitable``, its body inlined into each caller by numba before typing, so that a
        constant argument prunes the caller's branches (one source, specialized loops)."""
        return jitable(inline="always")(func)
except ImportError:  # pragma: no cover - exercised by the pure-Python CI path
    HAVE_NUMBA = False

    def jitable(func):
        return func

    def inlined(func):
        return func
