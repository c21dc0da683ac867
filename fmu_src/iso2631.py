"""ISO 2631-1 frequency weighting Wk (vertical seat acceleration) as a linear filter.

MODEL.md (ride) section 3 writes ``Wk = Hh Hl Ht Hs``: four second-order factors in
``s = j 2 pi f``, eight poles in four complex-conjugate pairs, no direct feedthrough (Hl
and Ht are strictly proper). :func:`wk` evaluates it as written.

The model integrates the filter with the same RK4 step as the mechanics, driven by the
seat acceleration of the four RK4 stages (the filter does not feed back, so this is RK4
on the joint system). It does so in modal coordinates: with the partial fractions
``Wk(s) = sum_i r_i / (s - p_i)``, each pole pair is one complex state
``z' = p z + a_p``, and ``a_w = sum 2 Re(r_i z_i)`` over the four poles with positive
imaginary part. RK4 commutes with a linear change of coordinates, so this is the same
RK4 step as on any realisation of the filter (to rounding), at half the arithmetic of a
biquad cascade: one RK4 step of ``z' = p z + u`` is ``z+ = R(q) z + h sum_j g_j(q) u_j``
with ``q = h p`` (:func:`step_coefficients`). The eight filter states are the real and
imaginary parts of the four ``z_i``.

Plain float code, compiled by numba with the model (see :mod:`fmu_src.kernel`).
"""
from __future__ import annotations

import math

from ._jit import jitable

#: Corner frequencies (Hz) and quality factors of ISO 2631-1 for Wk (MODEL.md (ride) section 3).
F1, F2, F3, F4, Q4, F5, Q5, F6, Q6 = 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91
#: Integration time of the running r.m.s. behind MTVV (ISO 2631-1 clause 6.3.1), s.
TAU_MTVV = 1.0

_W1, _W2, _W3, _W4, _W5, _W6 = (2.0 * math.pi * f for f in (F1, F2, F3, F4, F5, F6))
_SQ2 = math.sqrt(2.0)


def wk(f: float) -> complex:
    """Analytic ``Wk(j 2 pi f)`` from the four factors as MODEL.md (ride) writes them."""
    return _wk_s(2j * math.pi * f)


def _wk_s(s: complex) -> complex:
    hh = 1.0 / (1.0 + _SQ2 * _W1 / s + (_W1 / s) ** 2)
    hl = 1.0 / (1.0 + _SQ2 * s / _W2 + (s / _W2) ** 2)
    ht = (1.0 + s / _W3) / (1.0 + s / (Q4 * _W4) + (s / _W4) ** 2)
    hs = (1.0 + s / (Q5 * _W5) + (s / _W5) ** 2) / (1.0 + s / (Q6 * _W6) + (s / _W6) ** 2) \
        * (_W5 / _W6) ** 2
    return hh * hl * ht * hs


#: Denominators ``s^2 + a1 s + a0`` of Hh, Hl, Ht, Hs (each factor written monic): ``(a1, a0)``.
_DENS = ((_SQ2 * _W1, _W1 ** 2), (_SQ2 * _W2, _W2 ** 2), (_W4 / Q4, _W4 ** 2), (_W6 / Q6, _W6 ** 2))


def _modes() -> tuple[tuple[complex, ...], tuple[complex, ...]]:
    """Poles with positive imaginary part (one per factor) and their residues in Wk."""
    poles = tuple(complex(-0.5 * a1, 0.5 * math.sqrt(4.0 * a0 - a1 * a1)) for a1, a0 in _DENS)
    # r = lim (s - p) Wk(s): Wk with the factor (s - p)(s - conj p) of p's denominator
    # removed, times (s - conj p)^-1, at s = p.
    residues = tuple(_without(p, a1, a0) / (p - p.conjugate()) for (a1, a0), p in zip(_DENS, poles))
    return poles, residues


def _without(s: complex, a1: float, a0: float) -> complex:
    """``Wk(s) * (s^2 + a1 s + a0)``, the pole pair of ``(a1, a0)`` divided out, at ``s``."""
    # Numerators of the monic factors: Hh s^2, Hl w2^2, Ht w4^2 (1 + s/w3), Hs (with its
    # gain (w5/w6)^2) s^2 + s w5/Q5 + w5^2.
    value = (s * s) * _W2 ** 2 * (_W4 ** 2 * (1.0 + s / _W3)) * (s * s + s * _W5 / Q5 + _W5 ** 2)
    for b1, b0 in _DENS:
        if (b1, b0) != (a1, a0):
            value /= s * s + b1 * s + b0
    return value


POLES, RESIDUES = _modes()
(_P0, _P1, _P2, _P3), (_R0, _R1, _R2, _R3) = POLES, RESIDUES
# 2 Re(r z) = 2 (Re r Re z - Im r Im z): the output coefficients of the eight real states.
_C = (2.0 * _R0.real, -2.0 * _R0.imag, 2.0 * _R1.real, -2.0 * _R1.imag,
      2.0 * _R2.real, -2.0 * _R2.imag, 2.0 * _R3.real, -2.0 * _R3.imag)

ZERO_FILTER = (0.0,) * 8


