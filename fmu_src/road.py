"""Road profiles seen by the tires (paper eqs. 7-8).

Each profile returns the road height and its exact rate under the front and the rear
tire: ``(u_f, du_f, u_r, du_r)``. The functions are plain float code so that the pure
Python path and the numba kernel run the same source.
"""
from __future__ import annotations

import math

from ._jit import jitable

#: Integer codes of the road sources (the FMU's ``road`` variable).
ROAD_EXTERNAL = 0
ROAD_BUMP = 1


@jitable
def bump(t: float, h: float, omega: float, T: float, xi: float):
    """One full sine period of height ``h`` under the front tire, delayed by ``xi`` at the rear.

    ``u_f = h sin(omega t)`` for ``0 <= t <= T``, ``u_r = h sin(omega (t - xi))`` for
    ``xi <= t <= xi + T``, zero elsewhere; the rates are the exact derivatives (zero
    outside the bump).
    """
    if 0.0 <= t <= T:
        u_f = h * math.sin(omega * t)
        du_f = h * omega * math.cos(omega * t)
    else:
        u_f = 0.0
        du_f = 0.0
    tr = t - xi
    if 0.0 <= tr <= T:
        u_r = h * math.sin(omega * tr)
        du_r = h * omega * math.cos(omega * tr)
    else:
        u_r = 0.0
        du_r = 0.0
    return u_f, du_f, u_r, du_r


def bump_constants(V: float, wavelength: float, L_f: float, L_r: float):
    """``(omega, T, xi)`` of the paper's bump for speed ``V`` and the wheelbase ``L_f + L_r``."""
    omega = 2.0 * math.pi * V / wavelength
    T = wavelength / V
    xi = (L_f + L_r) / V
    return omega, T, xi


@jitable
def linear(t: float, t0: float, u_f0: float, du_f: float, u_r0: float, du_r: float):
    """External road held as a line through its value and rate at the communication point ``t0``."""
    s = t - t0
    return u_f0 + du_f * s, du_f, u_r0 + du_r * s, du_r
