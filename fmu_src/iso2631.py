"""ISO 2631-1 frequency weighting Wk (vertical seat acceleration) as a linear filter.

MODEL.md (ride) section 3 writes ``Wk = Hh Hl Ht Hs``: four second-order factors in
``s = j 2 pi f``, eight poles in four complex-conjugate pairs, no direct feedthrough (Hl
and Ht are strictly proper). :func:`wk` evaluates it as written.

The model integrates the filter with the same RK4 step as the mechanics, driven by the
seat acceleration of the four RK4 stages (the filter does not feed back, so this is RK4
on the joint system), in every mode where RK4 is stable and accurate (``|h p| <= 1``: at
steps up to 1.59 ms, the default 1 ms among them); a faster mode takes the exact step for
the input's parabola through the stages instead, so the filter is stable at any step the
FMU accepts (:func:`_mode_coefficients`). It does so in modal coordinates: with the partial fractions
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

import cmath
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


#: Largest ``|h p|`` of a mode that takes the classical RK4 step. RK4 on ``z' = p z`` is
#: stable for ``|h p|`` up to about 2.6 at these poles' angles (Hl's 100 Hz pair, 628 rad/s,
#: reached it at ``h`` = 4.1 ms); beyond 1 a mode takes the exact step instead. At the
#: default 1 ms step the largest ``|h p|`` is 0.63: every mode takes RK4's step.
RK4_LIMIT = 1.0


@jitable
def _mode_coefficients(p, h):
    """One step of ``z' = p z + u`` with stage inputs ``u1..u4``: ``z+ = R z + sum g_j u_j``.

    ``|h p| <= RK4_LIMIT``: the classical RK4 step (``u2, u3`` are the input at the two
    midpoint stages). Beyond it: the exact solution for the input that is the parabola
    through ``u1``, the midpoint value ``(u2 + u3) / 2`` and ``u4`` (``z+ = e^q z + h
    (phi1 - 3 phi2 + 4 phi3) u1 + ...`` with ``phi_k`` the exponential integrator's
    functions of ``q = h p``): stable at any ``h``, its error that of the input's parabola.
    """
    q = h * p
    if abs(q) <= RK4_LIMIT:
        R = 1.0 + q * (1.0 + q * (0.5 + q * (1.0 / 6.0 + q / 24.0)))
        g1 = h / 6.0 * (1.0 + q * (1.0 + q * (0.5 + 0.25 * q)))
        g2 = h / 6.0 * (2.0 + q * (1.0 + 0.5 * q))
        g3 = h / 6.0 * (2.0 + q)
        g4 = complex(h / 6.0, 0.0)
    else:
        R = cmath.exp(q)
        phi1 = (R - 1.0) / q
        phi2 = (R - 1.0 - q) / (q * q)
        phi3 = (R - 1.0 - q - 0.5 * q * q) / (q * q * q)
        # integral over the step of e^(p (h - s)) times the parabola's Lagrange basis
        g1 = h * (phi1 - 3.0 * phi2 + 4.0 * phi3)
        g2 = h * 2.0 * (phi2 - 2.0 * phi3)       # half the midpoint weight, per midpoint stage
        g3 = g2
        g4 = h * (4.0 * phi3 - phi2)
    return (R.real, R.imag, g1.real, g1.imag, g2.real, g2.imag, g3.real, g3.imag,
            g4.real, g4.imag)


@jitable
def step_coefficients(h):
    """Coefficients of one step of size ``h`` for the four modes (:func:`rk4_step`)."""
    return (_mode_coefficients(_P0, h) + _mode_coefficients(_P1, h)
            + _mode_coefficients(_P2, h) + _mode_coefficients(_P3, h))


@jitable
def rk4_step(w, c, u1, u2, u3, u4):
    """One step of the filter states ``w`` with coefficients ``c`` of
    :func:`step_coefficients` and the seat acceleration ``u1..u4`` at the four RK4 stages
    (the classical RK4 step of each mode where it is stable, see :func:`_mode_coefficients`)."""
    zr0 = c[0] * w[0] - c[1] * w[1] + c[2] * u1 + c[4] * u2 + c[6] * u3 + c[8] * u4
    zi0 = c[0] * w[1] + c[1] * w[0] + c[3] * u1 + c[5] * u2 + c[7] * u3 + c[9] * u4
    zr1 = c[10] * w[2] - c[11] * w[3] + c[12] * u1 + c[14] * u2 + c[16] * u3 + c[18] * u4
    zi1 = c[10] * w[3] + c[11] * w[2] + c[13] * u1 + c[15] * u2 + c[17] * u3 + c[19] * u4
    zr2 = c[20] * w[4] - c[21] * w[5] + c[22] * u1 + c[24] * u2 + c[26] * u3 + c[28] * u4
    zi2 = c[20] * w[5] + c[21] * w[4] + c[23] * u1 + c[25] * u2 + c[27] * u3 + c[29] * u4
    zr3 = c[30] * w[6] - c[31] * w[7] + c[32] * u1 + c[34] * u2 + c[36] * u3 + c[38] * u4
    zi3 = c[30] * w[7] + c[31] * w[6] + c[33] * u1 + c[35] * u2 + c[37] * u3 + c[39] * u4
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
