"""Roads, ride comfort and road holding (MODEL.md (ride)), checked against computations
that share no code with the core: MODEL.md (ride)'s printed check values, the standards' formulas
written out here, a frequency-domain solution of the equations in matrix form (numpy),
and a different integrator (scipy) for the unilateral tire.

The FMU runs through ``fmpy.simulate_fmu`` (any variable type as a start value); the
ISO 8608 generator and the Wk filter are also driven directly where the FMU cannot feed
them (a sine as seat acceleration).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import fmpy
import numpy as np
import pytest

from fmu_src.slave import Refused
from scipy import integrate, signal

from fmu_src import cosim, iso2631, iso8608, model, road

# -- MODEL.md (ride), written out independently ------------------------------------------------------

N0, N1, N2 = 0.1, 0.011, 2.83
GD_N0 = {1: 16e-6, 3: 256e-6, 5: 4096e-6}          # classes A, C, E (m^3)
SIGMA_PRINTED = {1: 3.81e-3, 3: 15.23e-3, 5: 60.9e-3}  # MODEL.md (ride) 1
WK_PRINTED = {0.5: 0.418, 1: 0.482, 2: 0.531, 4: 0.967, 5: 1.039, 6.3: 1.054, 8: 1.036,
              10: 0.988, 16: 0.769, 31.5: 0.405, 80: 0.132}  # MODEL.md (ride) 3
#: One-third-octave centre frequencies from 0.5 to 80 Hz (ISO 266 preferred numbers).
THIRD_OCTAVES = (0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5,
                 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0)
STATIC_PRINTED = (5289.0, 3589.0)  # MODEL.md (ride) 4, N
TABLE1 = dict(m_wf=60.0, m_wr=50.0, m_v=700.0, m_p=95.0, I_v=1400.0, k_wf=190e3, k_wr=190e3,
              c_wf=10.0, c_wr=10.0, L_f=1.2, L_r=1.7, L_p=0.4)
UNOPT = dict(k_sf=35e3, k_sr=35e3, k_p=55e3, k_pn=5.5e6, c_sf=750.0, c_sr=750.0, c_p=750.0)
G = 9.81


def wk_analytic(f):
    """MODEL.md (ride) 3: Wk = Hh Hl Ht Hs at frequency ``f`` (Hz, scalar or array)."""
    s = 2j * np.pi * np.asarray(f, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * x for x in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    hh = 1 / (1 + np.sqrt(2) * w1 / s + (w1 / s) ** 2)
    hl = 1 / (1 + np.sqrt(2) * s / w2 + (s / w2) ** 2)
    ht = (1 + s / w3) / (1 + s / (0.63 * w4) + (s / w4) ** 2)
    hs = (1 + s / (0.91 * w5) + (s / w5) ** 2) / (1 + s / (0.91 * w6) + (s / w6) ** 2) * (w5 / w6) ** 2
    return hh * hl * ht * hs


def static_loads(P):
    L = P["L_f"] + P["L_r"]
    return (G * (P["m_wf"] + (P["m_v"] * P["L_r"] + P["m_p"] * (P["L_r"] + P["L_p"])) / L),
            G * (P["m_wr"] + (P["m_v"] * P["L_f"] + P["m_p"] * (P["L_f"] - P["L_p"])) / L))


def simulate(fmu_path, start, stop, outputs, interval=None, **kw):
    """Final values of ``outputs`` (or the whole result) of one fmpy run."""
    res = fmpy.simulate_fmu(str(fmu_path), start_values=start, stop_time=stop,
                            output_interval=interval or stop, output=list(outputs), **kw)
    return res


# -- ISO 8608 ----------------------------------------------------------------------------------

def test_sigma_formula_matches_printed_values():
    for cls, printed in SIGMA_PRINTED.items():
        sigma = math.sqrt(GD_N0[cls] * N0 ** 2 * (1 / N1 - 1 / N2))
        assert sigma == pytest.approx(printed, abs=0.006e-3 if cls < 5 else 0.06e-3)
        assert iso8608.sigma2(cls) == pytest.approx(sigma ** 2, rel=1e-12)


@pytest.mark.parametrize("road_class", [1, 3, 5])
def test_profile_variance_is_sigma2(road_class):
    """The tabulated heights over one period (the profile's exact mean square: the table's
    grid resolves every harmonic) have MODEL.md (ride)'s variance; their mean is zero."""
    tab = np.frombuffer(iso8608.table(road_class, seed=7), dtype=float)
    z = tab[0::4]  # each cell's constant term: the height at its start
    sigma2 = GD_N0[road_class] * N0 ** 2 * (1 / N1 - 1 / N2)
    assert abs(z.mean()) < 1e-12
    assert z.var() == pytest.approx(sigma2, rel=1e-9)


def test_profile_psd_follows_gd_over_the_band():
    """Welch PSD of a class-C profile, 4 seeds x one period (2000 m each, 65536 points),
    segments of 4096 points (125 m, resolution 0.008 cycles/m), averaged over octave bands
    from 1/16 to 2 cycles/m: within 5 % of the band average of Gd(n). The harmonic sum has
    the exact variance per cell, so what scatters is the Hann window's leakage on the n^-2
    slope and the interference of the 8 harmonics inside one Welch bin (measured: at most
    1.4 %, in the 1/4-1/2 band)."""
    fs = 1 / iso8608.DX
    psds = []
    for seed in range(4):
        z = np.frombuffer(iso8608.table(3, seed), dtype=float)[0::4]
        n, pxx = signal.welch(z, fs=fs, nperseg=4096)
        psds.append(pxx)
    pxx = np.mean(psds, axis=0)
    edges = [1 / 16 * 2 ** k for k in range(6)]
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        measured = pxx[sel].mean()
        expected = np.mean(256e-6 * (n[sel] / N0) ** -2.0)
        assert measured == pytest.approx(expected, rel=0.05), (lo, hi)