@jitable
def _mode_coefficients(p, h):
    """RK4 on ``z' = p z + u`` with stage inputs ``u1..u4``: ``z+ = R z + sum g_j u_j``."""
    q = h * p
    R = 1.0 + q * (1.0 + q * (0.5 + q * (1.0 / 6.0 + q / 24.0)))
    g1 = h / 6.0 * (1.0 + q * (1.0 + q * (0.5 + 0.25 * q)))
    g2 = h / 6.0 * (2.0 + q * (1.0 + 0.5 * q))
    g3 = h / 6.0 * (2.0 + q)
    return (R.real, R.imag, g1.real, g1.imag, g2.real, g2.imag, g3.real, g3.imag)


@jitable
def step_coefficients(h):
    """Coefficients of one RK4 step of size ``h`` for the four modes (:func:`rk4_step`)."""
    return (_mode_coefficients(_P0, h) + _mode_coefficients(_P1, h)
            + _mode_coefficients(_P2, h) + _mode_coefficients(_P3, h) + (h / 6.0,))


@jitable
def rk4_step(w, c, u1, u2, u3, u4):
    """One RK4 step of the filter states ``w`` with coefficients ``c`` of
    :func:`step_coefficients` and the seat acceleration ``u1..u4`` at the four stages."""
    g4 = c[32] * u4
    zr0 = c[0] * w[0] - c[1] * w[1] + c[2] * u1 + c[4] * u2 + c[6] * u3 + g4
    zi0 = c[0] * w[1] + c[1] * w[0] + c[3] * u1 + c[5] * u2 + c[7] * u3
    zr1 = c[8] * w[2] - c[9] * w[3] + c[10] * u1 + c[12] * u2 + c[14] * u3 + g4
    zi1 = c[8] * w[3] + c[9] * w[2] + c[11] * u1 + c[13] * u2 + c[15] * u3
    zr2 = c[16] * w[4] - c[17] * w[5] + c[18] * u1 + c[20] * u2 + c[22] * u3 + g4
    zi2 = c[16] * w[5] + c[17] * w[4] + c[19] * u1 + c[21] * u2 + c[23] * u3
    zr3 = c[24] * w[6] - c[25] * w[7] + c[26] * u1 + c[28] * u2 + c[30] * u3 + g4
    zi3 = c[24] * w[7] + c[25] * w[6] + c[27] * u1 + c[29] * u2 + c[31] * u3
    return (zr0, zi0, zr1, zi1, zr2, zi2, zr3, zi3)


def derivative(w, u: float) -> tuple:
    """Time derivative of the filter states ``w`` driven by the seat acceleration ``u``:
    ``z_i' = p_i z_i + u`` for the four modes (real and imaginary parts), the ODE that
    :func:`rk4_step` takes one exact RK4 step of. Model Exchange integrates it with the host's
    integrator."""
    return (_P0.real * w[0] - _P0.imag * w[1] + u, _P0.imag * w[0] + _P0.real * w[1],
            _P1.real * w[2] - _P1.imag * w[3] + u, _P1.imag * w[2] + _P1.real * w[3],
            _P2.real * w[4] - _P2.imag * w[5] + u, _P2.imag * w[4] + _P2.real * w[5],
            _P3.real * w[6] - _P3.imag * w[7] + u, _P3.imag * w[6] + _P3.real * w[7])


@jitable
def output(w):
    """Weighted acceleration ``a_w = sum 2 Re(r_i z_i)`` of filter state ``w``."""
    return (_C[0] * w[0] + _C[1] * w[1] + _C[2] * w[2] + _C[3] * w[3]
            + _C[4] * w[4] + _C[5] * w[5] + _C[6] * w[6] + _C[7] * w[7])


#: Running ISO 2631-1 measures ``c``: sum of a_w^2, count, integral of a_w^4, running mean
#: square (exponential, time constant TAU_MTVV), its maximum, max |a_w|.
EMPTY_MEASURES = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jitable
def record(c, a_w, h, decay):
    """Measures ``c`` updated with the sample ``a_w`` that ends a step of size ``h``.

    ``decay = exp(-h / TAU_MTVV)``: the exponential running mean square of ISO 2631-1
    eq. (5), exact for a piecewise-constant ``a_w^2``. ``h = 0`` records the initial sample.
    """
    sumsq, count, int4, ms, ms_max, peak = c
    a2 = a_w * a_w
    ms = decay * ms + (1.0 - decay) * a2
    if ms > ms_max:
        ms_max = ms
    e = a_w if a_w >= 0.0 else -a_w
    if e > peak:
        peak = e
    return sumsq + a2, count + 1.0, int4 + a2 * a2 * h, ms, ms_max, peak


@jitable
def measures(c):
    """``(a_w_rms, VDV, MTVV, crest)`` of the measures ``c`` (crest 0 while the r.m.s. is 0)."""
    sumsq, count, int4, _, ms_max, peak = c
    rms = math.sqrt(sumsq / count) if count > 0 else 0.0
    return rms, int4 ** 0.25, math.sqrt(ms_max), peak / rms if rms > 0 else 0.0
