"""Random interruptions and resumes of every study kind (not collected by pytest: slow).

    python tests/scripts/chaos.py [--trials N] [--fmu PATH] [--kinds pso,pareto,...] [--seed S]

For each study kind a reference run goes uninterrupted; then each trial starts the same run
and sends it SIGKILL, SIGTERM or SIGINT at a random moment, resumes it (``resume --fmu``)
and interrupts that again at random, up to a few times, until it finishes. A trial counts as
identical when its tables (evaluations.csv, history.csv and the kind's own: pareto.csv,
sobol.csv, calibration.csv, agreement.csv) are byte for byte the reference's and result.json names the same designs. A
kill before the run folder appears (there is nothing to resume) starts the run again.
Prints, per kind and in all: N tried, N identical.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

SENSITIVITY = None  # written at start: the shipped study at N = 16, batches of 32

KINDS = {
    "pso": ["paper", "--swarm-size", "8", "--iterations", "6"],
    "pareto": ["run", "pareto", "--swarm-size", "8", "--iterations", "4"],
    "sweep": ["run", "seat-sweep", "--swarm-size", "4"],
    "robust": ["run", "robust", "--swarm-size", "4", "--iterations", "2"],
    "sensitivity": None,
    "calibrate": ["run", "calibrate", "--swarm-size", "2", "--iterations", "8"],
}
TABLES = ("evaluations.csv", "history.csv", "pareto.csv", "sobol.csv", "calibration.csv",
          "agreement.csv")


def _folders(out: Path) -> list[Path]:
    return [d for d in out.iterdir() if not d.name.startswith(".")] if out.exists() else []


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "optimizer", *argv, "--quiet"], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _run_to_end(argv: list[str], out: Path, fmu: str, rng: random.Random, horizon: float,
                kills: int) -> tuple[Path | None, list[str]]:
    """Run ``argv`` with up to ``kills`` random interruptions, resuming after each."""
    log = []
    run_dir = None
    for attempt in range(kills + 1):
        if run_dir is None:
            proc = _start([*argv, "--fmu", fmu, "--workers", "2", "--out", str(out)])
        else:
            proc = _start(["resume", str(run_dir), "--fmu", fmu])
        if attempt < kills:
            sig = rng.choice([signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
            delay = rng.uniform(0.2, 0.9 * horizon)
            try:
                proc.wait(delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(sig)
                log.append(f"{sig.name}@{delay:.1f}s")
        _, err = proc.communicate(timeout=900)
        if run_dir is None:
            found = _folders(out)
            run_dir = found[0] if found else None
        if proc.returncode == 0:
            return run_dir, log
        if run_dir is None:
            log.append("no folder yet: started again")
        elif proc.returncode not in (-9, -15, 130, 3) or (proc.returncode == 3 and
                                                          "in use" not in err):
            log.append(f"rc {proc.returncode}: {err.strip().splitlines()[-1:]}")
    # the last attempt was not interrupted: it must have finished
    return None, log + ["did not finish"]


def _same(a: Path, b: Path) -> list[str]:
    diff = [n for n in TABLES if (a / n).exists() != (b / n).exists()
            or ((a / n).exists() and (a / n).read_bytes() != (b / n).read_bytes())]
    ra, rb = (json.loads((d / "result.json").read_text()) for d in (a, b))
    for key in ("best", "front", "knee", "evaluations", "calibration"):
        if json.dumps(ra.get(key), sort_keys=True) != json.dumps(rb.get(key), sort_keys=True):
            diff.append(f"result.json {key}")
    return diff


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--fmu", required=True)
    p.add_argument("--kinds", default=",".join(KINDS))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--kills", type=int, default=3, help="interruptions per trial, at most")
    a = p.parse_args()
    rng = random.Random(a.seed)
    total = same = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sys.path.insert(0, str(ROOT))
        from optimizer import config
        sens = tmp / "sens.toml"
        sens.write_text(config.shipped_text("sensitivity").replace("base = 512",
                                                                     "base = 16\nbatch = 32"))
        KINDS["sensitivity"] = ["run", str(sens)]
        for kind in a.kinds.split(","):
            argv = KINDS[kind]
            t0 = time.monotonic()
            ref = _run_to_end(argv, tmp / kind / "ref", a.fmu, rng, 1.0, 0)[0]
            horizon = time.monotonic() - t0
            ok = cut = 0
            for trial in range(a.trials):
                run_dir, log = _run_to_end(argv, tmp / kind / f"t{trial}", a.fmu, rng, horizon,
                                           rng.randint(1, a.kills))
                diff = ["did not finish"] if run_dir is None else _same(ref, run_dir)
                ok += not diff
                cut += bool(log)
                print(f"{kind} trial {trial}: {' '.join(log) or 'not interrupted'} -> "
                      f"{'identical' if not diff else 'DIFFERS: ' + ', '.join(diff)}",
                      flush=True)
            print(f"{kind}: {a.trials} tried ({cut} interrupted), {ok} identical (reference "
                  f"{horizon:.0f} s)", flush=True)
            total += a.trials
            same += ok
    print(f"all kinds: {total} tried, {same} identical")


if __name__ == "__main__":
    main()