def test_same_seed_same_profile_other_seed_differs():
    a, b = iso8608.table(3, 11), iso8608.table(3, 11)
    assert a == b
    c = iso8608.table(3, 12)
    assert a != c
    # not a shifted or scaled copy: the heights differ by more than sigma somewhere
    diff = np.frombuffer(a)[0::4] - np.frombuffer(c)[0::4]
    assert np.max(np.abs(diff)) > math.sqrt(iso8608.sigma2(3))


def test_interpolated_road_equals_the_harmonic_sum():
    """Between table points the road is cubic Hermite: its height and rate at random
    positions equal the direct sum of the harmonics. The Hermite error of a wave k is
    (k dx)^4/384 of its amplitude in height and about (k dx)^3/24 of k times it in slope;
    bounds: 4x the r.m.s. of the top octave [n2/2, n2] at k = 2 pi n2 (measured: 1.8e-7 m
    and 1.7e-5, 4.7x and 27x below)."""
    h = np.array(iso8608.harmonics(3, 5))
    tab = iso8608.table(3, 5)
    rng = np.random.default_rng(1)
    x = rng.uniform(-50.0, 4500.0, 200)  # outside one period too: the profile is periodic
    arg = 2 * np.pi * h[:, 0][None] * x[:, None] + h[:, 2][None]
    z = (h[:, 1][None] * np.cos(arg)).sum(1)
    dz = (-2 * np.pi * h[:, 0][None] * h[:, 1][None] * np.sin(arg)).sum(1)
    got = np.array([road.periodic_hermite(tab, 1 / iso8608.DX, iso8608.GRID, xi) for xi in x])
    top = math.sqrt(GD_N0[3] * N0 ** 2 * (2 / N2 - 1 / N2))   # r.m.s. of [n2/2, n2]
    kdx = 2 * math.pi * N2 * iso8608.DX
    assert np.max(np.abs(got[:, 0] - z)) < 4 * top * kdx ** 4 / 384
    assert np.max(np.abs(got[:, 1] - dz)) < 4 * top * (2 * math.pi * N2) * kdx ** 3 / 24


# -- ISO 2631-1 Wk ------------------------------------------------------------------------------

def test_analytic_wk_matches_printed_table():
    for f, printed in WK_PRINTED.items():
        assert abs(wk_analytic(f)) == pytest.approx(printed, abs=6e-4), f
    assert iso2631.wk(6.3) == pytest.approx(complex(wk_analytic(6.3)), rel=1e-12)


def _filtered_sine(f, amplitude=1.0, h=1e-3, warmup=10.0, T=20.0):
    """Drive the core's filter step (as the model does: the input at the four RK4 stages)
    with a sine; return (samples after the warm-up, the measures over them)."""
    c = iso2631.step_coefficients(h)
    decay = math.exp(-h / iso2631.TAU_MTVV)
    w, meas = iso2631.ZERO_FILTER, iso2631.EMPTY_MEASURES
    om = 2 * math.pi * f
    n_warm, n = int(round(warmup / h)), int(round((warmup + T) / h))
    out = []
    for i in range(n):
        t = i * h
        u1, u2, u4 = (amplitude * math.sin(om * s) for s in (t, t + h / 2, t + h))
        w = iso2631.rk4_step(w, c, u1, u2, u2, u4)
        if i + 1 >= n_warm:
            a_w = iso2631.output(w)
            meas = iso2631.record(meas, a_w, 0.0 if i + 1 == n_warm else h, decay)
            out.append(a_w)
    return np.array(out), iso2631.measures(meas)


@pytest.mark.parametrize("f", THIRD_OCTAVES)
def test_filter_magnitude_within_half_a_percent(f):
    """Steady sine through the implemented filter at the default dt = 1 ms: the amplitude
    (least-squares fit over the last 20 s) is within 0.5 % of |Wk| (measured: 6e-4 relative
    at 80 Hz, below 3e-5 up to 31.5 Hz)."""
    y, _ = _filtered_sine(f, warmup=10.0, T=20.0)
    t = np.arange(len(y)) * 1e-3
    A = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    assert math.hypot(*coef) == pytest.approx(abs(wk_analytic(f)), rel=5e-3)


def test_sine_check_rms_vdv_mtvv_crest():
    """MODEL.md (ride) 3: 1 m/s^2 at 6.3 Hz gives a_w,rms = 1.054/sqrt(2) = 0.7453 and
    VDV = 1.054 (3T/8)^(1/4) over T (here 20 s = 126 periods, after a 10 s warm-up).
    MTVV: the exponential running mean square of a sine ripples at 2f with relative
    amplitude 1/sqrt(1 + (4 pi f tau)^2), so MTVV = rms sqrt(1 + that); crest = sqrt 2."""
    T = 20.0
    _, (rms, vdv, mtvv, crest) = _filtered_sine(6.3, T=T)
    gain = abs(wk_analytic(6.3))
    assert rms == pytest.approx(0.7453, abs=5e-4)
    assert rms == pytest.approx(gain / math.sqrt(2), rel=1e-4)
    assert vdv == pytest.approx(1.054 * (3 * T / 8) ** 0.25, rel=1e-3)
    assert vdv == pytest.approx(gain * (3 * T / 8) ** 0.25, rel=1e-4)
    ripple = 1 / math.sqrt(1 + (4 * math.pi * 6.3 * iso2631.TAU_MTVV) ** 2)
    assert mtvv == pytest.approx(rms * math.sqrt(1 + ripple), rel=2e-3)
    assert crest == pytest.approx(math.sqrt(2), rel=1e-3)



