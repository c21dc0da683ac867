"""Benchmark of the study loop: the shipped robust study on 1 and 2 workers, simulations
per second, and how the wall time grows with the number of scenarios.

    python tests/benchmark_studies.py [--quick] [--fmu build/HalfCarSeat.fmu]

Prints one row per measurement (medians over repeats, runs of one row interleaved so that a
shared machine's load falls on all of them alike). The wall time is the study loop's
(``result.wall_time``: every batch from ask to commit), not the final re-simulations.
Parallel efficiency = T(1 worker) / (2 x T(2 workers)); the issue asks for >= 85 %.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from optimizer import config  # noqa: E402
from optimizer.campaign import run  # noqa: E402


def robust(fmu: str, out: str, workers: int, swarm: int, iterations: int, scenarios: int = 0):
    """The shipped robust study at a reduced budget (``scenarios``: its first N; 0: all)."""
    cfg = config.named("robust").with_overrides(fmu=fmu, out=out, workers=workers,
                                                swarm_size=swarm, iterations=iterations)
    if scenarios:
        cfg = dataclasses.replace(cfg, scenarios=cfg.scenarios[:scenarios])
    return cfg


def timed(cfg) -> tuple[float, int]:
    result = run(cfg, progress=False)
    return result.wall_time, result.simulations


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fmu", default=str(ROOT / "build" / "HalfCarSeat.fmu"))
    p.add_argument("--quick", action="store_true", help="smaller budget, fewer repeats")
    p.add_argument("--repeats", type=int, default=0)
    a = p.parse_args(argv)
    if not Path(a.fmu).exists():
        from fmu_src.build import build
        a.fmu = str(build(Path(a.fmu).parent))
    swarm, iterations = (8, 2) if a.quick else (12, 4)
    repeats = a.repeats or (2 if a.quick else 3)
    with tempfile.TemporaryDirectory() as out:
        run(robust(a.fmu, out, 1, 2, 0), progress=False)  # warm: numba cache, road tables
        times: dict[int, list[float]] = {1: [], 2: []}
        sims = 0
        for _ in range(repeats):
            for w in (1, 2):
                t, sims = timed(robust(a.fmu, out, w, swarm, iterations))
                times[w].append(t)
        t1, t2 = statistics.median(times[1]), statistics.median(times[2])
        designs = swarm * (iterations + 1)
        print(f"robust study, {designs} designs x 12 scenarios = {sims} simulations of 10 s "
              f"(medians of {repeats})")
        print(f"  1 worker    {t1:8.2f} s   {sims / t1:8.0f} simulations/s   "
              f"{designs / t1:6.1f} designs/s")
        print(f"  2 workers   {t2:8.2f} s   {sims / t2:8.0f} simulations/s   "
              f"{designs / t2:6.1f} designs/s")
        print(f"  parallel efficiency T1 / (2 T2) = {100 * t1 / (2 * t2):.0f} % (target >= 85 %)")
        print("wall time against the number of scenarios (2 workers, same designs):")
        rows = {n: [] for n in (1, 2, 4, 8, 12)}
        for _ in range(repeats):
            for n in rows:
                rows[n].append(timed(robust(a.fmu, out, 2, swarm, iterations, n))[0])
        base = statistics.median(rows[1])
        for n, ts in rows.items():
            t = statistics.median(ts)
            print(f"  {n:3d} scenarios {t:8.2f} s   {t / base:5.2f} x one scenario   "
                  f"{1e3 * t / (designs * n):6.2f} ms per simulation")
    return 0


if __name__ == "__main__":
    sys.exit(main())
