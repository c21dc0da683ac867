"""The run store: one run folder, its checkpoint, its records, its provenance and its result.

The commit protocol: the new evaluation records and history rows are appended to
``evaluations.jsonl`` and ``history.jsonl`` and fsynced, then ``checkpoint.json`` is replaced
atomically. The checkpoint names how much of each file counts (lines, bytes and the sha256
of those bytes) and carries a digest of its own content, so that a resume detects a damaged
or edited folder instead of continuing from it; what was appended after the last commit is
cut off. The checkpoint holds no history, so its size does not grow with the run.

A run folder is locked (``flock`` on ``lock``) by the process working on it; the lock goes
with the process, even after SIGKILL.
"""
from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import socket
import stat
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .errors import RunFolderError
from .kinds import DEFAULT as DEFAULT_KIND
from .atomic import jsonable, write_json
from .trial import Trial

CHECKPOINT = "checkpoint.json"
RECORDS = "evaluations.jsonl"
HISTORY = "history.jsonl"
LOCK = "lock"
FORMAT = 2


@dataclass
class CampaignResult:
    """What a finished study found, and everything needed to reproduce it. ``best``: the
    study's optimum, if its kind has one; ``study``: the concluded study
    (:class:`~optimizer.kinds.StudyKind`), which holds the rest of its kind's result (a
    Pareto front, Sobol indices)."""
    run_dir: Path
    design_names: tuple[str, ...]
    best: Trial | None
    baseline: Trial | None
    references: dict[str, Trial]
    evaluations: int
    failed: list[dict]
    seed: int
    config: dict
    fmu: dict
    versions: dict
    history: list[dict]
    provenance: dict
    study: Any = None
    wall_time: float = 0.0
    simulations: int = 0
    #: Units of the design variables and measures, from the FMU (:mod:`optimizer.units`).
    units: dict[str, str] = field(default_factory=dict)
    #: How many evaluations met every constraint (``None``: the study has no constraints).
    feasible_evaluations: int | None = None

    @property
    def kind(self) -> str:
        return self.study.name

    @property
    def failed_count(self) -> int:
        return len(self.failed)

    def others(self, report) -> list[tuple[str, Trial]]:
        """The baseline and the references, by display label (``report``: the config's
        ReportConfig)."""
        out = [(report.baseline_label, self.baseline)] if self.baseline is not None else []
        return out + [(report.label(k), v) for k, v in self.references.items()]

    def compared(self, report, mine: str = "") -> list[tuple[str, Trial]]:
        """The designs the outputs set side by side: :meth:`others`, then this study's own
        (the optimum or the knee), whose label ends with ``mine``."""
        return self.others(report) + self.study.own(self, report, mine)

    def to_dict(self) -> dict:
        """result.json: result keys at the top, user-named references under their own key."""
        d = {"best": self.best.to_dict() if self.best else None,
             "baseline": self.baseline.to_dict() if self.baseline else None,
             "references": {k: v.to_dict() for k, v in self.references.items()},
             "evaluations": self.evaluations, "failed": self.failed, "seed": self.seed,
             "config": self.config, "fmu": self.fmu, "versions": self.versions,
             "provenance": self.provenance, "history": self.history,
             "wall_time": self.wall_time,
             "units": dict(self.units)}  # empty when the FMU declares none: the key stays
        if self.feasible_evaluations is not None:
            d["feasible_evaluations"] = self.feasible_evaluations
        # The default kind is not named, nor its simulations where they are its evaluations.
        default = self.kind == DEFAULT_KIND
        if not default:
            d["kind"] = self.kind
        if not default or self.simulations != self.evaluations:  # scenarios
            d["simulations"] = self.simulations
        return {**d, **self.study.result_fields()}


def _canonical(data) -> bytes:
    return json.dumps(jsonable(data), sort_keys=True, separators=(",", ":"),
                      allow_nan=False).encode()