def _sine_amplitude(f, h, warmup=10.0, T=20.0):
    """The steady amplitude (least-squares fit) of a 1 m/s^2 sine at ``f`` through the
    filter stepped at ``h``, the input at the four RK4 stages as the model gives it."""
    c = iso2631.step_coefficients(h)
    w, om = iso2631.ZERO_FILTER, 2 * math.pi * f
    n_warm, n = int(round(warmup / h)), int(round((warmup + T) / h))
    t, y = [], []
    for i in range(n):
        u1, u2, u4 = (math.sin(om * s) for s in (i * h, i * h + h / 2, i * h + h))
        w = iso2631.rk4_step(w, c, u1, u2, u2, u4)
        if i + 1 >= n_warm:
            t.append((i + 1) * h)
            y.append(iso2631.output(w))
    t = np.array(t)
    A = np.column_stack([np.sin(om * t), np.cos(om * t)])
    coef, *_ = np.linalg.lstsq(A, np.array(y), rcond=None)
    return math.hypot(*coef)


@pytest.mark.parametrize("h", [5e-3, 1e-2, 2e-2, 0.05, 0.1])
def test_filter_is_stable_and_accurate_at_every_declared_step(h):
    """dt is declared up to 0.1 s; RK4 on the filter's 100 Hz pole pair diverged above 4.1 ms.
    Each sine with at least 20 samples per period comes out within 0.5 % of |Wk| at every
    step (measured: at most 9e-4 relative, 8 Hz at 10 ms)."""
    for f in THIRD_OCTAVES:
        if f * h <= 1 / 20:
            assert _sine_amplitude(f, h) == pytest.approx(abs(wk_analytic(f)), rel=5e-3), f


@pytest.mark.parametrize("h", [1e-2, 0.1])
def test_fast_modes_take_the_exact_step_for_the_inputs_parabola(h):
    """A mode with |h p| > 1 (the 100 Hz pair from 1.6 ms, more at 0.1 s) steps as the exact
    solution of z' = p z + u for u the parabola through the stage inputs (u1, the midpoint
    stages' mean, u4): here scipy integrates the filter ODE (iso2631.derivative) with that u."""
    c = iso2631.step_coefficients(h)
    rng = np.random.default_rng(5)
    fast = [i for i, p in enumerate(iso2631.POLES) if abs(h * p) > 1.0]
    assert fast
    for _ in range(3):
        w = tuple(rng.uniform(-1, 1, 8))
        u1, u2, u3, u4 = rng.uniform(-5, 5, 4)
        um = (u2 + u3) / 2
        u = lambda t: (u1 * (1 - t / h) * (1 - 2 * t / h) + um * 4 * t / h * (1 - t / h)
                       + u4 * t / h * (2 * t / h - 1))
        sol = integrate.solve_ivp(lambda t, z: iso2631.derivative(z, u(t)), (0.0, h), w,
                                  method="DOP853", rtol=1e-12, atol=1e-14)
        got = iso2631.rk4_step(w, c, u1, u2, u3, u4)
        for i in fast:
            for j in (2 * i, 2 * i + 1):
                assert got[j] == pytest.approx(sol.y[j, -1], rel=1e-9, abs=1e-12)


def test_fmu_ride_measures_at_a_10_ms_step(fmu_path):
    """The default ride measures at dt = 10 ms (they diverged above about 4 ms): the FMU
    runs, and the weighted seat r.m.s. on the bump is that of the 1 ms step within 1 %
    (measured 0.14 %); the paper's peaks are RK4's of the mechanics at that step."""
    names = ["a_p_w_rms", "a_p_vdv", "a_p_absmax"]
    fine = simulate(fmu_path, {}, 3.0, names)
    coarse = simulate(fmu_path, {"dt": 0.01}, 3.0, names)
    for n in names:
        assert float(coarse[n][-1]) == pytest.approx(float(fine[n][-1]), rel=1e-2), n

# -- random road end to end: frequency domain --------------------------------------------------

def _frequency_domain(V, design, road_class=3, n_f=200_001):
    """Stationary r.m.s. of a_p, a_w, F_tf, F_tr under an ISO 8608 road (MODEL.md (ride) 5), from
    the linear equations (k_pn = 0) in matrix form: q = (x_p, x_wf, x_wr, x_v, theta)."""
    P = {**TABLE1, **design}
    M = np.diag([P["m_p"], P["m_wf"], P["m_wr"], P["m_v"], P["I_v"]])

    def assemble(seat, front, rear, tire_f, tire_r):
        A = np.zeros((5, 5))
        for coef, g in ((seat, (-1, 0, 0, 1, -P["L_p"])), (front, (0, 1, 0, -1, P["L_f"])),
                        (rear, (0, 0, 1, -1, -P["L_r"]))):
            g = np.array(g, float)
            A += coef * np.outer(g, g)
        A[1, 1] += tire_f
        A[2, 2] += tire_r
        return A
    K = assemble(P["k_p"], P["k_sf"], P["k_sr"], P["k_wf"], P["k_wr"])
    C = assemble(P["c_p"], P["c_sf"], P["c_sr"], P["c_wf"], P["c_wr"])
    f = np.linspace(V * N1, V * N2, n_f)
    om = 2 * np.pi * f
    delay = np.exp(-1j * om * (P["L_f"] + P["L_r"]) / V)
    Z = K[None] - om[:, None, None] ** 2 * M[None] + 1j * om[:, None, None] * C[None]
    tire_f, tire_r = P["k_wf"] + 1j * om * P["c_wf"], P["k_wr"] + 1j * om * P["c_wr"]
    F = np.zeros((len(f), 5), complex)
    F[:, 1], F[:, 2] = tire_f, tire_r * delay
    X = np.linalg.solve(Z, F[..., None])[..., 0]
    a_p = -om ** 2 * X[:, 0]
    Gu = GD_N0[road_class] * (f / V / N0) ** -2.0 / V
    rms = lambda H: math.sqrt(np.trapezoid(np.abs(H) ** 2 * Gu, f))  # noqa: E731
    F_sf, F_sr = static_loads(P)
    return {"a_p_rms": rms(a_p), "a_p_w_rms": rms(a_p * wk_analytic(f)),
            "DLC_f": rms(tire_f * (1 - X[:, 1])) / F_sf,
            "DLC_r": rms(tire_r * (delay - X[:, 2])) / F_sr}


