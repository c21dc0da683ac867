"""The time histories a run's figures show, recorded in its folder (``signals.json``).

At the end of a run the designs of note are simulated once more for the outputs the
figures plot (:func:`optimizer.campaign._figure_series`); those series are written here,
every sample as the FMU gave it, so that ``python -m optimizer report RUN_DIR`` redraws
the PNGs and the page from the folder alone, with no FMU and no simulation. The file is
data: read as JSON, checked for shape, never executed.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import write_json

FILE = "signals.json"
FORMAT = 1
#: The largest signals.json read (a run's figures: a few MB; a bigger one is not ours).
MAX_BYTES = 256 << 20

#: ``{scenario ("" without scenarios): {design label: {"time" or output: samples}}}``.
Series = dict[str, dict[str, dict[str, np.ndarray]]]


#: A Pareto front's time histories (:class:`FrontHistories`), beside signals.json.
FRONT_FILE = "front_signals.json"


class HistoriesError(ValueError):
    """signals.json is missing its shape (edited, truncated, or not this program's)."""


def write(series: Series, run_dir: Path) -> None:
    """``series`` into ``run_dir/signals.json`` (floats as JSON numbers, repr-exact)."""
    data = {"format": FORMAT, "series": {
        scenario: {label: listed(s) for label, s in designs.items()}
        for scenario, designs in series.items()}}
    write_json(Path(run_dir) / FILE, data, indent=None)


def read(run_dir: Path) -> Series | None:
    """The recorded series, or ``None`` if the folder has none (a run made before the
    file existed); :class:`HistoriesError` (one line) if it is not what :func:`write`
    wrote. The file is opened without following a link."""
    data = read_json(Path(run_dir) / FILE)
    if data is None:
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT \
            or not isinstance(data.get("series"), dict):
        raise HistoriesError(f"{FILE} is not format {FORMAT} of this program")
    out: Series = {}
    for scenario, designs in data["series"].items():
        if not isinstance(designs, dict):
            raise HistoriesError(f"{FILE}: scenario {scenario!r} holds no designs")
        out[scenario] = {label: signals_of(signals, f"{FILE}: {scenario!r}/{label!r}")
                         for label, signals in designs.items()}
    return out


def read_json(path: Path):
    """The JSON data in ``path`` (at most :data:`MAX_BYTES`), or ``None`` if there is no
    such file; opened without following a link."""
    from .store import open_file
    try:
        fd = open_file(path, os.O_RDONLY, HistoriesError)
    except FileNotFoundError:
        return None
    with open(fd, "rb") as f:
        raw = f.read(MAX_BYTES + 1)
    if len(raw) > MAX_BYTES:
        raise HistoriesError(f"{path.name} is larger than {MAX_BYTES >> 20} MB")
    try:
        return json.loads(raw)
    except ValueError:
        raise HistoriesError(f"{path.name} is not readable JSON") from None


def signals_of(signals, where: str) -> dict[str, np.ndarray]:
    """One design's ``{"time" or output: samples}`` as written, checked: lists of numbers,
    all of one length, a time among them (``where`` names it in the error)."""
    if not isinstance(signals, dict) or "time" not in signals:
        raise HistoriesError(f"{where} has no time")
    arrays = {}
    for name, values in signals.items():
        if not isinstance(values, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) or
                v in ("inf", "-inf", "nan") for v in values):
            raise HistoriesError(f"{where}/{name!r} is not a list of numbers")
        arrays[name] = np.array([float(v) for v in values])
    if len({len(a) for a in arrays.values()}) != 1:
        raise HistoriesError(f"{where}: its signals differ in length")
    return arrays


def listed(signals: dict[str, np.ndarray]) -> dict[str, list[float]]:
    """One design's signals as JSON lists (floats, repr-exact)."""
    return {name: [float(v) for v in np.asarray(values, float)]
            for name, values in signals.items()}


def thinned(signals: dict[str, np.ndarray], points: int) -> dict[str, np.ndarray]:
    """``signals`` at the samples an :func:`envelope` of ``points`` keeps for any of its
    outputs (their union, in time order): each output's peaks stay, every value as it
    was."""
    t = np.asarray(signals["time"], float)
    index = np.arange(len(t))
    keep = np.unique(np.concatenate(
        [envelope(index, np.asarray(y, float), points)[0] for name, y in signals.items()
         if name != "time"] or [index]))
    return {name: np.asarray(values, float)[keep] for name, values in signals.items()}