#: Largest checkpoint read (it holds no history: kilobytes; a bigger one is not ours).
CHECKPOINT_MAX = 64 << 20


def open_file(path: Path, flags: int, damaged=None) -> int:
    """A descriptor of the regular file ``path``, opened without following a link (a link
    planted in a run folder must not read or write its target) and without blocking on a
    FIFO; ``damaged(what)`` makes the error raised otherwise."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
    except OSError as e:
        if damaged is None or e.errno == errno.ENOENT:
            raise
        why = ("is a symbolic link" if e.errno == errno.ELOOP else e.strerror or str(e))
        raise damaged(f"{path.name}: {why}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise (damaged or OSError)(f"{path.name} is not a regular file")
    os.set_blocking(fd, True)
    return fd


class _Lines:
    """An append-only JSON-lines file whose committed prefix the checkpoint names."""

    def __init__(self, path: Path):
        self.path = path
        self.count = 0
        self.size = 0
        self._sha = hashlib.sha256()

    def append(self, rows: list[dict]) -> None:
        data = b"".join(json.dumps(jsonable(r), allow_nan=False).encode() + b"\n" for r in rows)
        fd = open_file(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        with open(fd, "ab") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        self.count += len(rows)
        self.size += len(data)
        self._sha.update(data)

    def state(self) -> dict:
        return {"count": self.count, "bytes": self.size, "sha256": self._sha.hexdigest()}

    def load(self, state: dict, damaged, keep: bool = True) -> list[dict]:
        """The committed rows (checked against ``state``); the file is cut back to them.
        ``keep = False``: check and cut, but return no rows (they are read again later by
        :meth:`rows`, so that a long run's records need not stay in memory)."""
        count, size, digest = int(state["count"]), int(state["bytes"]), str(state["sha256"])
        if count < 0 or size < 0:
            raise damaged(f"{self.path.name}: its checkpoint counts {count} lines, {size} bytes")
        try:
            fd = open_file(self.path, os.O_RDWR, damaged)
        except FileNotFoundError:
            if size:
                raise damaged(f"{self.path.name} is missing") from None
            fd = None
        sha, rows, lines, tail = hashlib.sha256(), [], 0, b""
        try:
            if fd is not None:
                left = size
                while left:
                    chunk = os.read(fd, min(left, 1 << 20))
                    if not chunk:
                        break
                    left -= len(chunk)
                    sha.update(chunk)
                    parts = (tail + chunk).split(b"\n")
                    tail = parts.pop()
                    lines += len(parts)
                    if keep:
                        rows += [json.loads(line) for line in parts]
                if left:
                    raise damaged(f"{self.path.name} has {size - left} of the {size} bytes its "
                                  f"checkpoint counts")
            if sha.hexdigest() != digest:
                raise damaged(f"{self.path.name} differs from what its checkpoint counts "
                              f"(sha256 mismatch)")
            if tail:
                raise damaged(f"{self.path.name}: its last counted line has no newline")
            if lines != count:
                raise damaged(f"{self.path.name} has {lines} of the {count} lines its "
                              f"checkpoint counts")
            if fd is not None:
                os.ftruncate(fd, size)
        except OSError as e:
            raise damaged(f"{self.path.name}: {e.strerror or e}") from None
        finally:
            if fd is not None:
                os.close(fd)
        self.count, self.size = count, size
        self._sha = sha
        return rows

    def __len__(self) -> int:
        return self.count

    def __iter__(self):
        return self.rows()

    def rows(self):
        """The committed rows, read one at a time (the file was checked when loaded)."""
        fd = open_file(self.path, os.O_RDONLY)
        with open(fd, "rb") as f:
            left = self.size
            for line in f:
                if left <= 0:
                    break
                left -= len(line)
                yield json.loads(line)


class _Trials:
    """The committed records as :class:`~optimizer.trial.Trial` s, read again from the
    file at each pass (a long study's records need not stay in memory)."""

    def __init__(self, lines: _Lines, key):
        self.lines, self.key = lines, key

    def __len__(self) -> int:
        return len(self.lines)

    def __iter__(self):
        return (Trial.from_record(r, self.key) for r in self.lines)


class RunStore:
    """One run folder, locked for as long as this object is open."""

    #: Files a run folder's own machinery writes (a folder being created holds only these).
    OWN = (LOCK, CHECKPOINT, RECORDS, HISTORY)

    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.records = _Lines(self.run_dir / RECORDS)
        self.history = _Lines(self.run_dir / HISTORY)
        self._lock = None
        self._final: Path | None = None

    def trials(self, key=str) -> _Trials:
        """The committed records, as trials (:attr:`records`: as the file holds them);
        ``key``: a metric's key from its name in the file (:meth:`Problem.metric_key`)."""
        return _Trials(self.records, key)

    # -- opening ---------------------------------------------------------------------------

    @classmethod
    def create(cls, out: str | Path, name: str, seed: int) -> "RunStore":
        """A new run folder, locked. It is made under a hidden name and becomes
        ``out/NAME-seedN-UTCSTAMP`` (``-1``, ``-2`` if taken) at :meth:`publish`, after
        its first commit: a run killed before that leaves no folder that cannot resume."""
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
        final = f"{name}-seed{seed}-{stamp}"
        out = Path(out)
        try:
            try:
                out.mkdir(parents=True, exist_ok=True)
            except FileExistsError:  # a file of that name
                raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR)) from None
            _sweep_unpublished(out)
            hidden = Path(tempfile.mkdtemp(prefix=f".{final}.", suffix=".new", dir=out))
        except OSError as e:  # nothing ran yet: a config problem, not a lost run
            raise RunFolderError(f"run.out = {str(out)!r}: the run folder cannot be created "
                                 f"there ({e.strerror or e})") from None
        store = cls(hidden)
        store._final = out / final
        store._acquire(fresh=True)
        return store

    def publish(self) -> None:
        """Give a created folder its final name (after its first commit)."""
        if self._final is None:
            return
        base, target, i = self._final, self._final, 1
        while True:
            try:  # a published folder is never empty: rename cannot replace one
                os.rename(self.run_dir, target)
                break
            except OSError as e:
                if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                target, i = Path(f"{base}-{i}"), i + 1
        self.run_dir, self._final = target, None
        self.records.path = target / RECORDS
        self.history.path = target / HISTORY

    @classmethod
    def open(cls, run_dir: str | Path) -> tuple["RunStore", dict]:
        """An existing run folder, locked, and its checked checkpoint. Nothing in the
        folder is written before its checkpoint has been checked."""
        store = cls(Path(run_dir))
        if not store.run_dir.is_dir():
            raise RunFolderError(f"run folder {str(run_dir)!r} does not exist")
        for entry in os.scandir(store.run_dir):
            if entry.is_symlink():
                raise store._damaged(f"{entry.name} is a symbolic link (a run folder's files "
                                     f"are never followed)")
        if not (store.run_dir / CHECKPOINT).is_file():
            raise RunFolderError(f"run folder {str(run_dir)!r} has no {CHECKPOINT}")
        store._acquire(fresh=False)
        try:
            ck = store._read_checkpoint()
            store._claim()
            return store, ck
        except BaseException:
            store.close()
            raise

    def _acquire(self, fresh: bool) -> None:
        """Take the folder's lock (its holder is written by :meth:`_claim`)."""
        path = self.run_dir / LOCK
        try:
            fd = open_file(path, os.O_RDWR | os.O_CREAT, self._damaged)
        except OSError as e:
            raise self._damaged(f"{LOCK}: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise RunFolderError(f"run folder {str(self.run_dir)!r} is in use by {holder}") from None
        self._lock = fd
        if fresh:
            self._claim()

    def _claim(self) -> None:
        """Write who holds the lock, and remove a killed writer's temporary files."""
        fd = self._lock
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"process {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        # Under the lock no one else writes here: temporary files are a killed writer's.
        for tmp in self.run_dir.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)

    def close(self) -> None:
        """Release the lock (the folder stays)."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    # -- the checkpoint --------------------------------------------------------------------

    def _damaged(self, what: str) -> RunFolderError:
        return RunFolderError(f"run folder {str(self.run_dir)!r} is damaged: {what}")

    def _read_checkpoint(self) -> dict:
        path = self.run_dir / CHECKPOINT
        try:
            fd = open_file(path, os.O_RDONLY, self._damaged)
            with open(fd, "rb") as f:
                data = f.read(CHECKPOINT_MAX + 1)
            if len(data) > CHECKPOINT_MAX:
                raise self._damaged(f"{CHECKPOINT} is larger than {CHECKPOINT_MAX >> 20} MB")
            ck = json.loads(data)
        except (OSError, ValueError) as e:
            raise self._damaged(f"{CHECKPOINT} is not readable JSON "
                                f"({getattr(e, 'strerror', None) or type(e).__name__})") from None
        if not isinstance(ck, dict) or not isinstance(ck.get("digest"), str):
            raise self._damaged(f"{CHECKPOINT} is not a checkpoint of this program "
                                f"(format {FORMAT})")
        digest = ck.pop("digest")
        try:
            canonical = _canonical(ck)
        except (TypeError, ValueError) as e:
            raise self._damaged(f"{CHECKPOINT} is not a checkpoint of this program "
                                f"({type(e).__name__})") from None
        if hashlib.sha256(canonical).hexdigest() != digest:
            raise self._damaged(f"{CHECKPOINT} was changed after it was written "
                                f"(digest mismatch)")
        if ck.get("format") != FORMAT:
            raise self._damaged(f"{CHECKPOINT} has format {ck.get('format')!r}, not {FORMAT}")
        return ck

    def load_rows(self, ck: dict, keep_records: bool = True) -> tuple[list[dict], list[dict]]:
        """The committed records and history rows the checkpoint ``ck`` names (both files
        checked and cut back to them). ``keep_records = False``: no records are returned;
        iterate :attr:`records` for them."""
        try:
            return (self.records.load(ck["records"], self._damaged, keep_records),
                    self.history.load(ck["history"], self._damaged))
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            if isinstance(e, RunFolderError):
                raise
            raise self._damaged(f"a record is not readable ({type(e).__name__}: "
                                f"{' '.join(str(e).split())[:200]})") from None

    def commit(self, body: dict, records: list[dict], history: list[dict]) -> None:
        """Append new records and history rows, then replace the checkpoint (the commit)."""
        self.records.append(records)
        self.history.append(history)
        ck = {"format": FORMAT, **body, "records": self.records.state(),
              "history": self.history.state()}
        ck["digest"] = hashlib.sha256(_canonical(ck)).hexdigest()
        write_json(self.run_dir / CHECKPOINT, ck, indent=None)



def _sweep_unpublished(out: Path) -> None:
    """Remove folders of runs killed before their first commit (hidden, unlocked, holding
    only a run folder's own files: nothing ran in them)."""
    for d in out.glob(".*.new"):
        try:
            # a minute old: not one another run is making right now (before its lock)
            if d.is_symlink() or not d.is_dir() or time.time() - d.stat().st_mtime < 60:
                continue
            names = {e.name for e in os.scandir(d)}
            if (LOCK not in names or names - set(RunStore.OWN)
                    or any((d / n).is_symlink() for n in names)):
                continue
            fd = os.open(d / LOCK, os.O_RDONLY | os.O_NOFOLLOW)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                for n in names:
                    os.unlink(d / n)
                os.rmdir(d)
            finally:
                os.close(fd)
        except OSError:  # held by a run being created, or not ours to remove
            continue
