"""Make the rig record of the shipped ``calibrate`` study: seat and body acceleration of
the project's FMU at the study's true design (``[references.truth]`` of
``optimizer/studies/calibrate.toml``), sampled at 100 Hz in each of its experiments, plus
Gaussian noise of each signal's ``sigma`` (seeded), written to the study's
``calibrate/<experiment>.csv``.

    python tests/scripts/calibrate_record.py [--fmu build/HalfCarSeat.fmu] [--out DIR]

The samples are the FMU's outputs at communication points at the sampling times, as the
calibration reads them (:class:`optimizer.plant.Condition` ``times``). :func:`simulate`
is what the tests use for records of their own (noise-free, other designs).
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from optimizer import config, measured  # noqa: E402
from optimizer.plant import Condition, FmuPlant, PlantSpec  # noqa: E402

STUDY = ROOT / "optimizer" / "studies"
RATE = 100          # samples per second
NOISE_SEED = 20261224


def times(stop: float, rate: int = RATE) -> np.ndarray:
    """0, 1/rate, ... stop: each the double nearest its decimal (k / rate)."""
    return np.arange(int(round(stop * rate)) + 1) / rate


def simulate(cfg: config.CampaignConfig, fmu: str, design: dict[str, float],
             rate: int = RATE) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per experiment of ``cfg``: the sampling times and the signals' outputs there
    (columns in ``[calibrate] signals`` order), for ``design``."""
    outputs = tuple(s.output for s in cfg.settings.signals)
    stops = [cfg.fmu.stop_time if s.stop_time is None else s.stop_time for s in cfg.scenarios]
    grids = [times(stop, rate) for stop in stops]
    spec = PlantSpec(fmu_path=str(fmu), design_names=cfg.design_names, measures=(),
                     parameters=tuple(cfg.fmu.parameters.items()), stop_time=cfg.fmu.stop_time,
                     conditions=tuple(Condition(tuple(s.parameters.items()), s.stop_time,
                                                f"scenarios.{s.name}.parameters",
                                                tuple(map(float, g)))
                                      for s, g in zip(cfg.scenarios, grids)),
                     series=outputs)
    out = []
    with FmuPlant(spec) as plant:
        for i, g in enumerate(grids):
            ev = plant.evaluate(design, i)
            if not ev.ok:
                raise RuntimeError(f"{cfg.scenarios[i].name}: {ev.reason}")
            out.append((g, ev.series))
    return out


def write_records(cfg: config.CampaignConfig, fmu: str, design: dict[str, float],
                  folder: Path, noise_seed: int | None, note: str = "") -> list[Path]:
    """The records of ``design`` in ``folder`` (``<experiment>.csv``), each signal plus
    Gaussian noise of its ``sigma`` drawn from ``noise_seed`` (None: noise-free)."""
    rng = None if noise_seed is None else np.random.default_rng(noise_seed)
    signals = cfg.settings.signals
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for s, (t, series) in zip(cfg.scenarios, simulate(cfg, fmu, design)):
        cols = {}
        for j, sig in enumerate(signals):
            noise = 0.0 if rng is None else rng.normal(0.0, sig.sigma, len(t))
            cols[sig.column] = series[:, j] + noise
        truth = ", ".join(f"{k} = {v:g}" for k, v in design.items())
        noise_text = ("noise-free" if rng is None else
                      "Gaussian noise, sigma " + ", ".join(f"{sig.column} {sig.sigma:g}"
                                                           for sig in signals)
                      + f" (numpy default_rng({noise_seed}))")
        comments = [f"{cfg.name}: experiment {s.name}, {RATE} Hz, made by "
                    f"tests/scripts/calibrate_record.py", f"true design: {truth}", noise_text,
                    f"parameters: {dict(cfg.fmu.parameters) | dict(s.parameters)}",
                    "columns: time (s), " + ", ".join(f"{sig.column} ({sig.output}, m/s2)"
                                                      for sig in signals)]
        if note:
            comments.append(note)
        path = folder / f"{s.name}.csv"
        measured.write(path, t, cols, comments)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", default="", help="the FMU (default: the project's, built)")
    ap.add_argument("--out", default=str(STUDY / "calibrate"))
    args = ap.parse_args(argv)
    # The study's TOML without its records (they are what this makes).
    cfg = config.from_dict(tomllib.loads(config.shipped_text("calibrate")))
    from optimizer.halfcar import resolve_fmu
    fmu = args.fmu or str(resolve_fmu(cfg))
    for p in write_records(cfg, fmu, cfg.references["truth"], Path(args.out), NOISE_SEED):
        print(p)


if __name__ == "__main__":
    main()
