"""The files a run reads besides its FMU (a measured road profile): found, read within a
cap, recorded, pinned and watched.

A fixed String parameter of the FMU whose value names a file (an existing one, or a value
with a folder or a file suffix: ``roads/a.csv``, ``a.csv``; not ``abc`` or ``v1.2``) is a data
file of the run. Its path, size and
sha256 are recorded in the run folder; the workers read a pinned copy of its bytes (in
their own temporary folder, shipped to Dask workers with the FMU), so replacing the file
during a campaign cannot switch roads under it; the file itself is checked before every
batch and on every resume, and a change is a one-line error.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

from .errors import DataFileError

#: Largest data file read (a measured road of 10^7 samples is about 300 MB of CSV).
DATA_MAX = 1 << 30
#: Largest FMU read (a zip: the project's is about 100 kB, big co-simulation FMUs 100s of MB).
FMU_MAX = 2 << 30


def _open(path: str | Path, what: str, cap: int) -> int:
    """A descriptor of the regular file ``path`` of at most ``cap`` bytes (a FIFO, a device
    or a folder is refused without blocking on it)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise DataFileError(f"{what}: cannot be read ({e.strerror or e})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise DataFileError(f"{what}: not a regular file")
    if st.st_size > cap:
        os.close(fd)
        raise DataFileError(f"{what}: {st.st_size} bytes, more than the {cap >> 20} MB a "
                            f"file of this kind may have")
    os.set_blocking(fd, True)
    return fd


def regular(path: str | Path, what: str, cap: int = FMU_MAX) -> None:
    """Raise :class:`DataFileError` unless ``path`` is a regular file of at most ``cap``
    bytes (``what``: the field that named it, for the message)."""
    os.close(_open(path, what, cap))


def read(path: str | Path, what: str, cap: int = DATA_MAX) -> bytes:
    """The bytes of the regular file ``path`` (at most ``cap``)."""
    fd = _open(path, what, cap)
    with open(fd, "rb") as f:
        data = f.read(cap + 1)
    if len(data) > cap:  # grew while read
        raise DataFileError(f"{what}: more than the {cap >> 20} MB a file of this kind may have")
    return data


def sha256_of(path: str | Path, what: str, cap: int = FMU_MAX) -> str:
    """The sha256 of the regular file ``path``, read in pieces."""
    fd = _open(path, what, cap)
    h = hashlib.sha256()
    with open(fd, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def looks_like_file(value: str, folder: str | Path = ".") -> bool:
    """Whether a String parameter's value names a file: one that exists (from ``folder``
    if relative), or a value with a folder or a suffix. A plain word (an Enumeration item's
    name, a label) is not a file."""
    if not value:
        return False
    p = Path(value)
    # a file name's suffix (.csv, .txt, .dat), not a version's or a number's (v1.2, 0.5)
    suffix = re.fullmatch(r"\.[A-Za-z][A-Za-z0-9]{0,7}", p.suffix) is not None
    return (Path(folder, p).is_file() or len(p.parts) > 1 or suffix or os.path.isabs(value))


@dataclass(frozen=True)
class DataFile:
    """A data file as a run records it."""
    where: str      # the config field: fmu.parameters.road_file, scenarios.s.parameters...
    path: str       # absolute
    size: int
    sha256: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "DataFile":
        return cls(str(d["where"]), str(d["path"]), int(d["size"]), str(d["sha256"]))

    def read(self) -> bytes:
        """The file's bytes, which must still be the recorded ones."""
        data = read(self.path, f"{self.where} = {self.path!r}")
        digest = hashlib.sha256(data).hexdigest()
        if digest != self.sha256:
            raise DataFileError(self.changed(digest))
        return data

    def changed(self, digest: str) -> str:
        return (f"{self.where} = {self.path!r} is not the file this run started with "
                f"(sha256 {digest[:12]} != {self.sha256[:12]})")


def collect(spec, info) -> tuple[object, tuple[DataFile, ...]]:
    """``spec`` (a :class:`~optimizer.plant.PlantSpec`) with each data file among its fixed
    String parameters made absolute and listed in ``spec.data``, and the files as recorded.
    ``info``: the FMU's :class:`~optimizer.plant.ModelInfo`."""
    from .fmi import STRING_TYPES
    found: dict[str, DataFile] = {}

    def absolute(parameters, where: str):
        out = []
        for name, value in parameters:
            v = info.variables.get(name)
            if (v is not None and v.type in STRING_TYPES and isinstance(value, str)
                    and looks_like_file(value)):
                value = os.path.abspath(value)
                if value not in found:
                    field = f"{where}.{name}"
                    data = read(value, f"{field} = {value!r}")
                    found[value] = DataFile(field, value, len(data),
                                            hashlib.sha256(data).hexdigest())
            out.append((name, value))
        return tuple(out)

    spec = dataclasses.replace(
        spec, parameters=absolute(spec.parameters, "fmu.parameters"),
        conditions=tuple(dataclasses.replace(c, parameters=absolute(c.parameters, c.where))
                         for c in spec.conditions))
    files = tuple(found.values())
    return dataclasses.replace(spec, data=tuple((f.path, f.sha256) for f in files)), files


def pin(spec, folder: str | Path, contents: dict[str, bytes] | None = None):
    """``spec`` reading each of its data files from a copy in ``folder`` (the bytes from
    ``contents``, else read now and checked against the recorded sha256), and the map
    from each copy's path back to the file's own path."""
    if not spec.data:
        return spec, {}
    local: dict[str, str] = {}
    for path, digest in spec.data:
        data = (contents or {}).get(path)
        if data is None:
            data = read(path, f"data file {path!r}")
        got = hashlib.sha256(data).hexdigest()
        if got != digest:
            raise DataFileError(f"data file {path!r} is not the file this run started with "
                                f"(sha256 {got[:12]} != {digest[:12]})")
        target = Path(folder, "data", digest[:16])
        target.mkdir(parents=True, exist_ok=True)
        copy = target / (Path(path).name or "data")
        tmp = copy.with_name(f".{copy.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, copy)
        local[path] = str(copy)

    def swap(parameters):
        return tuple((n, local.get(v, v) if isinstance(v, str) else v) for n, v in parameters)

    pinned = dataclasses.replace(
        spec, parameters=swap(spec.parameters), data=(),
        conditions=tuple(dataclasses.replace(c, parameters=swap(c.parameters))
                         for c in spec.conditions))
    return pinned, {copy: path for path, copy in local.items()}


class Watch:
    """The recorded data files, checked again cheaply: a file whose size, time or inode
    changed is hashed again, and must still be the recorded one."""

    def __init__(self, files: tuple[DataFile, ...]):
        self.files = files
        self._seen = {f.path: self._stat(f) for f in files}

    @staticmethod
    def _stat(f: DataFile):
        try:
            st = os.stat(f.path)
        except OSError:
            return None
        return (st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)

    def check(self) -> None:
        """Raise :class:`DataFileError` if a data file is gone or no longer the recorded one."""
        for f in self.files:
            now = self._stat(f)
            if now is not None and now == self._seen[f.path]:
                continue
            digest = sha256_of(f.path, f"{f.where} = {f.path!r}", DATA_MAX)
            if digest != f.sha256:
                raise DataFileError(f.changed(digest))
            self._seen[f.path] = now
