"""The integration loop the FMU runs: numba-compiled when numba is importable, else pure Python.

``integrate`` is :func:`model.integrate` compiled by ``numba.njit`` from the same source, or
``model.integrate`` itself when numba is missing, disabled (``HALFCAR_NUMBA=0``) or fails;
the other :data:`FUNCTIONS` likewise (the road tabulated at the RK4 stage times of one
doStep, the initial sample, the metric outputs). ``advance`` is :func:`model.advance` over
the active ``integrate`` and ``road_samples`` (a road of any kind, sampled in tables here).
:data:`COMPILED` says which path is active and :data:`INFO` why. Both are resolved on
first access (module ``__getattr__``), so importing this module costs nothing and
building the FMU never compiles.

JIT cost once per machine
-------------------------
numba's on-disk cache (``cache=True``) is looked up in a directory derived from the
*path* of the function's source file (``<dir>/__pycache__``, or ``NUMBA_CACHE_DIR`` plus a
hash of ``<dir>``); the index inside it is checked against the file's contents (numba >=
0.60: a SHA-256 of the file; older versions: mtime and size). An FMU is extracted into
a new temporary folder for every instance, so a cache next to the extracted source
never hits. Instead, the core sources the kernel is built from (:data:`SOURCES`) are
copied into a stable per-user folder named by a hash of their contents::

    ${XDG_CACHE_HOME:-~/.cache}/halfcar-fmu/<sha256[:16]>/halfcar_kernel_<sha256[:16]>/

(``HALFCAR_CACHE_DIR`` overrides the root), imported from there as package
``halfcar_kernel_<hash>``, and its functions are compiled with ``cache=True``. Same
contents, same path, same fixed mtime: every later process, run, worker or FMU
extraction on the machine loads the machine code from that folder's ``__pycache__``.
A change to any of the sources gives a new folder, so a stale kernel is never loaded
(numba itself would not notice a change in ``road.py`` or ``_jit.py``, only in the
file holding ``integrate``). The folder is written under a temporary name and renamed
into place, so concurrent workers never see a half-written copy; numba writes its own
index and data files with write-then-rename too.

If the cache folder cannot be written, the kernel is compiled without the disk cache
(paying the compile time in that process); if compilation fails, the pure-Python path
is used. Either way the results are those of the same source.

One compilation per machine
---------------------------
A cold cache is compiled by one process at a time: it holds ``flock`` on
``<root>/<key>.lock`` while it compiles. A process that finds the cache cold and the lock
taken runs the pure-Python path meanwhile (the same results, bit for bit) and
:func:`refresh` (called at the start of every simulation) switches it to the compiled
kernel once the lock is free. So the workers of a campaign evaluate while one process
compiles (:func:`compile_now`, which the campaign starts in the background), instead of
each of them compiling the same kernel at once.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.util
import os
import sys
import uuid
import warnings
from pathlib import Path

from . import _jit, model

#: Core modules the compiled kernel is built from (``model`` imports ``_jit``, ``road``,
#: ``iso2631``).
SOURCES = ("_jit.py", "road.py", "iso2631.py", "model.py")
#: mtime given to the cached copies (numba < 0.60 stamps a source by mtime and size).
FIXED_MTIME = 946684800  # 2000-01-01T00:00:00Z
_HERE = Path(__file__).resolve().parent

_state: dict = {}


def cache_root() -> Path:
    """Root of the per-user kernel cache: ``HALFCAR_CACHE_DIR`` or ``$XDG_CACHE_HOME/halfcar-fmu``."""
    explicit = os.environ.get("HALFCAR_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "halfcar-fmu"


def source_digest() -> str:
    """SHA-256 (hex) over the names and contents of :data:`SOURCES` and the compile options
    (numba's own cache index does not tell a kernel compiled with other fast-math flags)."""
    digest = hashlib.sha256()
    for name in SOURCES:
        data = (_HERE / name).read_bytes()
        digest.update(name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    digest.update(b"fastmath\0" + repr(sorted(FASTMATH)).encode())
    return digest.hexdigest()


def _stage_sources(root: Path, key: str) -> Path:
    """``root/<key>/halfcar_kernel_<key>``, created atomically if missing; return the package dir."""
    name = f"halfcar_kernel_{key}"
    final = root / key
    package = final / name
    if not (package / "model.py").is_file():
        root.mkdir(parents=True, exist_ok=True)
        tmp = root / f".{key}.tmp.{uuid.uuid4().hex[:12]}"
        tmp_package = tmp / name
        tmp_package.mkdir(parents=True)
        try:
            (tmp_package / "__init__.py").write_text(
                '"""Compiled-kernel copy of the HalfCarSeat model core (see kernel.py)."""\n')
            for source in SOURCES:
                (tmp_package / source).write_bytes((_HERE / source).read_bytes())
            for path in tmp_package.iterdir():
                os.utime(path, (FIXED_MTIME, FIXED_MTIME))
            try:
                os.rename(tmp, final)  # atomic; fails if another process got there first
            except OSError:
                if not (package / "model.py").is_file():
                    raise
        finally:
            if tmp.exists():
                _rmtree(tmp)
    # Never trust a folder whose contents do not match its name (edited, truncated, ...).
    for source in SOURCES:
        if (package / source).read_bytes() != (_HERE / source).read_bytes():
            raise OSError(f"kernel cache {package} does not match its sources")
    return package


def _rmtree(path: Path) -> None:
    import shutil
    shutil.rmtree(path, ignore_errors=True)


def _import_staged(package: Path):
    """Import ``package`` (a staged copy of the core) and return its ``model`` module."""
    name = package.name
    if name + ".model" in sys.modules:
        return sys.modules[name + ".model"]
    spec = importlib.util.spec_from_file_location(
        name, package / "__init__.py", submodule_search_locations=[str(package)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return importlib.import_module(name + ".model")


def _signatures(numba):
    """The one signature compiled of each of :data:`FUNCTIONS`: :func:`model.integrate` (y, m,
    p, the road samples, h, n), :func:`model.road_samples`, :func:`model.start` (the initial
    sample) and :func:`model.metric_values` (the metric outputs), the last three a few
    microseconds each in Python. Tables are ``array.array("d")`` (numba reads them through the
    buffer protocol, no numpy array is needed on the pure-Python path)."""
    f8, i8, tup = numba.float64, numba.int64, numba.types.UniTuple
    table = numba.typeof(model.NO_TABLE)
    y, m = tup(f8, len(model.STATE_NAMES)), tup(f8, len(model.METRIC_SLOT_NAMES))
    p, r = tup(f8, len(model.PARAMETER_NAMES)), tup(f8, 5)
    return {"integrate": (y, m, p, table, f8, i8),
            "road_samples": (table, i8, r, table, f8, f8, i8, i8),
            "start": (p, i8, r, table, f8, y),
            "metric_values": (m, p)}


#: The functions compiled, or as :mod:`model` has them.
FUNCTIONS = ("integrate", "road_samples", "start", "metric_values")
#: numba's fast-math flags for the kernel: none. {"contract"} (LLVM fuses a multiplication
#: and an addition into one FMA, one rounding instead of two) takes a quarter off the 3 s
#: evaluation (measured 0.20 -> 0.15 ms), but moves the results by about 1e-15 from the
#: pure-Python path, which the FMU gives bit for bit (tests/fmu_src/test_fmu.py, the validator's
#: c-host-other-python); "no NaN/inf" would void the divergence check, reassociation the
#: order of the sums.
FASTMATH: set = set()


def is_cached(package: Path) -> bool:
    """Whether numba's cache in the staged ``package`` holds an index of every function."""
    folder = package / "__pycache__"
    return all(any(folder.glob(f"model.{name}-*.nbi")) for name in FUNCTIONS)


def cache_package() -> Path:
    """The staged package of these sources (created if missing), where numba caches them."""
    key = source_digest()[:16]
    return _stage_sources(cache_root(), key)


def lock_path(package: Path) -> Path:
    """The lock a process holds while it compiles the kernel of ``package`` (one per key)."""
    return package.parent.parent / f"{package.parent.name}.lock"


def _lock_free(path: Path) -> bool:
    """Whether no process holds the compile lock ``path`` (probed, not kept)."""
    import fcntl
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # closing the descriptor drops the probe's lock


def _take_lock(path: Path):
    """The compile lock ``path`` taken without waiting (an fd to close), or None if held."""
    import fcntl
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


@contextlib.contextmanager
def _quiet(numba):
    """Compile with numba's pedantic IR-assumption check silent: it warns, in the host's
    stderr, about the variables of a loop its inliner copied (``model._steps``)."""
    category = getattr(getattr(numba, "errors", None), "NumbaIRAssumptionWarning", None)
    with warnings.catch_warnings():
        if category is not None:  # (a numba without the check has nothing to silence)
            warnings.simplefilter("ignore", category)
        yield


def _compile(held: bool = False):
    """Resolve the active path: ``({name: function}, compiled, info)`` over :data:`FUNCTIONS`.

    ``held``: the caller holds the compile lock already (:func:`compile_now`)."""
    pure = {name: getattr(model, name) for name in FUNCTIONS}
    if not _jit.HAVE_NUMBA:
        reason = ("disabled by HALFCAR_NUMBA=0" if os.environ.get("HALFCAR_NUMBA", "1") == "0"
                  else "numba is not importable")
        return pure, False, f"pure Python ({reason})"
    try:
        import numba
    except ImportError as exc:  # pragma: no cover - _jit imported it already
        return pure, False, f"pure Python (numba import failed: {exc})"
    signatures = _signatures(numba)
    lock = None
    try:
        package = cache_package()
        if not held and not is_cached(package):
            lock = _take_lock(lock_path(package))
            if lock is None:  # another process compiles: evaluate meanwhile, switch later
                _state["pending"] = lock_path(package)
                return pure, False, (f"pure Python while another process compiles the "
                                     f"kernel into {package}")
        staged = _import_staged(package)
        # Explicit signatures: numba compiles (or loads) here, while the lock is held.
        with _quiet(numba):
            fns = {name: numba.njit(signatures[name], cache=True, fastmath=set(FASTMATH))(
                getattr(staged, name)) for name in FUNCTIONS}
        return fns, True, f"numba {numba.__version__}, cached in {package}"
    except Exception as cache_exc:  # unwritable cache, odd filesystem, ...
        try:
            with _quiet(numba):
                fns = {name: numba.njit(signatures[name], fastmath=set(FASTMATH))(pure[name])
                       for name in FUNCTIONS}
        except Exception as exc:  # pragma: no cover - compile failure
            return pure, False, f"pure Python (numba compile failed: {exc})"
        return fns, True, f"numba {numba.__version__}, not cached ({cache_exc})"
    finally:
        if lock is not None:
            os.close(lock)


#: The functions a simulation calls once per doStep or initialization, also offered as
#: ``<name>_exact`` (:func:`_exact`).
EXACT = ("integrate", "start")


def _exact(fn):
    """``fn``'s one compiled overload, called past numba's dispatcher, which types every
    argument at every call (about 2 of the 3.5 µs of a call of ``integrate`` with its 64
    floats; the machine code is the same). Its arguments must have the signature's types
    (:func:`_signatures`: a tuple of another length is refused with a TypeError, an int
    is converted). ``fn`` itself where it is not a dispatcher of one overload (pure Python)."""
    overloads = getattr(fn, "overloads", None)
    if not overloads or len(overloads) != 1:
        return fn
    entry = getattr(next(iter(overloads.values())), "entry_point", None)
    return entry if callable(entry) else fn


def _activate(fns: dict, compiled: bool, info: str) -> None:
    """Make ``fns`` (and ``advance`` over them) this module's functions."""
    advance = functools.partial(model.advance, integrate_fn=fns["integrate"],
                                samples_fn=fns["road_samples"])
    _state.update(fns, advance=advance, COMPILED=compiled, INFO=info)
    _state.update({f"{name}_exact": _exact(fns[name]) for name in EXACT})
    globals().update(_state)  # later attribute lookups bypass __getattr__


def load():
    """Resolve (once per process) and return ``advance``; also sets :data:`FUNCTIONS`,
    ``COMPILED`` and ``INFO``."""
    if not _state:
        _activate(*_compile())
    return _state["advance"]


def refresh() -> None:
    """Switch to the compiled kernel if the pure-Python path was taken only because another
    process was compiling it and that process is done (cheap otherwise: one dict lookup)."""
    pending = _state.get("pending")
    if pending is None or not _lock_free(pending):
        return
    _state.clear()
    load()


def compile_now() -> str:
    """Compile (or load) the kernel into the disk cache in this process, whose caller holds
    the compile lock already (see :func:`lock_path`); return :data:`INFO`."""
    _state.clear()
    _activate(*_compile(held=True))
    return _state["INFO"]


def __getattr__(name):
    if name in FUNCTIONS or name in ("advance", "COMPILED", "INFO") \
            or name in {f"{n}_exact" for n in EXACT}:
        load()
        return _state[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
