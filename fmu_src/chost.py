"""The native FMI host of the validation (``native/host.c``): compile it, run it, read it.

The host is a C program that does not link libpython. It runs with an empty environment
(as ``env -i`` does: no ``LD_PRELOAD``, no ``PYTHONHOME``, no ``PATH``), so what it shows is
what a Modelica tool or a co-simulation engine written in C sees. Only an explicitly given
variable (``HALFCAR_LIBPYTHON`` to choose another Python) is passed.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from . import shim

SOURCE = shim.NATIVE / "host.c"
#: The FMU's log line that names the integration path (``cosim.kernel_note``).
KERNEL_LINE = re.compile(r"kernel: (.*)")


class HostError(RuntimeError):
    """The host could not be compiled; the message says why in one line."""


@dataclass
class HostRun:
    """One run of the host: exit status, what it printed, the FMU's log."""
    returncode: int
    values: dict = field(default_factory=dict)  # (label, index) -> tuple of floats
    log: str = ""
    stdout: str = ""

    @property
    def kernel(self) -> str:
        """The integration path the FMU reported (first instance), or ''."""
        match = KERNEL_LINE.search(self.log)
        return match.group(1).strip() if match else ""

    def tail(self, n: int = 400) -> str:
        return self.log.strip()[-n:]


def compile_host(out: Path) -> Path:
    """Compile ``native/host.c`` into the executable ``out``."""
    cc = shim.compiler()
    if cc is None:
        raise HostError("no C compiler (set CC, or install gcc)")
    cmd = [cc, "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{shim.fmi_headers()}",
           "-o", str(out), str(SOURCE), "-ldl", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise HostError(f"cc failed: {proc.stderr.strip()[-400:]}")
    return out


def resource_location(version: int, resources: Path) -> str:
    """What instantiate takes: FMI 2.0 a ``file://`` URI, FMI 3.0 a path ending in ``/``."""
    resources = resources.resolve()
    return resources.as_uri() if version == 2 else str(resources) + os.sep


def spec(version: int, binary: Path, resources: Path, token: str, vr: dict) -> str:
    """The host's description of one half-car FMU for its ``cs`` and ``me-*`` modes."""
    refs = [vr[n] for n in ("a_p_absmax", "a_v_absmax", "k_p", "a_p", "a_v")]
    return ",".join([str(version), str(binary), resource_location(version, resources), token,
                     *map(str, refs)])


def outputs_spec(version: int, binary: Path, resources: Path, token: str, stop: float,
                 steps: int, vrs: list[int], tolerance: Optional[float] = None) -> str:
    """The host's description of any co-simulation FMU for its ``outputs`` mode
    (``tolerance``: handed to the FMU at set-up; None: undefined)."""
    return ",".join([str(version), str(binary), resource_location(version, resources), token,
                     repr(stop), str(steps), ";".join(map(str, vrs)), repr(tolerance or 0.0)])


def refusals_spec(version: int, binary: Path, resources: Path, token: str, vr: dict,
                  road_file: str) -> str:
    """The host's description of one half-car FMU for its ``refusals`` mode: the value
    references of ``V``, ``dt``, ``road``, ``road_file`` and the (missing) road file to set."""
    if "," in road_file:
        raise ValueError(f"road_file {road_file!r}: the host's SPEC cannot hold a comma")
    refs = [vr[n] for n in ("V", "dt", "road", "road_file")]
    return ",".join([str(version), str(binary), resource_location(version, resources), token,
                     *map(str, refs), road_file])


def run(exe: Path, mode: str, specs: list[str], env: Optional[dict] = None,
        cwd: Optional[Path] = None, timeout: float = 300) -> HostRun:
    """Run the host with exactly ``env`` (default: empty) and parse what it printed."""
    proc = subprocess.run([str(exe), mode, *specs], capture_output=True, text=True,
                          env=dict(env or {}), timeout=timeout, cwd=cwd)
    values = {}
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1].lstrip("-").isdigit():
            values[(parts[0], int(parts[1]))] = tuple(float(p) for p in parts[2:])
        elif len(parts) == 4 and parts[0] == "seconds":
            values[(f"seconds_{parts[1]}", int(parts[2]))] = (float(parts[3]),)
    return HostRun(proc.returncode, values, proc.stderr, proc.stdout)


@dataclass(frozen=True)
class OtherPython:
    """Another Python 3 installation: its ``X.Y``, its shared libpython, its executable."""
    version: str
    libpython: Path
    executable: Path

    @property
    def version_info(self) -> tuple[int, int]:
        return tuple(map(int, self.version.split(".")))


def other_pythons() -> list[OtherPython]:
    """Other Python 3 installations on this machine with a shared libpython.

    Looks for ``python3.X`` commands on PATH and pyenv's versions folder; the interpreter
    running this code is left out.
    """
    found: dict[str, OtherPython] = {}
    candidates = [shutil.which(f"python3.{m}") for m in range(6, 15)]
    pyenv_root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    if pyenv_root.is_dir():
        candidates += [str(p) for p in sorted(pyenv_root.glob("3.*/bin/python3"))]
    probe = ("import sys, sysconfig, os; d = sysconfig.get_config_var('LIBDIR') or ''; "
             "n = sysconfig.get_config_var('INSTSONAME') or ''; "
             "print('%d.%d' % sys.version_info[:2], os.path.join(d, n))")
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    for exe in filter(None, candidates):
        try:
            proc = subprocess.run([exe, "-c", probe], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        parts = proc.stdout.split()
        if proc.returncode != 0 or len(parts) != 2 or parts[0] == mine or parts[0] in found:
            continue
        lib = Path(parts[1])
        if lib.is_file() and lib.name.startswith("libpython"):
            found[parts[0]] = OtherPython(parts[0], lib, Path(exe))
    return sorted(found.values(), key=lambda p: p.version_info)