@dataclass(frozen=True)
class FrontHistories:
    """The time histories of a front's designs in one scenario, simulated at the end of
    the run: every front design's sampled every ``interval`` seconds and thinned
    (:func:`thinned` to ``points``; ``None`` where its simulation failed), the knee's and
    the baseline's with every sample."""
    scenario: str  # "" without scenarios
    outputs: tuple[str, ...]
    points: int
    interval: float  # between a front design's samples (s), before thinning
    front: tuple[dict[str, np.ndarray] | None, ...]
    knee: dict[str, np.ndarray] | None
    baseline: dict[str, np.ndarray] | None

    def write(self, run_dir: Path) -> None:
        """``run_dir/front_signals.json`` (floats as JSON numbers, repr-exact)."""
        def out(s):
            return None if s is None else listed(s)
        write_json(Path(run_dir) / FRONT_FILE, {
            "format": FORMAT, "scenario": self.scenario, "outputs": list(self.outputs),
            "points": self.points, "interval": self.interval,
            "front": [out(s) for s in self.front],
            "knee": out(self.knee), "baseline": out(self.baseline)}, indent=None)

    @classmethod
    def read(cls, run_dir: Path) -> "FrontHistories | None":
        """What :meth:`write` wrote, checked (:class:`HistoriesError`, one line), or
        ``None`` if the folder has no such file."""
        data = read_json(Path(run_dir) / FRONT_FILE)
        if data is None:
            return None
        f = FRONT_FILE
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise HistoriesError(f"{f} is not format {FORMAT} of this program")
        outputs, points, front = data.get("outputs"), data.get("points"), data.get("front")
        interval = data.get("interval")
        if not (isinstance(data.get("scenario"), str) and isinstance(outputs, list)
                and all(isinstance(o, str) for o in outputs) and isinstance(front, list)
                and isinstance(points, int) and not isinstance(points, bool) and points > 0
                and isinstance(interval, float) and math.isfinite(interval) and interval > 0):
            raise HistoriesError(f"{f} lacks its scenario, outputs, points, interval or front")

        def signals(s, where: str):
            if s is None:
                return None
            arrays = signals_of(s, f"{f}: {where}")
            if set(arrays) != {"time", *outputs}:
                raise HistoriesError(f"{f}: {where} does not hold the outputs {outputs}")
            return arrays
        return cls(data["scenario"], tuple(outputs), points, interval,
                   tuple(signals(s, f"front[{i}]") for i, s in enumerate(front)),
                   signals(data.get("knee"), "knee"), signals(data.get("baseline"), "baseline"))


def envelope(t: np.ndarray, y: np.ndarray, points: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """At most about ``points`` samples of ``(t, y)`` that keep its peaks: each of
    ``points / 2`` buckets gives its minimum and its maximum, in time order (a dense
    trace drawn from them looks as the full one does at a page's resolution)."""
    n = len(t)
    if n <= points:
        return t, y
    size = math.ceil(n / max(1, points // 2))
    rows = math.ceil(n / size)
    # one bucket per row (the last padded with NaN); non-finite values never chosen
    seg = np.concatenate([np.asarray(y, float), np.full(rows * size - n, np.nan)])
    seg = seg.reshape(rows, size)
    finite = np.isfinite(seg)
    start = np.arange(rows) * size
    lo = start + np.argmin(np.where(finite, seg, np.inf), axis=1)
    hi = start + np.argmax(np.where(finite, seg, -np.inf), axis=1)
    empty = ~finite.any(axis=1)  # a bucket of no finite value: its first sample
    lo[empty] = hi[empty] = start[empty]
    pairs = np.stack([np.minimum(lo, hi), np.maximum(lo, hi)], axis=1)
    keep = np.ones(pairs.shape, bool)
    keep[:, 1] = pairs[:, 1] != pairs[:, 0]
    idx = pairs[keep]
    return t[idx], y[idx]
