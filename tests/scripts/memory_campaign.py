"""A campaign's memory against its number of designs (not collected by pytest).

    python tests/scripts/memory_campaign.py [STUDY] [--swarm-size N] [--iterations K] [--workers W]

Runs the study (default: the paper's) and prints the campaign process's resident memory
(VmRSS) after the commits at which 1000, 2000, ... designs have been evaluated, and the
growth per design between the first and the last of them. What a campaign keeps per design
belongs in its run folder, so the growth should be a few hundred bytes (the numpy arrays of
a sweep's or a Sobol sample's values), not kilobytes.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))


def rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> None:
    from optimizer import config, run_campaign, store
    p = argparse.ArgumentParser()
    p.add_argument("study", nargs="?", default="")
    p.add_argument("--swarm-size", type=int, default=100)
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--fmu", default=None)
    a = p.parse_args()
    cfg = config.named(a.study) if a.study else config.paper()
    marks: list[tuple[int, int]] = []
    real = store.RunStore.commit

    def commit(self, body, records, history):
        real(self, body, records, history)
        marks.append((self.records.count, rss_kb()))

    store.RunStore.commit = commit
    with tempfile.TemporaryDirectory() as out:
        cfg = cfg.with_overrides(swarm_size=a.swarm_size, iterations=a.iterations,
                                 workers=a.workers, out=out, fmu=a.fmu)
        result = run_campaign(cfg, progress=False)
    shown, next_mark = [], 1000
    for designs, kb in marks:
        if designs >= next_mark:
            shown.append((designs, kb))
            print(f"{designs:6d} designs: RSS {kb / 1024:7.1f} MB")
            next_mark = (designs // 1000 + 1) * 1000
    if len(shown) >= 2:
        (d0, k0), (d1, k1) = shown[0], shown[-1]
        print(f"growth: {1024 * (k1 - k0) / (d1 - d0):.0f} bytes per design "
              f"({d0} -> {d1} designs; {result.evaluations} evaluations in all)")


if __name__ == "__main__":
    main()