def test_static_loads_match_printed():
    F_sf, F_sr = static_loads(TABLE1)
    assert (round(F_sf), round(F_sr)) == STATIC_PRINTED
    assert model.static_loads(model.parameter_tuple({})) == pytest.approx((F_sf, F_sr), rel=1e-12)


def test_random_road_matches_frequency_domain(fmu_path):
    """Class C at 20 m/s, k_pn = 0, one doStep over T. The ISO 8608 road is a sum of
    harmonics with the exact variance per cell and frequencies that are multiples of
    1/T_p (T_p = 2000 m / V = 100 s), so over whole periods the stationary mean square is
    the frequency-domain sum exactly (no 1/sqrt(T) scatter as for a Gaussian road); what
    remains is the start from rest, whose missing transient energy falls like 1/T. Measured:
    -0.46 % (a_p_rms) at T = 100 s, -0.15 % at 300 s. Tolerance 0.5 % at T = 300 s, and the
    error must shrink at least 2x from 100 s to 300 s (it is the transient, not a bias)."""
    design = {**UNOPT, "k_pn": 0.0}
    expected = _frequency_domain(20.0, design)
    errors = {}
    for T in (100.0, 300.0):
        res = simulate(fmu_path, {"road": 2, "road_class": 3, "road_seed": 1, "V": 20.0,
                                  **design}, T, expected)
        errors[T] = {k: float(res[k][-1]) / v - 1 for k, v in expected.items()}
    for k in expected:
        assert abs(errors[300.0][k]) < 5e-3, (k, errors)
        assert abs(errors[300.0][k]) < abs(errors[100.0][k]) / 2, (k, errors)


# -- external road fed the same profile ---------------------------------------------------------

def test_external_road_fed_the_profile_agrees_with_internal_road(fmu_path):
    """road = 0 fed, every 0.5 ms, a class-D profile at 15 m/s computed here as the direct
    sum of its harmonics (not the FMU's table), against road = 2, both at dt = 0.5 ms.
    Between communication points the external mode holds each input as a line, an error
    of u'' h^2 / 2 in the height, which the stiff tire passes straight into the tire force
    (road content up to V n2 = 42 Hz). Measured: at most 2e-5 on the acceleration measures
    and 1.2e-3 on the tire ones at h = 0.5 ms (4x that at 1 ms: second order, as the hold
    predicts). Contract: 0.5 %, and the minimum total tire force within 0.5 % of the static
    load (measured 0.16 %)."""
    V, x0, T, h = 15.0, 123.0, 10.0, 5e-4
    harm = np.array(iso8608.harmonics(4, 3))
    t = np.arange(int(round(T / h)) + 1) * h
    wheelbase = TABLE1["L_f"] + TABLE1["L_r"]

    def z(x):
        arg = 2 * np.pi * harm[:, 0][None] * x[:, None] + harm[:, 2][None]
        return ((harm[:, 1][None] * np.cos(arg)).sum(1),
                V * (-2 * np.pi * harm[:, 0][None] * harm[:, 1][None] * np.sin(arg)).sum(1))
    u_f, du_f = z(x0 + V * t)
    u_r, du_r = z(x0 + V * t - wheelbase)
    names = ("u_f", "du_f", "u_r", "du_r")
    signals = np.array(list(zip(t, u_f, du_f, u_r, du_r)),
                       dtype=[("time", float)] + [(n, float) for n in names])
    measures = ["a_p_rms", "a_p_w_rms", "a_p_vdv", "a_p_mtvv", "a_p_absmax", "a_v_absmax",
                "DLC_f", "DLC_r", "tire_defl_f_absmax", "tire_defl_r_absmax"]
    minima = ["F_tire_f_min", "F_tire_r_min"]
    ext = simulate(fmu_path, {"road": 0, "dt": h}, T, measures + minima, interval=h,
                   input=signals)
    internal = simulate(fmu_path, {"road": 2, "road_class": 4, "road_seed": 3, "V": V,
                                   "road_x0": x0, "dt": h}, T, measures + minima)
    for k in measures:
        assert float(ext[k][-1]) == pytest.approx(float(internal[k][-1]), rel=5e-3), k
    for k, load in zip(minima, static_loads(TABLE1)):
        assert abs(float(ext[k][-1]) - float(internal[k][-1])) < 5e-3 * load, k


# -- unilateral tire ----------------------------------------------------------------------------

def _drop_file(tmp_path: Path) -> Path:
    """A flat road that drops 8 cm over 0.5 m at x = 20 m: the wheels leave the ground."""
    x = np.concatenate([np.arange(0.0, 20.01, 0.25), [20.5], np.arange(21.0, 80.0, 0.25)])
    z = np.where(x <= 20.0, 0.0, -0.08)
    path = tmp_path / "drop.csv"
    path.write_text("distance,height\n" + "".join(f"{a:.6f},{b:.6f}\n" for a, b in zip(x, z)))
    return path


