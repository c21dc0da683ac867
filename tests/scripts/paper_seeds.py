"""The paper campaign on 10 seeds: prints the README's seed table (not collected by pytest).

    python tests/scripts/paper_seeds.py [--seeds 10] [--workers 2] [--out runs/seeds]

Each seed is a full campaign (30 particles, 50 iterations, 1530 evaluations) through the
FMU. Compares every seed's best F with the paper's Table 2 design (2.7422 on eq. 12) and
the best known optimum 1.98867 (MODEL.md).
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout too

from fmu_src import reference  # noqa: E402
from optimizer import paper_config, run_campaign  # noqa: E402

F_TABLE2 = reference.load().numbers("table2")["F"]
#: MODEL.md, "Reference numbers": the best objective known over the design box
F_BEST_KNOWN = 1.98867


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--out", default="runs/seeds")
    args = ap.parse_args()
    rows, fs = [], []
    names = paper_config().design_names
    for seed in range(args.seeds):
        cfg = paper_config().with_overrides(seed=seed, workers=args.workers, out=args.out)
        r = run_campaign(cfg, progress=False)
        f = r.best.objective
        fs.append(f)
        gap = 100.0 * (f / F_BEST_KNOWN - 1.0)
        rows.append(f"| {seed} | {f:.5f} | {gap:+.3f} % | {'yes' if f < F_TABLE2 else 'NO'} | "
                    + " | ".join(f"{r.best.design[n]:.4g}" for n in names)
                    + f" | {r.evaluations} | {r.failed_count} | {r.wall_time:.1f} |")
    print(f"| seed | best F | vs {F_BEST_KNOWN} | beats Table 2 ({F_TABLE2}) | "
          + " | ".join(names) + " | evaluations | failed | loop (s) |")
    print("|" + "---|" * (7 + len(names)))
    print("\n".join(rows))
    med = statistics.median(fs)
    print(f"\nmedian F = {med:.5f} ({100 * (med / F_BEST_KNOWN - 1):+.3f} % vs best known), "
          f"worst = {max(fs):.5f} ({100 * (max(fs) / F_BEST_KNOWN - 1):+.3f} %), "
          f"best = {min(fs):.5f}; seeds beating Table 2: {sum(f < F_TABLE2 for f in fs)}/{len(fs)}")


if __name__ == "__main__":
    main()
