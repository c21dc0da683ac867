"""ISO 8608 random road profiles (MODEL.md (ride) section 1): a seeded sum of harmonics, tabulated.

The profile is ``z(x) = sum_i A_i cos(2 pi n_i x + phi_i)`` over the band
``[N1, N2] = [0.011, 2.83]`` cycles/m, cut into cells of width ``DN = 0.001`` cycles/m (the
band edges are whole multiples of it, so the band is exact). Harmonic ``i`` sits at its
cell's midpoint ``n_i``; its amplitude carries the cell's exact share of the variance,
``A_i = sqrt(2 * integral_cell Gd(n) dn)``, so ``sum A_i^2 / 2`` is MODEL.md (ride)'s ``sigma^2``
exactly (the midpoint rule ``Gd(n_i) DN`` would be 0.2 % low in the first cell); the phases
``phi_i`` are uniform in ``[0, 2 pi)`` from :class:`random.Random` (Mersenne Twister, the same
sequence for the same seed on every machine and Python >= 3.2; the transform below uses
the C library's ``exp``, so two different C libraries may differ in the last bit).

All ``n_i`` are odd multiples of ``1 / PERIOD`` with ``PERIOD = 2 / DN = 2000 m``: the
profile is periodic with that period, so the rear wheel, the wheelbase behind the front,
is on the profile from the first instant (no lead-in), and a run longer than
``PERIOD / V`` (100 s at 20 m/s) drives the same road again.

The height ``z`` and the slope ``dz/dx`` (stored times ``DX``) are tabulated at ``GRID`` points over one period
(spacing ``DX = 0.0305 m``, 11.6 points per shortest wavelength) by one inverse FFT of the
harmonics, written here in plain Python (no numpy inside the FMU); the road between the
points is the cubic Hermite interpolant of those exact values and slopes
(:func:`fmu_src.road.periodic_hermite`): relative error at most ``(2 pi N2 DX)^4 / 384``
= 2e-4 at the shortest wavelength, far less at the long wavelengths that carry the
variance. Generation takes about 0.3 s in pure Python.
"""
from __future__ import annotations

import array
import cmath
import math
import random

#: Reference spatial frequency and waviness of ISO 8608 (cycles/m, -).
N0 = 0.1
WAVINESS = 2.0
#: The standard's band (cycles/m): wavelengths 91 m to 0.35 m.
N1, N2 = 0.011, 2.83
#: Gd(n0) of classes A..H (road_class 1..8), the geometric mean of each class, m^3.
GD_N0 = (16e-6, 64e-6, 256e-6, 1024e-6, 4096e-6, 16384e-6, 65536e-6, 262144e-6)
#: Harmonic cell width (cycles/m) and the resulting profile period (m).
DN = 0.001
PERIOD = 2.0 / DN
#: Table points over one period (a power of two for the FFT) and their spacing (m).
GRID = 2 ** 16
DX = PERIOD / GRID
_CELL_LO, _CELL_HI = round(N1 / DN), round(N2 / DN)  # cells [k DN, (k+1) DN], k = 11..2829


def sigma2(road_class: int) -> float:
    """Profile variance over the band, ``Gd(n0) n0^2 (1/n1 - 1/n2)`` (w = 2), m^2."""
    return GD_N0[road_class - 1] * N0 ** 2 * (1.0 / N1 - 1.0 / N2)


def harmonics(road_class: int, seed: int) -> list[tuple[float, float, float]]:
    """``(n_i, A_i, phi_i)`` of the profile of ``road_class`` and ``seed``."""
    rng = random.Random(seed)
    g0 = GD_N0[road_class - 1] * N0 ** 2   # Gd(n) = g0 / n^2
    out = []
    for k in range(_CELL_LO, _CELL_HI):
        lo, hi = k * DN, (k + 1) * DN
        amplitude = math.sqrt(2.0 * g0 * (1.0 / lo - 1.0 / hi))   # exact integral of the cell
        out.append(((k + 0.5) * DN, amplitude, 2.0 * math.pi * rng.random()))
    return out


def table(road_class: int, seed: int) -> array.array:
    """The profile of ``road_class`` and ``seed`` as ``GRID`` cubics, one per cell
    ``[k DX, (k+1) DX]`` of one period: coefficients ``a, b, c, d`` (m) of
    ``z = a + tau (b + tau (c + tau d))``, ``tau`` in [0, 1]: the Hermite cubic through the
    exact heights and slopes at the cell's ends (power basis: 4 loads and 12 flops per
    lookup in :func:`fmu_src.road.periodic_hermite`)."""
    z, d = nodes(road_class, seed)
    out = array.array("d", bytes(32 * GRID))
    for k in range(GRID):
        j = k + 1 if k + 1 < GRID else 0
        dz = z[j] - z[k]
        out[4 * k] = z[k]
        out[4 * k + 1] = d[k]
        out[4 * k + 2] = 3.0 * dz - 2.0 * d[k] - d[j]
        out[4 * k + 3] = -2.0 * dz + d[k] + d[j]
    return out


def nodes(road_class: int, seed: int) -> tuple[list[float], list[float]]:
    """Heights (m) and slopes times ``DX`` (m) at ``x_k = k DX``, one period."""
    # Harmonic i has n_i = q / PERIOD with odd q = 2k + 1, so 2 pi n_i x_k = 2 pi q k / GRID:
    # the sums over i are one inverse DFT. Both real sums (height a_i = A e^{j phi}, slope
    # times DX b_i = j 2 pi n_i DX a_i) come from one complex transform: coefficient
    # (a + j b)/2 at q and (conj a + j conj b)/2 at GRID - q give
    # Re(sum a e^{..}) + j Re(sum b e^{..}).
    coeff = [0j] * GRID
    for n, amplitude, phi in harmonics(road_class, seed):
        q = round(n * PERIOD)
        a = amplitude * cmath.exp(1j * phi)
        b = 2j * math.pi * n * DX * a
        coeff[q] += 0.5 * (a + 1j * b)
        coeff[GRID - q] += 0.5 * (a.conjugate() + 1j * b.conjugate())
    sums = _inverse_dft(coeff)
    return [v.real for v in sums], [v.imag for v in sums]


def _inverse_dft(x: list[complex]) -> list[complex]:
    """``X_k = sum_q x_q exp(+2 pi j q k / N)`` (no 1/N), radix-2 in place; ``len(x)`` a power of 2."""
    n = len(x)
    x = list(x)
    j = 0
    for i in range(1, n):          # bit-reversal permutation
        bit = n >> 1
        while j & bit:
            j ^= bit
            bit >>= 1
        j |= bit
        if i < j:
            x[i], x[j] = x[j], x[i]
    size = 2
    while size <= n:
        half = size // 2
        twiddle = [cmath.exp(2j * math.pi * k / size) for k in range(half)]
        for start in range(0, n, size):
            for k in range(half):
                a = x[start + k]
                b = x[start + k + half] * twiddle[k]
                x[start + k] = a + b
                x[start + k + half] = a - b
        size *= 2
    return x
