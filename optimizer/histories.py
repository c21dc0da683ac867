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
from pathlib import Path

import numpy as np

from .atomic import write_json

FILE = "signals.json"
FORMAT = 1
#: The largest signals.json read (a run's figures: a few MB; a bigger one is not ours).
MAX_BYTES = 256 << 20

#: ``{scenario ("" without scenarios): {design label: {"time" or output: samples}}}``.
Series = dict[str, dict[str, dict[str, np.ndarray]]]


class HistoriesError(ValueError):
    """signals.json is missing its shape (edited, truncated, or not this program's)."""


def write(series: Series, run_dir: Path) -> None:
    """``series`` into ``run_dir/signals.json`` (floats as JSON numbers, repr-exact)."""
    data = {"format": FORMAT, "series": {
        scenario: {label: {name: [float(v) for v in np.asarray(values, float)]
                           for name, values in s.items()} for label, s in designs.items()}
        for scenario, designs in series.items()}}
    write_json(Path(run_dir) / FILE, data, indent=None)


def read(run_dir: Path) -> Series | None:
    """The recorded series, or ``None`` if the folder has none (a run made before the
    file existed); :class:`HistoriesError` (one line) if it is not what :func:`write`
    wrote. The file is opened without following a link."""
    from .store import open_file
    path = Path(run_dir) / FILE
    try:
        fd = open_file(path, os.O_RDONLY, HistoriesError)
    except FileNotFoundError:
        return None
    with open(fd, "rb") as f:
        raw = f.read(MAX_BYTES + 1)
    if len(raw) > MAX_BYTES:
        raise HistoriesError(f"{FILE} is larger than {MAX_BYTES >> 20} MB")
    try:
        data = json.loads(raw)
    except ValueError:
        raise HistoriesError(f"{FILE} is not readable JSON") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT \
            or not isinstance(data.get("series"), dict):
        raise HistoriesError(f"{FILE} is not format {FORMAT} of this program")
    out: Series = {}
    for scenario, designs in data["series"].items():
        if not isinstance(designs, dict):
            raise HistoriesError(f"{FILE}: scenario {scenario!r} holds no designs")
        out[scenario] = {}
        for label, signals in designs.items():
            if not isinstance(signals, dict) or "time" not in signals:
                raise HistoriesError(f"{FILE}: {scenario!r}/{label!r} has no time")
            arrays = {}
            for name, values in signals.items():
                if not isinstance(values, list) or not all(
                        isinstance(v, (int, float)) and not isinstance(v, bool) or
                        v in ("inf", "-inf", "nan") for v in values):
                    raise HistoriesError(f"{FILE}: {scenario!r}/{label!r}/{name!r} is not a "
                                         f"list of numbers")
                arrays[name] = np.array([float(v) for v in values])
            if len({len(a) for a in arrays.values()}) != 1:
                raise HistoriesError(f"{FILE}: {scenario!r}/{label!r}: its signals differ "
                                     f"in length")
            out[scenario][label] = arrays
    return out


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
