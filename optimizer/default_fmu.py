"""The default FMU: the one place the optimizer knows this project's own FMU (resolving an
empty ``fmu.path``, building and caching it, warming its kernel, its ride-measure switch).

The optimizer drives any FMU; a config whose ``fmu.path`` is empty means "the project's
HalfCarSeat FMU". That FMU is built from ``fmu_src`` once and kept in a per-user cache
named by the build's source key (:func:`fmu_src.build.source_key`: sources, builders,
Python environment)::

    ${HALFCAR_CACHE_DIR:-${XDG_CACHE_HOME:-~/.cache}/halfcar-fmu}/fmu-<key[:16]>/HalfCarSeat.fmu

beside the compiled kernels (:mod:`fmu_src.kernel`). It does not depend on the working
directory, and an edit of the sources gives a new build, never a stale FMU. The paper's
study itself is the embedded ``paper.toml``.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Iterable, Mapping

from .config import CampaignConfig, ConfigError
from .config import paper as paper_config
from .objective import Objective


def project_fmu_dir() -> Path:
    """The folder that holds (or will hold) the project's FMUs built from these sources."""
    from fmu_src.build import source_key
    from fmu_src.kernel import cache_root
    return cache_root() / f"fmu-{source_key()[:16]}"


def project_fmu(version: int = 2, say=None) -> Path:
    """The project's FMI ``version`` (2 or 3) FMU, built into :func:`project_fmu_dir` if it
    is not there yet. ``say(line)`` (default: print to stderr) tells what is built where."""
    from fmu_src import build as fmu_build
    say = say or _say
    folder = project_fmu_dir()
    name = fmu_build.FMU_NAME if version == 2 else fmu_build.FMI3_FMU_NAME
    target = folder / name
    if target.is_file():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    import fcntl
    # One build per machine: a second process waits for the first and takes its FMU.
    with open(folder / ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not target.is_file():
            say(f"building the project's FMU (once for these sources, a few seconds): {target}")
            t0 = time.monotonic()
            (fmu_build.build if version == 2 else fmu_build.build_fmi3)(folder)
            say(f"built in {time.monotonic() - t0:.0f} s")
    return target


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def kernel_warmup(fmu_path: str | Path, say=None):
    """Start compiling the numba kernel of ``fmu_path`` in a background process if it is one
    of this project's FMUs (its ``halfcar_core`` kernel sources are ``fmu_src``'s) and the
    kernel is not cached on this machine yet; say so. Returns the process, or None.

    The process holds the compile lock from before it starts, so the study's workers run
    the pure-Python path (the same results, bit for bit) until it is done and then switch
    (:mod:`fmu_src.kernel`), instead of each compiling the kernel during an evaluation.
    """
    import subprocess
    import zipfile
    from fmu_src import _jit, kernel
    if not _jit.HAVE_NUMBA or os.environ.get("HALFCAR_NUMBA", "1") == "0":  # workers: pure
        return None
    try:
        with zipfile.ZipFile(fmu_path) as z:
            if any(z.read(f"resources/halfcar_core/{name}") != (kernel._HERE / name).read_bytes()
                   for name in kernel.SOURCES):
                return None
        package = kernel.cache_package()
        if kernel.is_cached(package):
            return None
        lock = kernel._take_lock(kernel.lock_path(package))
    except (OSError, KeyError, zipfile.BadZipFile):  # not ours, or no writable cache
        return None
    if lock is None:  # another process compiles it already
        return None
    try:
        (say or _say)(f"compiling the kernel once for this machine (about 10 s; evaluations "
                      f"run in pure Python meanwhile, same results): {package}")
        root = str(Path(__file__).resolve().parents[1])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
        # Its own process group: a Ctrl-C of the study does not interrupt it with a
        # traceback; it finishes the cache (a few seconds) and exits, releasing the lock.
        return subprocess.Popen([sys.executable, "-c",
                                 "from fmu_src import kernel; kernel.compile_now()"],
                                pass_fds=[lock], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                process_group=0)
    finally:
        os.close(lock)


def resolve_fmu(cfg: CampaignConfig) -> Path:
    """The FMU file ``cfg`` names, as an absolute path; the default FMU is built if missing."""
    if cfg.fmu.path:
        path = Path(cfg.fmu.path)
        if not path.exists():
            raise ConfigError(f"fmu.path = {cfg.fmu.path!r} does not exist")
        return path.resolve()
    return Path(os.path.abspath(project_fmu()))


def paper_objective() -> Objective:
    """Paper eq. 12 with the squared-penalty approach, as ``paper.toml`` declares it."""
    return paper_config().objective


def output_switches() -> tuple:
    """The project's FMU's speed switch for the plant (:class:`~optimizer.plant.OutputSwitch`):
    ``ride_measures = 0`` leaves the ISO 2631-1 and road-holding measures uncomputed (they
    read 0) and every other output bit for bit as it is, in about a quarter less time. The
    plant sets it only on an FMU that declares that parameter and those outputs."""
    from fmu_src.model import RIDE_MEASURE_NAMES
    from .plant import OutputSwitch
    return (OutputSwitch("ride_measures", 0, frozenset(RIDE_MEASURE_NAMES)),)


def check_ride_measures(cfg: CampaignConfig) -> None:
    """:class:`ConfigError` if a setting of ``cfg`` (``[fmu.parameters]``, or a scenario's
    parameters over them) has ``ride_measures = 0`` and a measure of the config reads one of the
    outputs that the FMU then does not compute (they read 0, not a value to optimize)."""
    from fmu_src.model import RIDE_MEASURE_NAMES
    skipped = set(RIDE_MEASURE_NAMES)
    read = [m.name for m in cfg.measures if m.output in skipped or m.running_output in skipped]
    if not read:
        return
    settings = [(f"scenarios.{sc.name}.parameters" if "ride_measures" in sc.parameters
                 else "fmu.parameters", {**cfg.fmu.parameters, **sc.parameters})
                for sc in cfg.scenarios] or [("fmu.parameters", cfg.fmu.parameters)]
    for where, params in settings:
        value = params.get("ride_measures", 1)
        if not isinstance(value, str) and value == 0:
            raise ConfigError(f"{where}.ride_measures = 0 leaves {', '.join(read)} uncomputed "
                              f"(the FMU reads 0 there): set ride_measures = 1 or drop them")


#: The project's FMU's dynamic tire forces (``fmu_src.model.TIRE_FORCE_NAMES``, named here so
#: that a figure without them does not import the model core and numba).
TIRE_FORCES = ("F_tire_f", "F_tire_r")


def lift_off_levels(cfg: CampaignConfig, scenario: str, designs: Mapping[str, Mapping[str, float]],
                    outputs: Iterable[str]) -> dict[str, dict[str, float]]:
    """Where each design's wheels leave the ground, in those of ``outputs`` that show it:
    ``{output: {design label: level}}`` (without designs, ``{output: {}}`` still names the
    outputs that have one). The project's FMU declares ``F_tire_f`` and ``F_tire_r`` as the
    dynamic tire forces (compression positive, the total being the static load plus them),
    so a wheel lifts off where its dynamic force reaches minus its static load; that load is
    the model core's (:func:`fmu_src.model.static_loads`) for the parameters the run set in
    ``scenario`` (``[fmu.parameters]``, the scenario's over them, then the design's).
    Another FMU's static load is not known: ``{}``."""
    shown = [name for name in TIRE_FORCES if name in set(outputs)]
    if cfg.fmu.path or not shown:
        return {}
    from fmu_src.model import TIRE_FORCE_NAMES, parameter_tuple, static_loads
    fixed = dict(cfg.fmu.parameters)
    for s in cfg.scenarios:
        if s.name == scenario:
            fixed.update(s.parameters)
    out: dict[str, dict[str, float]] = {name: {} for name in shown}
    for label, design in designs.items():
        values = {k: v for k, v in {**fixed, **design}.items() if not isinstance(v, str)}
        for name, load in zip(TIRE_FORCE_NAMES, static_loads(parameter_tuple(values))):
            if name in out:
                out[name][label] = -float(load)
    return out
