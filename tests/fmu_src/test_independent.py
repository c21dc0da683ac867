"""An independent check of the model core: matrix form + scipy's adaptive integrator.

Nothing here is imported from ``fmu_src`` except the function under test,
``fmu_src.model.simulate``. The equations are re-derived from MODEL.md (paper eqs. 2-6) as

    M x'' + C x' + K x = f(u, u') + k_pn d^3 b,     x = (x_p, x_wf, x_wr, x_v, theta),
    d = x_v - x_p - L_p theta = -b_p . x  with  b = (1, 0, 0, -1, L_p),

with M, C, K written out row by row below, and integrated with ``solve_ivp`` (DOP853,
rtol 1e-10, atol 1e-12, max_step 1 ms), split at the road's breakpoints 0, T, xi, xi + T so
that no adaptive step straddles a jump of the road rate. Peaks are taken on the 1 ms grid,
t = 0 included, with the road of MODEL.md (inclusive intervals, exact rates).

Measured while writing these tests: the core's peaks agree with this reference to at most
3.8e-5 relative (over the seven designs here); the contract is 0.05 %.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmu_src import reference as model_reference
from fmu_src.model import simulate

MODEL_MD = model_reference.load()  # MODEL.md's reference numbers and designs (the one copy)
REL = MODEL_MD.tolerance  # 0.05 %: the printed digits

# MODEL.md, "Parameters" (paper Table 1, SI units).
TABLE1 = {"m_wf": 60.0, "m_wr": 50.0, "m_v": 700.0, "m_p": 95.0, "I_v": 1400.0,
          "k_wf": 190e3, "k_wr": 190e3, "c_wf": 10.0, "c_wr": 10.0,
          "L_f": 1.2, "L_r": 1.7, "L_p": 0.4}
BOX = {"k_sf": (15e3, 55e3), "k_sr": (15e3, 55e3), "k_p": (25e3, 105e3),
       "k_pn": (2.5e6, 10.5e6), "c_sf": (100.0, 1500.0), "c_sr": (100.0, 1500.0),
       "c_p": (100.0, 1500.0)}
UNOPTIMIZED = MODEL_MD.designs["unoptimized"]
TABLE2 = MODEL_MD.designs["table2"]
# MODEL.md, "Road": h = 0.05 m, wavelength 11.1 m, V = 22.2 m/s.
H, WAVELENGTH, V = 0.05, 11.1, 22.2
T_END, GRID = 3.0, 1e-3

PEAKS = ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax", "tire_defl_r_absmax",
         "susp_defl_f_absmax", "susp_defl_r_absmax")


def matrices(q: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``M, C, K`` and the cubic term's direction ``b`` of eqs. 2-6 for parameters ``q``.

    Rows, from MODEL.md with F_p = k_p d + k_pn d^3 + c_p d',
    F_f = k_sf (x_wf - x_v + L_f theta) + ..., F_r = k_sr (x_wr - x_v - L_r theta) + ...:
      seat   m_p x_p''  = F_p
      front  m_wf x_wf'' = k_wf (u_f - x_wf) + c_wf (u_f' - x_wf') - F_f
      rear   m_wr x_wr'' = k_wr (u_r - x_wr) + c_wr (u_r' - x_wr') - F_r
      body   m_v x_v''  = -F_p + F_f + F_r
      pitch  I_v theta'' = -F_f L_f + F_p L_p + F_r L_r
    moved to the left-hand side (linear part) term by term.
    """
    Lf, Lr, Lp = q["L_f"], q["L_r"], q["L_p"]

    def network(kp: float, ksf: float, ksr: float, kwf: float, kwr: float) -> np.ndarray:
        return np.array([
            # x_p      x_wf        x_wr        x_v                      theta
            [kp,       0.0,        0.0,        -kp,                     kp * Lp],
            [0.0,      kwf + ksf,  0.0,        -ksf,                    ksf * Lf],
            [0.0,      0.0,        kwr + ksr,  -ksr,                    -ksr * Lr],
            [-kp,      -ksf,       -ksr,       kp + ksf + ksr,          -kp * Lp - ksf * Lf + ksr * Lr],
            [kp * Lp,  ksf * Lf,   -ksr * Lr,  -kp * Lp - ksf * Lf + ksr * Lr,
             kp * Lp ** 2 + ksf * Lf ** 2 + ksr * Lr ** 2],
        ])

    M = np.diag([q["m_p"], q["m_wf"], q["m_wr"], q["m_v"], q["I_v"]])
    K = network(q["k_p"], q["k_sf"], q["k_sr"], q["k_wf"], q["k_wr"])
    C = network(q["c_p"], q["c_sf"], q["c_sr"], q["c_wf"], q["c_wr"])
    # k_pn d^3 enters as +k_pn d^3 (seat), -k_pn d^3 (body), +L_p k_pn d^3 (pitch).
    b = np.array([1.0, 0.0, 0.0, -1.0, Lp])
    return M, C, K, b


