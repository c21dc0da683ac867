"""The ride figure of docs/ride.md: ``python tests/scripts/ride_plot.py [OUT.png]`` (default docs/ride.png).

A class-C ISO 8608 road at 20 m/s (road = 2, seed 1) through the FMI 2.0 FMU, built if
missing: the profile under the front wheel, and the seat acceleration with its ISO 2631-1
Wk-weighted version and running r.m.s. Not a test (pytest collects only ``test_*.py``).
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def main(out: str = str(ROOT / "docs" / "ride.png")) -> Path:
    import fmpy
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fmu = ROOT / "build" / "HalfCarSeat.fmu"
    if not fmu.exists():
        from fmu_src.build import build
        fmu = build(ROOT / "build")
    V, T = 20.0, 10.0
    r = fmpy.simulate_fmu(str(fmu), start_values={"road": 2, "road_class": 3, "road_seed": 1,
                                                  "V": V}, stop_time=T, output_interval=2e-3,
                          output=["a_p", "a_p_w", "a_p_w_rms"])
    t = r["time"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.5, 4.6), dpi=90)
    from fmu_src import iso8608, road
    tab = iso8608.table(3, 1)
    x = V * t  # road_x0 = 0: the road under the front wheel is the profile at V t
    u_f = [road.periodic_hermite(tab, 1 / iso8608.DX, iso8608.GRID, xi)[0] * 1e3 for xi in x]
    ax1.plot(x, u_f, lw=0.8, color="tab:brown")
    ax1.set_xlabel("distance (m)")
    ax1.set_ylabel("height (mm)")
    ax1.set_title("ISO 8608 class C road (seed 1) under the front wheel, 20 m/s", fontsize=10)
    ax2.plot(t, r["a_p"], lw=0.5, color="0.6", label="seat a_p")
    ax2.plot(t, r["a_p_w"], lw=0.7, color="tab:blue", label="Wk-weighted a_p_w")
    ax2.plot(t, r["a_p_w_rms"], lw=1.5, color="tab:red", label="running a_p_w_rms")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("m/s$^2$")
    ax2.legend(loc="upper right", fontsize=8, ncol=3)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"wrote {out} ({out.stat().st_size // 1024} KB); a_p_w_rms over {T:g} s = "
          f"{r['a_p_w_rms'][-1]:.3f} m/s^2")
    return out


if __name__ == "__main__":
    main(*sys.argv[1:])