def _scipy_unilateral(P, V, x0, T):
    """The same equations written here, unilateral tire, road dropping 0.08 m linearly over
    x in [20, 20.5], integrated by scipy's DOP853 (rtol 1e-10, max step 0.1 ms). Returns the
    time grid and the raw front/rear total tire force (static + spring-damper)."""
    F_sf, F_sr = static_loads(P)
    wb = P["L_f"] + P["L_r"]

    def u(x):
        if x <= 20.0:
            return 0.0, 0.0
        if x >= 20.5:
            return -0.08, 0.0
        return -0.08 * (x - 20.0) / 0.5, -0.08 / 0.5 * V

    def rhs(t, s):
        x_p, x_wf, x_wr, x_v, th, v_p, v_wf, v_wr, v_v, v_th = s
        (uf, duf), (ur, dur) = u(x0 + V * t), u(x0 + V * t - wb)
        d, dd = x_v - x_p - P["L_p"] * th, v_v - v_p - P["L_p"] * v_th
        Fp = P["k_p"] * d + P["k_pn"] * d ** 3 + P["c_p"] * dd
        Ff = P["k_sf"] * (x_wf - x_v + P["L_f"] * th) + P["c_sf"] * (v_wf - v_v + P["L_f"] * v_th)
        Fr = P["k_sr"] * (x_wr - x_v - P["L_r"] * th) + P["c_sr"] * (v_wr - v_v - P["L_r"] * v_th)
        Ftf = max(P["k_wf"] * (uf - x_wf) + P["c_wf"] * (duf - v_wf), -F_sf)
        Ftr = max(P["k_wr"] * (ur - x_wr) + P["c_wr"] * (dur - v_wr), -F_sr)
        return [v_p, v_wf, v_wr, v_v, v_th, Fp / P["m_p"], (Ftf - Ff) / P["m_wf"],
                (Ftr - Fr) / P["m_wr"], (-Fp + Ff + Fr) / P["m_v"],
                (-Ff * P["L_f"] + Fp * P["L_p"] + Fr * P["L_r"]) / P["I_v"]]
    t = np.arange(0.0, T + 1e-12, 1e-4)
    sol = integrate.solve_ivp(rhs, (0.0, T), [0.0] * 10, method="DOP853", t_eval=t,
                              rtol=1e-10, atol=1e-12, max_step=1e-4)
    s = sol.y
    raw = []
    for i, ti in enumerate(t):
        (uf, duf), (ur, dur) = u(x0 + V * ti), u(x0 + V * ti - wb)
        raw.append((F_sf + P["k_wf"] * (uf - s[1, i]) + P["c_wf"] * (duf - s[6, i]),
                    F_sr + P["k_wr"] * (ur - s[2, i]) + P["c_wr"] * (dur - s[7, i])))
    return t, np.array(raw)


def test_unilateral_tire_leaves_the_ground_for_the_expected_time(fmu_path, tmp_path):
    """Over an 8 cm drop at 10 m/s both wheels leave the ground. The lift-off time (summed
    over 1 ms samples) agrees with scipy's solution of the same equations to 3 ms per axle
    (each contact change is seen to within a sample, and the drop gives a few episodes);
    the total tire force never goes below zero; with the bilateral tire the force pulls."""
    path = _drop_file(tmp_path)
    V, x0, T = 10.0, 5.0, 3.0
    start = {"road": 3, "road_file": str(path), "road_x0": x0, "V": V, "tire_contact": 1}
    names = ["lift_off_time_f", "lift_off_time_r", "F_tire_f_min", "F_tire_r_min", "F_tire_f",
             "F_tire_r"]
    res = simulate(fmu_path, start, T, names, interval=1e-3)
    P = {**TABLE1, **UNOPT}
    t, raw = _scipy_unilateral(P, V, x0, T)
    expected = [(raw[:, k] < 0).sum() * 1e-4 for k in (0, 1)]
    assert expected[0] > 0.01 and expected[1] > 0.01  # the road does lift both wheels
    assert float(res["lift_off_time_f"][-1]) == pytest.approx(expected[0], abs=3e-3)
    assert float(res["lift_off_time_r"][-1]) == pytest.approx(expected[1], abs=3e-3)
    F_sf, F_sr = static_loads(P)
    assert float(res["F_tire_f_min"][-1]) >= 0.0 and float(res["F_tire_r_min"][-1]) >= 0.0
    assert np.min(F_sf + res["F_tire_f"]) >= -1e-9 and np.min(F_sr + res["F_tire_r"]) >= -1e-9
    bilateral = simulate(fmu_path, {**start, "tire_contact": 0}, T, names)
    assert float(bilateral["F_tire_f_min"][-1]) < 0.0   # the paper's tire pulls (total < 0)
    assert float(bilateral["lift_off_time_f"][-1]) > 0.0


def test_ride_measures_switched_off_leave_the_paper_peaks_and_read_zero(fmu_path, fmu3_path):
    """ride_measures = 0 skips the ISO 2631-1 and road-holding measures: the paper's peaks
    and a_p_rms are bit-identical to the default run (and MODEL.md's), the skipped measures
    read 0 ("not computed": no NaN, which a host such as OMSimulator refuses); on a class-C
    road too, in both FMUs."""
    skipped = [n for n in model.METRIC_NAMES if n not in model.METRIC_NAMES[:8]]
    for path in (fmu_path, fmu3_path):
        for start in ({}, {"road": 2, "road_class": 3, "V": 20.0}):
            on = simulate(path, start, 3.0, list(model.METRIC_NAMES))
            off = simulate(path, {**start, "ride_measures": 0}, 3.0, list(model.METRIC_NAMES))
            for n in model.METRIC_NAMES[:8]:
                assert float(off[n][-1]) == float(on[n][-1]), n
            assert skipped == list(model.RIDE_MEASURE_NAMES)
            assert all(float(off[n][-1]) == 0.0 for n in skipped)
            assert all(math.isfinite(float(on[n][-1])) for n in skipped)
    assert float(off["a_p_max"][-1]) != 0.0
    default = simulate(fmu_path, {"ride_measures": 0}, 3.0, ["a_p_max"])
    assert float(default["a_p_max"][-1]) == pytest.approx(6.3968, rel=5e-4)


def test_unilateral_equals_bilateral_when_no_wheel_lifts(fmu_path):
    """On the paper's bump the total tire force stays positive (MODEL.md (ride): 18.9 mm static
    deflection at the rear, the bump deflects it less), so the unilateral tire changes
    nothing, and the default reproduces MODEL.md."""
    names = list(model.METRIC_NAMES)
    a = simulate(fmu_path, {}, 3.0, names)
    b = simulate(fmu_path, {"tire_contact": 1}, 3.0, names)
    assert [float(a[n][-1]) for n in names] == [float(b[n][-1]) for n in names]
    assert float(a["a_p_max"][-1]) == pytest.approx(6.3968, rel=5e-4)
    assert float(a["lift_off_time_r"][-1]) == 0.0 and float(a["F_tire_r_min"][-1]) > 0.0


