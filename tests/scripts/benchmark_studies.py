"""Benchmark of the study loop: the shipped robust study on 1 and 2 workers, simulations
per second, and how the wall time grows with the number of scenarios; the shipped
calibrate study's evaluations and wall time on 1 and 2 workers.

    python tests/scripts/benchmark_studies.py [--quick] [--fmu build/HalfCarSeat.fmu]

Prints one row per measurement (medians over repeats, runs of one row interleaved so that a
shared machine's load falls on all of them alike). The wall time is the study loop's
(``result.wall_time``: every batch from ask to commit), not the final re-simulations. The
first batch also pays each worker's start-up (loading the compiled kernel, generating each
road class's profile: about 1 s per worker, once per campaign); the steady state is the sum
of the executor's map times of the later batches (timed around ``WorkerPool.map``).
Parallel efficiency = T(1 worker) / (2 x T(2 workers)); the issue asks for >= 85 %.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from optimizer import config  # noqa: E402
from optimizer.campaign import run  # noqa: E402
from optimizer.executor import WorkerPool  # noqa: E402


def robust(fmu: str, out: str, workers: int, swarm: int, iterations: int, scenarios: int = 0):
    """The shipped robust study at a reduced budget (``scenarios``: its first N; 0: all)."""
    cfg = config.named("robust").with_overrides(fmu=fmu, out=out, workers=workers,
                                                swarm_size=swarm, iterations=iterations)
    if scenarios:
        cfg = dataclasses.replace(cfg, scenarios=cfg.scenarios[:scenarios])
    return cfg


def calibrate(fmu: str, out: str, workers: int):
    """The shipped calibrate study at its own budget."""
    return config.named("calibrate").with_overrides(fmu=fmu, out=out, workers=workers)


def timed(cfg) -> tuple[float, float, int]:
    """(the loop's wall time, the map time of every batch after the first, simulations)."""
    maps: list[float] = []
    real = WorkerPool.map

    def map_timed(self, designs, conditions=None):
        t = time.perf_counter()
        try:
            return real(self, designs, conditions)
        finally:
            maps.append(time.perf_counter() - t)

    WorkerPool.map = map_timed
    try:
        result = run(cfg, progress=False)
    finally:
        WorkerPool.map = real
    batches = cfg.settings.iterations + 1
    return result.wall_time, sum(maps[1:batches]), result.simulations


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
    swarm, iterations = (8, 3) if a.quick else (12, 6)
    repeats = a.repeats or (2 if a.quick else 3)
    designs = swarm * iterations  # the batches after the first
    with tempfile.TemporaryDirectory() as out:
        run(robust(a.fmu, out, 1, 2, 0), progress=False)  # warm the numba cache
        total = {1: [], 2: []}
        steady = {1: [], 2: []}
        for _ in range(repeats):
            for w in (1, 2):
                t_all, t_steady, sims = timed(robust(a.fmu, out, w, swarm, iterations))
                total[w].append(t_all)
                steady[w].append(t_steady)
        print(f"robust study, {swarm} designs x {iterations + 1} iterations x 12 scenarios = "
              f"{sims} simulations of 10 s (medians of {repeats})")
        for w in (1, 2):
            t, ts = statistics.median(total[w]), statistics.median(steady[w])
            print(f"  {w} worker{'s' if w > 1 else ' '}  whole loop {t:6.2f} s   steady state "
                  f"{ts:6.2f} s for {designs * 12} simulations: {designs * 12 / ts:6.0f} "
                  f"simulations/s, {designs / ts:5.1f} designs/s")
        for name, d in (("whole loop", total), ("steady state", steady)):
            e = statistics.median(d[1]) / (2 * statistics.median(d[2]))
            print(f"  parallel efficiency T1 / (2 T2), {name}: {100 * e:.0f} % (target >= 85 %)")
        if not a.quick:  # the shipped study at its own budget, once each
            config_budget = config.named("robust").settings
            shipped = {w: timed(robust(a.fmu, out, w, config_budget.swarm_size,
                                       config_budget.iterations)) for w in (1, 2)}
            n = shipped[1][2]
            print(f"the shipped robust study ({n} simulations), once each:")
            for w, (t, _, _) in shipped.items():
                print(f"  {w} worker{'s' if w > 1 else ' '}  whole loop {t:6.2f} s   "
                      f"{n / t:6.0f} simulations/s")
            print(f"  parallel efficiency, whole loop: "
                  f"{100 * shipped[1][0] / (2 * shipped[2][0]):.0f} % (target >= 85 %)")
        cal = {1: [], 2: []}
        for _ in range(repeats):
            for w in cal:
                result = run(calibrate(a.fmu, out, w), progress=False)
                cal[w].append((result.wall_time, result.evaluations, result.simulations))
        n_eval, n_sims = cal[1][0][1], cal[1][0][2]
        assert all(c[1] == n_eval for c in cal[1] + cal[2])  # the same solver path
        print(f"the shipped calibrate study: {n_eval} evaluations, {n_sims} simulations "
              f"(medians of {repeats}):")
        for w, rows in cal.items():
            t = statistics.median(r[0] for r in rows)
            print(f"  {w} worker{'s' if w > 1 else ' '}  whole loop {t:6.2f} s   "
                  f"{n_sims / t:6.0f} simulations/s")
        t1, t2 = (statistics.median(r[0] for r in cal[w]) for w in (1, 2))
        print(f"  parallel efficiency, whole loop: {100 * t1 / (2 * t2):.0f} %")
        print("steady-state wall time against the number of scenarios (2 workers, same designs):")
        rows = {n: [] for n in (1, 2, 4, 8, 12)}
        wide = 2 * swarm  # more designs: one scenario's batches are short
        for _ in range(repeats):
            for n in rows:
                rows[n].append(timed(robust(a.fmu, out, 2, wide, iterations, n))[1])
        base = statistics.median(rows[1])
        for n, ts in rows.items():
            t = statistics.median(ts)
            print(f"  {n:3d} scenarios {t:7.3f} s   {t / base:5.2f} x one scenario   "
                  f"{1e3 * t / (wide * iterations * n):6.2f} ms per simulation")
    return 0


if __name__ == "__main__":
    sys.exit(main())
