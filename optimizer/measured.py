"""Measured records of a calibration: one CSV file per experiment, read and checked.

A record has a header row, a ``time`` column (s) and one column per measured signal (SI
units); lines that start with ``#`` are comments, and so are blank lines. Times must be
finite, >= 0 and strictly increasing. A value that is not a finite number (``nan``, an
empty cell) is refused with its row and column: a rig's dropout is cut from the file by
whoever knows why it happened, not skipped here. Every problem is one line naming the
field and the file. Nothing here knows about FMUs.
"""
from __future__ import annotations

import csv
import hashlib
import io
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Signal:
    """An FMU ``output`` compared with the record's ``column``; ``sigma``: the measurement's
    standard deviation in the output's unit (the residual's weight is ``1 / sigma``);
    ``optional``: experiments whose record lacks the column are calibrated without it."""
    output: str
    column: str
    sigma: float
    optional: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma = {self.sigma!r} of output {self.output!r} must be > 0")


@dataclass(frozen=True, eq=False)
class Record:
    """A measured record as read: its times and columns (by header name), and the sha256 of
    its bytes."""
    path: str
    time: np.ndarray
    columns: dict[str, np.ndarray]
    sha256: str


def read(path: str, where: str) -> Record:
    """The record at ``path`` (``where``: the config field that names it, in errors)."""
    from .errors import ConfigError
    from .datafiles import DataFileError, read as read_bytes
    what = f"{where} = {path!r}"
    try:
        raw = read_bytes(path, what)
    except DataFileError as e:
        raise ConfigError(str(e)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what}: not UTF-8 text") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{what}: no header row (a time column and one per signal)")
    rows = list(csv.reader(io.StringIO("\n".join(line for _, line in lines))))
    header = [h.strip() for h in rows[0]]
    if "time" not in header:
        raise ConfigError(f"{what}: no 'time' column (its header: {', '.join(header)})")
    if len(set(header)) != len(header):
        twice = next(h for h in header if header.count(h) > 1)
        raise ConfigError(f"{what}: column {twice!r} appears twice in the header")
    if len(rows) < 2:
        raise ConfigError(f"{what}: no data rows")
    values = np.empty((len(rows) - 1, len(header)))
    for i, (row, (n, _)) in enumerate(zip(rows[1:], lines[1:])):
        if len(row) != len(header):
            raise ConfigError(f"{what}: line {n} has {len(row)} values for {len(header)} "
                              f"columns")
        for j, cell in enumerate(row):
            try:
                x = float(cell)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise ConfigError(f"{what}: line {n}, column {header[j]!r} = {cell.strip()!r} "
                                  f"is not a finite number (rows with missing values are "
                                  f"refused, not skipped)")
            values[i, j] = x
    time = values[:, header.index("time")]
    if time[0] < 0:
        raise ConfigError(f"{what}: time {time[0]:g} s on its first row must be >= 0")
    steps = np.diff(time)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        raise ConfigError(f"{what}: time is not increasing at line {lines[k + 2][0]} "
                          f"({time[k]:g} s, then {time[k + 1]:g} s)")
    return Record(path, time, {h: values[:, j] for j, h in enumerate(header) if h != "time"},
                  hashlib.sha256(raw).hexdigest())


def write(path, time, columns: dict[str, np.ndarray], comments: list[str] = ()) -> None:
    """A record as :func:`read` reads it, written whole and renamed (every value as
    ``repr`` writes it, so it reads back bit for bit)."""
    from .atomic import atomic_write
    lines = [f"# {c}" for c in comments]
    lines.append(",".join(["time", *columns]))
    cols = [np.asarray(c, float) for c in columns.values()]
    for i, t in enumerate(time):
        lines.append(",".join([repr(float(t)), *(repr(float(c[i])) for c in cols)]))
    atomic_write(path, "\n".join(lines) + "\n")