# -- road files ---------------------------------------------------------------------------------

BAD_FILES = [  # (content, text the error must contain)
    ("distance,z\n0,0\n1,0\n", "line 1: no column 'height'"),
    ("distance,height\n0,0\n1,abc\n", "line 3"),
    ("distance,height\n0,0\n2,0\n1,0\n", "line 4: distance 1 m does not increase"),
    ("distance,height\n0,0\n", "at least two samples"),
]


@pytest.mark.parametrize("content,text", BAD_FILES)
def test_bad_road_file_names_file_line_and_problem(tmp_path, content, text):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(road.RoadFileError) as info:
        road.read_road_file(str(path))
    assert str(path) in str(info.value) and text in str(info.value)


def _out(slave, name: str) -> float:
    """An output as a host reads it (recomputed first if an input or state changed)."""
    from fmu_src import variables
    return slave.get_float64([variables.VARIABLES.index(variables.BY_NAME[name])])[0]


def _ok(result) -> bool:
    """Whether the FMI 3.0 slave's do_step result says fmi3OK."""
    return result.status == 0


def _slave(**values):
    """The FMI 3.0 slave class itself (no binary), with ``values`` set as a host would."""
    from fmu_src import variables
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat
    slave = HalfCarSeat(instance_name="unit")
    for name, value in values.items():
        slave._set_checked(variables.BY_NAME[name], value)
    slave.enter_initialization_mode()  # the entry guard keeps FMI's state machine
    return slave


def test_road_file_too_short_or_wheel_before_start(tmp_path):
    path = _drop_file(tmp_path)  # 0 .. 79.75 m
    slave = _slave(road=3, road_file=str(path), road_x0=1.0)
    with pytest.raises(ValueError, match=r"road_x0 = 1 m puts the rear wheel at -1.9 m.*at least 2.9"):
        slave.exit_initialization_mode()
    slave = _slave(road=3, road_file=str(path), road_x0=5.0, V=20.0)
    slave.exit_initialization_mode()
    assert _ok(slave.do_step(0.0, 3.0))            # 5 + 60 m: on the file
    assert not _ok(slave.do_step(3.0, 1.0))        # 85 m: past its end
    missing = _slave(road=3, road_file=str(tmp_path / "none.csv"))
    with pytest.raises(ValueError, match="cannot be read"):
        missing.exit_initialization_mode()
    with pytest.raises(ValueError, match="road_file is empty: road = 3 needs a CSV file"):
        _slave(road=3).exit_initialization_mode()


def test_file_road_equals_iso_road_tabulated_finely(tmp_path):
    """A road file holding the ISO 8608 profile every 5 mm (linear between samples) drives
    the same response as road = 2 (cubic Hermite) up to the linear interpolation error
    (relative (2 pi n dx)^2/8 at wave number n: 1e-4 at the shortest wavelength, which the
    tire forces see most; measured 3e-5 on DLC, 3e-6 on the accelerations)."""
    V, x0, T = 20.0, 10.0, 4.0
    x = np.arange(0.0, x0 + V * T + 1.0, 0.005)
    tab = iso8608.table(3, 2)
    zs = [road.periodic_hermite(tab, 1 / iso8608.DX, iso8608.GRID, xi)[0] for xi in x]
    path = tmp_path / "iso.csv"
    path.write_text("distance,height\n" + "".join(f"{a:.17g},{b:.17g}\n" for a, b in zip(x, zs)))
    runs = []
    for values in ({"road": 3, "road_file": str(path)}, {"road": 2, "road_seed": 2}):
        s = _slave(road_x0=x0, V=V, **values)
        s.exit_initialization_mode()
        assert _ok(s.do_step(0.0, T))
        runs.append({n: _out(s, n) for n in ("a_p_rms", "a_p_w_rms", "DLC_f", "DLC_r")})
    for k in runs[0]:
        assert runs[0][k] == pytest.approx(runs[1][k], rel=5e-4), k


def test_iso_road_generated_once_and_reused_across_reset():
    """The table is memoized per process by (class, seed): a second instance (what fmi2Reset
    makes) does not generate it again; another seed does."""
    cosim._iso8608_table.cache_clear()
    for seed in (4, 4, 4, 9):
        s = _slave(road=2, road_seed=seed)
        s.exit_initialization_mode()
        s.do_step(0.0, 0.1)
    info = cosim._iso8608_table.cache_info()
    assert info.misses == 2 and info.hits >= 2


def _iso_road(slave, t: float) -> tuple:
    """The road ``(u_f, du_f, u_r, du_r)`` of an ISO 8608 road at ``t`` for the slave's
    parameters: the profile's table (iso8608.table) read under each wheel (the front at
    ``road_x0 + V t``, the rear a wheelbase behind) by road.periodic_hermite."""
    tab = iso8608.table(int(slave.road_class), int(slave.road_seed))
    x = slave.road_x0 + slave.V * t
    z_f, s_f = road.periodic_hermite(tab, 1.0 / iso8608.DX, iso8608.GRID, x)
    z_r, s_r = road.periodic_hermite(tab, 1.0 / iso8608.DX, iso8608.GRID,
                                     x - (slave.L_f + slave.L_r))
    return z_f, slave.V * s_f, z_r, slave.V * s_r


def test_rest_start_on_a_profile_road():
    """Profile roads start at rest on the road (every spring unloaded): no start transient
    in the tire forces, and the heights under both wheels are those of the profile."""
    s = _slave(road=2, road_class=5, road_x0=37.0)
    s.exit_initialization_mode()
    u = _iso_road(s, 0.0)
    assert s.x_wf == u[0] and s.x_wr == u[2] and u[0] != 0.0
    assert s.tire_defl_f == 0.0 and abs(s.susp_defl_f) < 1e-15 and abs(s.seat_defl) < 1e-15


