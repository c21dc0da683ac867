"""Whether a change leaves every output the project prints unchanged (not collected by pytest).

    python tests/scripts/same_outputs.py capture DIR     # this tree's outputs into DIR
    python tests/scripts/same_outputs.py compare A B     # every file of A equal to B's

A refactoring must not move a bit. ``capture`` builds both FMUs from this tree and records:
every output at every communication point through fmpy (FMI 2.0 CS, FMI 3.0 CS and ME, eight
road and tire cases, steps of 1 ms, 7 ms, 100 ms and 3 s, the external road), the C host's
lines in its modes (cs, accumulate, outputs, me-fixed, me-adaptive, me-outputs), the pure
model's result, and the run folders and printed summaries of the paper campaign and of each
shipped study at a small budget (local, serial and Dask). Capture the tree before a change
(a ``git worktree`` of it) and after, then ``compare``: arrays with ``np.array_equal`` (NaN
where NaN), every other file byte for byte, masking only what differs between any two runs or
sources: wall times, the checkpoint's digest (it covers them), absolute paths, the FMU's
identity (GUID, sha256: the FMU holds its sources; an SSP's FMU is compared by name) and the
pid in ``lock``.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

INTERVALS = {"1ms": 1e-3, "7ms": 0.007, "100ms": 0.1, "3s": 3.0}
#: Each run: its name and the optimizer's arguments.
RUNS = {
    "paper": ["--workers", "2"],
    "robust": ["run", "robust", "--swarm-size", "8", "--iterations", "5", "--workers", "2"],
    "pareto": ["run", "pareto", "--swarm-size", "12", "--iterations", "6", "--workers", "2"],
    "sensitivity": ["run", "sensitivity", "--swarm-size", "16", "--workers", "2"],
    "seat-sweep": ["run", "seat-sweep", "--swarm-size", "5", "--workers", "2"],
    "seat-sweep-serial": ["run", "seat-sweep", "--swarm-size", "5", "--executor", "serial"],
    "robust-dask": ["run", "robust", "--swarm-size", "8", "--iterations", "5",
                    "--executor", "dask", "--workers", "2"],
    "calibrate": ["run", "calibrate", "--swarm-size", "1", "--iterations", "8", "--workers", "2"],
}
MASKS = [
    (re.compile(rb'"(wall_time|elapsed)": [0-9.eE+-]+'), rb'"\1": MASKED'),
    (re.compile(rb'"(digest|out|path|guid|sha256)": "[^"]*"'), rb'"\1": "MASKED"'),
    (re.compile(rb'FMU `[^`]*` \(sha256 [0-9a-f]+\)'), rb'FMU MASKED'),
    (re.compile(rb'FMU <code>[^<]*</code> \(sha256 [0-9a-f]+\)'), rb'FMU MASKED'),
    (re.compile(rb'in [0-9.]+ s; results in \S+'), rb'in MASKED s; results in MASKED'),
]


def capture_fmus(out: Path, work: Path) -> None:
    import fmpy
    from fmu_src import chost, model, reference
    from fmu_src.build import build, build_fmi3
    from fmu_src.checks.harness import Fmu
    fmus = {"fmi2": (build(work / "b2"), ("CoSimulation",)),
            "fmi3": (build_fmi3(work / "b3"), ("CoSimulation", "ModelExchange"))}
    road = work / "road.csv"
    xs = np.arange(-10.0, 200.0, 0.05)
    zs = 0.01 * np.sin(0.7 * xs) + 0.004 * np.sin(3.1 * xs + 0.3)
    road.write_text("distance,height\n"
                    + "".join(f"{float(x)!r},{float(z)!r}\n" for x, z in zip(xs, zs)))
    on_file = {"road": 3, "road_file": str(road), "road_x0": 5.0, "V": 15.0}
    cases = {"bump": {}, "bump_design": reference.load().designs["table2"],
             "bump_ride0": {"ride_measures": 0},
             "bump_unilateral": {"tire_contact": 1, "h": 0.15},
             "iso": {"road": 2, "road_class": 5, "road_seed": 7, "road_x0": 3.0},
             "iso_ride0": {"road": 2, "road_class": 4, "road_seed": 2, "ride_measures": 0},
             "file": on_file, "file_ride0": {**on_file, "ride_measures": 0}}
    t = np.linspace(0, 3, 3001)
    external = np.zeros(len(t), dtype=[(n, float) for n in ("time", "u_f", "u_r", "du_f",
                                                            "du_r")])
    external["time"] = t
    external["u_f"], external["du_f"] = 0.02 * np.sin(5 * t), 0.1 * np.cos(5 * t)
    external["u_r"], external["du_r"] = 0.02 * np.sin(5 * t - 0.5), 0.1 * np.cos(5 * t - 0.5)
    for label, (fmu, interfaces) in fmus.items():
        md = fmpy.read_model_description(str(fmu))
        names = [v.name for v in md.modelVariables if v.causality == "output"]
        for kind in interfaces:
            runs = [(case, values, name, h, {}) for case, values in cases.items()
                    for name, h in (INTERVALS if kind == "CoSimulation" else
                                    {"1ms": 1e-3}).items()]
            runs.append(("external", {"road": 0}, "1ms", 1e-3, {"input": external}))
            for case, values, name, h, extra in runs:
                if kind == "ModelExchange" and case.endswith("ride0"):
                    extra = {**extra, "solver": "Euler", "step_size": 1e-4}
                res = fmpy.simulate_fmu(str(fmu), fmi_type=kind, start_values=dict(values),
                                        stop_time=3.0, output_interval=h, output=names, **extra)
                np.save(out / f"{label}_{kind[:2]}_{case}_{name}.npy", res, allow_pickle=False)
    exe = chost.compile_host(work / "host")
    for label, (fmu, _) in fmus.items():
        f = Fmu(fmu, work)
        spec = chost.spec(f.version, f.binary, f.dir / "resources", f.token, f.vr)
        refs = [f.vr[n] for n in f.outputs]
        modes = {"cs": ("cs", [spec]), "accumulate": ("accumulate", [spec, "0.001"]),
                 "accumulate7": ("accumulate", [spec, "0.007"]),
                 "outputs": ("outputs", [chost.outputs_spec(
                     f.version, f.binary, f.dir / "resources", f.token, 3.0, 100, refs, None)])}
        if f.version == 3:
            modes |= {"me-fixed": ("me-fixed", [spec]), "me-adaptive": ("me-adaptive", [spec]),
                      "me-outputs": ("me-outputs", [chost.outputs_spec(
                          f.version, f.binary, f.dir / "resources", f.token, 3.0, 0, refs,
                          None)])}
        for name, (mode, args) in modes.items():
            run = chost.run(exe, mode, args, cwd=work, timeout=300)
            if run.returncode != 0:
                raise SystemExit(f"C host {label} {name} failed: {run.tail()}")
            lines = [ln for ln in run.stdout.splitlines() if not ln.startswith("seconds")]
            (out / f"host_{label}_{name}.txt").write_text("\n".join(lines) + "\n")
    r = model.simulate()
    (out / "model_simulate.json").write_text(json.dumps({"y": r.y, "m": r.metrics, "ok": r.ok}))


def capture_runs(out: Path) -> None:
    for name, args in RUNS.items():
        p = subprocess.run([sys.executable, "-m", "optimizer", *args, "--out",
                            str(out / name), "--quiet"], cwd=ROOT, capture_output=True,
                           text=True)
        if p.returncode != 0:
            raise SystemExit(f"run {name} failed: {p.stderr.strip()}")
        (out / f"{name}.out").write_text(p.stdout)


def masked(path: Path) -> bytes:
    data = path.read_bytes()
    if path.suffix == ".ssp":
        return masked_ssp(data)
    if path.suffix in (".json", ".out", ".md", ".html"):
        data = masked_text(data)
    return data


def masked_text(data: bytes) -> bytes:
    for pattern, replacement in MASKS:
        data = pattern.sub(replacement, data)
    return data


def masked_ssp(data: bytes) -> bytes:
    """An SSP's entries, each masked, the FMU inside by name only: its identity changes
    with its sources, and its outputs are captured apart."""
    import io
    import zipfile
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return b"\0".join(
            name.encode() + b"\0" + (b"FMU" if name.endswith(".fmu") else
                                     masked_text(z.read(name)))
            for name in sorted(z.namelist()))


def same(a: Path, b: Path) -> bool:
    if a.suffix == ".npy":
        x, y = np.load(a, allow_pickle=False), np.load(b, allow_pickle=False)
        return x.dtype == y.dtype and all(
            np.array_equal(x[n], y[n], equal_nan=True) for n in x.dtype.names)
    return masked(a) == masked(b)


def compare(a: Path, b: Path) -> int:
    """Print each file that differs or is missing; the count of differences."""
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != "lock")
    # A run folder is named after its start time: compare the one folder of each run.
    def where(root: Path, rel: Path) -> Path:
        parts = rel.parts
        if len(parts) >= 3 and parts[0] in RUNS:
            found = [d for d in (root / parts[0]).iterdir() if d.is_dir()]
            return found[0].joinpath(*parts[2:]) if len(found) == 1 else root / rel
        return root / rel
    bad = 0
    for rel in files:
        other = where(b, rel)
        if not other.is_file():
            print(f"missing in {b}: {rel}")
            bad += 1
        elif not same(a / rel, other):
            print(f"differs: {rel}")
            bad += 1
    print(f"{len(files)} files compared, {bad} differ")
    return bad


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "capture":
        out = Path(argv[1]).resolve()
        out.mkdir(parents=True, exist_ok=False)
        sys.path.insert(0, str(ROOT))
        work = Path(tempfile.mkdtemp(prefix="same-outputs-"))
        try:
            capture_fmus(out, work)
            capture_runs(out)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        return 0
    if len(argv) == 3 and argv[0] == "compare":
        return 1 if compare(Path(argv[1]), Path(argv[2])) else 0
    print(__doc__.split("\n\n")[1], file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