def road_constants(q: dict[str, float]) -> tuple[float, float, float]:
    """``(omega, T, xi)`` of the paper's bump (eqs. 7-8)."""
    return 2.0 * math.pi * V / WAVELENGTH, WAVELENGTH / V, (q["L_f"] + q["L_r"]) / V


def reference_peaks(design: dict[str, float]) -> dict[str, float]:
    """Peaks of the response to the paper's bump by scipy's DOP853, sampled on the 1 ms grid."""
    q = {**TABLE1, **design}
    M, C, K, b = matrices(q)
    Minv = np.linalg.inv(M)
    omega, T, xi = road_constants(q)
    k_pn = q["k_pn"]
    seat = np.array([-1.0, 0.0, 0.0, 1.0, -q["L_p"]])  # d = seat . x

    def road(t: float, front_on: bool, rear_on: bool) -> tuple[float, float, float, float]:
        """u_f, u_f', u_r, u_r' with each sine switched on or off explicitly."""
        uf = H * math.sin(omega * t) if front_on else 0.0
        duf = H * omega * math.cos(omega * t) if front_on else 0.0
        ur = H * math.sin(omega * (t - xi)) if rear_on else 0.0
        dur = H * omega * math.cos(omega * (t - xi)) if rear_on else 0.0
        return uf, duf, ur, dur

    def accel(x: np.ndarray, v: np.ndarray, u: tuple) -> np.ndarray:
        f = np.array([0.0, q["k_wf"] * u[0] + q["c_wf"] * u[1],
                      q["k_wr"] * u[2] + q["c_wr"] * u[3], 0.0, 0.0])
        d = seat @ x
        return Minv @ (f + k_pn * d ** 3 * b - C @ v - K @ x)

    n = int(round(T_END / GRID))
    grid = np.arange(n + 1) * GRID
    states = np.full((n + 1, 10), np.nan)
    breaks = sorted({0.0, T, xi, xi + T, T_END})
    y = np.zeros(10)
    for a, c in zip(breaks[:-1], breaks[1:]):
        mid = 0.5 * (a + c)
        front_on, rear_on = 0.0 <= mid <= T, 0.0 <= mid - xi <= T

        def rhs(t: float, z: np.ndarray, fo: bool = front_on, ro: bool = rear_on) -> np.ndarray:
            return np.concatenate([z[5:], accel(z[:5], z[5:], road(t, fo, ro))])

        inside = (grid >= a) & (grid <= c)
        t_eval = np.unique(np.concatenate([grid[inside], [c]]))
        sol = solve_ivp(rhs, (a, c), y, method="DOP853", t_eval=t_eval,
                        rtol=1e-10, atol=1e-12, max_step=1e-3)
        assert sol.success, sol.message
        # t_eval ends with c: it is either the last grid point inside or one beyond them
        states[inside] = sol.y[:, :int(inside.sum())].T
        y = sol.y[:, -1]
    assert not np.isnan(states).any()

    a_p, a_v, tf, tr, sf, sr = (np.empty(n + 1) for _ in range(6))
    for i, t in enumerate(grid):
        # MODEL.md's road: inclusive intervals 0 <= t <= T, xi <= t <= xi + T
        u = road(t, 0.0 <= t <= T, 0.0 <= t - xi <= T)
        x, v = states[i, :5], states[i, 5:]
        acc = accel(x, v, u)
        a_p[i], a_v[i] = acc[0], acc[3]
        tf[i], tr[i] = x[1] - u[0], x[2] - u[2]
        sf[i] = x[1] - (x[3] - q["L_f"] * x[4])
        sr[i] = x[2] - (x[3] + q["L_r"] * x[4])
    return {"a_p_max": a_p.max(), "a_p_absmax": np.abs(a_p).max(), "a_v_absmax": np.abs(a_v).max(),
            "tire_defl_f_absmax": np.abs(tf).max(), "tire_defl_r_absmax": np.abs(tr).max(),
            "susp_defl_f_absmax": np.abs(sf).max(), "susp_defl_r_absmax": np.abs(sr).max()}