def test_new_integer_parameters_refused_with_range():
    for name, value, text in (("road_class", 9, "[1, 8]"), ("tire_contact", 2, "[0, 1]"),
                              ("road", 4, "3 (measured road file)")):
        with pytest.raises(Refused, match=re.escape(text)):
            _slave(**{name: value})



def test_cli_simulate_takes_any_parameter_and_prints_the_new_measures(fmu_path, tmp_path):
    """``python -m optimizer simulate`` sets Integer and String parameters and the run length
    and prints every output: the same numbers as the FMU run directly."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    path = _drop_file(tmp_path)
    args = ["road=3", f"road_file={path}", "road_x0=5", "V=10", "tire_contact=1", "stop_time=3"]
    p = subprocess.run([sys.executable, "-m", "optimizer", "simulate", "--fmu", str(fmu_path),
                        *args], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    printed = dict(line.split()[:2] for line in p.stdout.splitlines())  # name, value (unit)
    direct = simulate(fmu_path, {"road": 3, "road_file": str(path), "road_x0": 5.0, "V": 10.0,
                                 "tire_contact": 1}, 3.0, ["lift_off_time_r", "a_p_vdv", "DLC_f"])
    for name in ("lift_off_time_r", "a_p_vdv", "DLC_f"):
        assert float(printed[name]) == pytest.approx(float(direct[name][-1]), rel=1e-5), name
    assert printed["road_file"].strip() == str(path)
    p = subprocess.run([sys.executable, "-m", "optimizer", "simulate", "--fmu", str(fmu_path),
                        "road=3", f"road_file={tmp_path / 'missing.csv'}"],
                       capture_output=True, text=True, env=env)
    # A missing data file is refused before anything runs, in one line.
    assert (p.returncode, p.stdout) == (2, "")
    assert p.stderr == (f"error: fmu.parameters.road_file = '{tmp_path / 'missing.csv'}': "
                        f"cannot be read (No such file or directory)\n")


def test_model_exchange_on_the_random_road():
    """FMI 3.0 Model Exchange on road = 2: the derivatives are the model's at the road the
    profile gives at the host's time (the table is looked up, not integrated); the ride
    measures come from the ride states over the elapsed time; the maxima are those of the
    accepted points (here only the initial sample: set_time and set_continuous_states alone
    accept nothing), and an accepted point (fmi3CompletedIntegratorStep) enters them."""
    s = _slave(road=2, road_class=4, road_x0=50.0, V=15.0)
    s.exit_initialization_mode()
    p = model.parameter_tuple({"V": 15.0})
    u0 = _iso_road(s, 0.0)  # the initial sample, at rest
    y0 = model.rest_state(p, u0[0], u0[2])
    a0 = model.accelerations(y0, p, *u0)
    for t in (0.3, 1.7):
        s.set_time(t)
        y = tuple(0.001 * (i + 1) for i in range(10))
        z = tuple(0.01 * (i + 1) for i in range(len(model.RIDE_STATE_NAMES)))
        s.set_continuous_states(list(y + z))
        u = _iso_road(s, t)
        k = model.derivative(y, p, u)
        assert s.get_continuous_state_derivatives()[:10] == list(k)
        assert _out(s, "a_p_w_rms") == math.sqrt(z[8] / t)   # integral of a_w^2 over t
        assert _out(s, "a_p_vdv") == z[9] ** 0.25
        assert _out(s, "a_p_absmax") == abs(a0[0]) and _out(s, "a_p_mtvv") == 0.0  # t = 0 only
    from fmu_src.HalfCarSeat_fmi3 import ACCEPTED_POINT_VR
    s.set_float64([ACCEPTED_POINT_VR], [0.0])  # fmi3CompletedIntegratorStep, as the binary says it
    a = model.accelerations(y, p, *u)
    assert _out(s, "a_p_absmax") == max(abs(a0[0]), abs(a[0]))
    assert _out(s, "a_v_absmax") == max(abs(a0[3]), abs(a[3]))
    assert _out(s, "a_p_mtvv") == math.sqrt(z[10])     # the running mean square's maximum
    F_sf, _ = model.static_loads(p)
    F = [model.tire_forces(yy, p, uu)[0] + F_sf for yy, uu in ((y0, u0), (y, u))]
    assert _out(s, "F_tire_f_min") == min(F)


def test_filter_step_is_rk4_of_the_filter_ode():
    """The co-simulation filter step (iso2631.rk4_step, closed-form coefficients) is one
    classical RK4 step of the ODE Model Exchange integrates (iso2631.derivative), written
    out here, to rounding."""
    h = 1e-3
    c = iso2631.step_coefficients(h)
    rng = np.random.default_rng(3)
    for _ in range(5):
        w = tuple(rng.uniform(-1, 1, 8))
        u1, u2, u4 = rng.uniform(-5, 5, 3)   # the seat acceleration at t, t + h/2, t + h
        d = iso2631.derivative
        k1 = np.array(d(w, u1))
        k2 = np.array(d(tuple(np.array(w) + h / 2 * k1), u2))
        k3 = np.array(d(tuple(np.array(w) + h / 2 * k2), u2))
        k4 = np.array(d(tuple(np.array(w) + h * k3), u4))
        expect = np.array(w) + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = np.array(iso2631.rk4_step(w, c, u1, u2, u2, u4))
        assert np.max(np.abs(got - expect)) <= 1e-14 * max(1.0, np.max(np.abs(expect)))


def test_model_exchange_ride_measures_agree_with_co_simulation(fmu3_path):
    """The FMI 3.0 FMU as Model Exchange (fmpy, CVode rtol 1e-8) over 20 s of a class-C road
    at 20 m/s: its ride measures (from the ride states, r.m.s. over time) agree with the same
    FMU's co-simulation ones (r.m.s. over the 1 ms samples). The two definitions differ by
    O(dt / T) (the sample at t = 0, the rectangle rule), and the integrators by RK4's error:
    measured 8e-7 (VDV) to 2.1e-5 relative here. Tolerance 1e-3. The maxima in ME are over
    the points fmpy accepted (its 10 ms output points): max |a_p| over the recorded rows."""
    start = {"road": 2, "road_class": 3, "road_seed": 1, "V": 20.0}
    names = ["a_p_w_rms", "a_p_vdv", "a_p_rms", "DLC_f", "DLC_r", "a_p_w", "a_p_absmax", "a_p"]
    T = 20.0
    cs = simulate(fmu3_path, start, T, names)
    me = fmpy.simulate_fmu(str(fmu3_path), fmi_type="ModelExchange", start_values=start,
                           stop_time=T, output_interval=1e-2, relative_tolerance=1e-8,
                           output=names)
    for k in ("a_p_w_rms", "a_p_vdv", "a_p_rms", "DLC_f", "DLC_r"):
        assert float(me[k][-1]) == pytest.approx(float(cs[k][-1]), rel=1e-3), k
    assert float(me["a_p_w"][-1]) == pytest.approx(float(cs["a_p_w"][-1]), abs=1e-3)
    assert float(me["a_p_absmax"][-1]) == float(np.abs(me["a_p"]).max())
    assert float(me["a_p_absmax"][-1]) == pytest.approx(float(cs["a_p_absmax"][-1]), rel=0.05)


@pytest.mark.parametrize("start", [0.2, 1.0])
def test_model_exchange_starting_after_zero_agrees_with_co_simulation(fmu3_path, start):
    """A Model Exchange run that starts at t > 0 (the binary hands fmi3EnterInitializationMode's
    startTime to the slave, which pythonfmu3 drops): no time event in its past (CVode failed
    with mxstep when the FMU announced the bump's kink at 0.13 s for a run from 0.2 s), and
    the ride integrals run from the start. On the paper's bump from 0.2 s (part of it past)
    the seat's peak agrees with co-simulation within ME's 1.7e-4 on the bump; from 1.0 s the
    bump is behind both wheels and nothing moves."""
    T = 3.0
    me = fmpy.simulate_fmu(str(fmu3_path), fmi_type="ModelExchange", start_time=start,
                           stop_time=start + T, output_interval=1e-3, relative_tolerance=1e-8,
                           output=["a_p", "a_p_rms", "time"])
    cs = fmpy.simulate_fmu(str(fmu3_path), fmi_type="CoSimulation", start_time=start,
                           stop_time=start + T, output_interval=1e-3, output=["a_p", "a_p_rms"])
    assert float(me["time"][0]) == start and float(me["time"][-1]) == pytest.approx(start + T)
    peak_me, peak_cs = float(np.max(np.abs(me["a_p"]))), float(np.max(np.abs(cs["a_p"])))
    if start < 0.5:
        assert peak_cs > 1.0 and peak_me == pytest.approx(peak_cs, rel=1e-3)
        assert float(me["a_p_rms"][-1]) == pytest.approx(float(cs["a_p_rms"][-1]), rel=1e-3)
    else:
        assert peak_me == peak_cs == 0.0


def test_fmu_state_on_the_random_road_restores_in_a_fresh_instance():
    """The slave state holds the road parameters, not the table: restored into a fresh
    instance (another road), the run continues bit-identically."""
    s = _slave(road=2, road_class=3, road_seed=8, V=20.0)
    s.exit_initialization_mode()
    assert _ok(s.do_step(0.0, 1.0))
    state = s._get_fmu_state()
    assert _ok(s.do_step(1.0, 1.0))
    first = {n: _out(s, n) for n in model.METRIC_NAMES}
    other = _slave(road=1)
    other.exit_initialization_mode()
    other._set_fmu_state(state)
    assert _ok(other.do_step(1.0, 1.0))
    assert {n: _out(other, n) for n in model.METRIC_NAMES} == first


def test_a_run_longer_than_the_iso_road_period_is_warned_about(fmu_path):
    """The ISO 8608 profile repeats every 2000 m (iso8608.PERIOD): a run that drives past one
    period is told so through the FMU's log (a warning, shown by ``simulate``); a shorter
    run, or another road, is not."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}

    def warned(*args):
        p = subprocess.run([sys.executable, "-m", "optimizer", "simulate", "--fmu",
                            str(fmu_path), "V=40", *args], capture_output=True, text=True, env=env)
        assert p.returncode == 0, p.stderr
        return [line for line in p.stderr.splitlines() if line.startswith("warning:")]

    [line] = warned("road=2", "stop_time=51")          # 2040 m
    assert "repeats every 2000 m" in line and "drives 2040 m" in line
    assert warned("road=2", "stop_time=49") == []      # 1960 m
    assert warned("road=1", "stop_time=51") == []      # the bump: no period


def test_a_road_file_with_a_byte_order_mark_reads_as_without(tmp_path):
    """Excel's "CSV UTF-8" starts the file with a BOM: the header is still distance,height."""
    from fmu_src.road import read_road_file
    plain = _drop_file(tmp_path)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = read_road_file(str(plain)), read_road_file(str(bom))
    assert list(a.distance) == list(b.distance) and list(a.height) == list(b.height)


def test_a_vehicle_left_at_rest_decays_to_zero_not_to_subnormal_numbers(fmu_path):
    """After the bump the state decays; after about 1300 s it reached subnormal numbers
    (x_v = 3e-323), on which each step was about 100 times slower. The FMU sets decayed
    values below 1e-280 to zero at the end of each doStep: here 1500 s in 100 s steps."""
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmu_src import model
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="rest")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t = 0.0
    for _ in range(15):
        fmu.doStep(t, 100.0)
        t += 100.0
    names = list(model.STATE_NAMES) + list(model.ACCELERATION_NAMES) + ["a_p_w"]
    values = fmu.getReal([vr[n] for n in names])
    fmu.terminate()
    fmu.freeInstance()
    tiny = [(n, v) for n, v in zip(names, values) if v != 0.0 and abs(v) < sys.float_info.min]
    assert not tiny, tiny
    assert max(abs(v) for v in values) < 1e-200  # it did decay (the test is not vacuous)