def random_designs(count: int, seed: int = 20190601) -> list[dict[str, float]]:
    """``count`` designs drawn uniformly in the design box of Table 1."""
    rng = np.random.default_rng(seed)
    return [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in BOX.items()} for _ in range(count)]


DESIGN_CASES = [("unoptimized", UNOPTIMIZED)] + [
    (f"random{i}", d) for i, d in enumerate(random_designs(5))]


@pytest.fixture(scope="module")
def reference() -> dict[str, dict[str, float]]:
    """Scipy reference peaks for the un-optimized and Table 2 designs (computed once)."""
    return {"unoptimized": reference_peaks(UNOPTIMIZED), "table2": reference_peaks(TABLE2)}


def test_matrices_are_a_passive_network() -> None:
    """K and C of eqs. 2-6 are symmetric and K is positive definite (a spring network with
    the tires grounded): a sign slip in a row written out above would break this."""
    M, C, K, _ = matrices({**TABLE1, **UNOPTIMIZED})
    assert np.array_equal(K, K.T) and np.array_equal(C, C.T)
    assert np.linalg.eigvalsh(K).min() > 0.0
    assert np.linalg.eigvalsh(C).min() > 0.0


@pytest.mark.parametrize("name,design", DESIGN_CASES, ids=[c[0] for c in DESIGN_CASES])
def test_core_matches_scipy_peaks(name: str, design: dict[str, float], reference) -> None:
    expected = reference["unoptimized"] if name == "unoptimized" else reference_peaks(design)
    got = simulate(design).metrics
    for key in PEAKS:
        assert got[key] == pytest.approx(expected[key], rel=REL), (key, got[key], expected[key])


def test_core_matches_scipy_peaks_table2(reference) -> None:
    got = simulate(TABLE2).metrics
    for key in PEAKS:
        assert got[key] == pytest.approx(reference["table2"][key], rel=REL), key


def test_scipy_reproduces_model_md(reference) -> None:
    """The independent solution itself gives MODEL.md's reference table and F."""
    names = ("a_p_max", "a_p_absmax", "a_v_absmax", "tire_defl_f_absmax", "tire_defl_r_absmax", "F")
    table = {d: tuple(MODEL_MD.numbers(d)[n] for n in names) for d in ("unoptimized", "table2")}
    for name, (ap, apa, ava, tf, tr, F) in table.items():
        m = reference[name]
        assert m["a_p_max"] == pytest.approx(ap, rel=REL)
        assert m["a_p_absmax"] == pytest.approx(apa, rel=REL)
        assert m["a_v_absmax"] == pytest.approx(ava, rel=REL)
        assert m["tire_defl_f_absmax"] == pytest.approx(tf, rel=REL)
        assert m["tire_defl_r_absmax"] == pytest.approx(tr, rel=REL)
        penalty = sum(max(0.0, g) ** 2 for g in (m["a_p_max"] - 4.5,
                                                 m["tire_defl_f_absmax"] - 0.06,
                                                 m["tire_defl_r_absmax"] - 0.06))
        assert 0.5 * m["a_p_absmax"] + 0.5 * m["a_v_absmax"] + penalty == pytest.approx(F, rel=REL)
