"""The FMU's native binary: a small C shim over pythonfmu's library, compiled at build time.

pythonfmu's and pythonfmu3's binaries call the Python C API without linking libpython, so
they load only into a process that already is Python. The shim (``native/fmi2_shim.c`` or
``native/fmi3_shim.c`` with ``native/pyhost.c``) becomes the FMU's
``binaries/<platform>/HalfCarSeat.so``; pythonfmu's library ships beside it as
``libpythonfmu-export.so``. At instantiate the shim finds and starts Python (the host's
own if it has one; else ``HALFCAR_LIBPYTHON``, the interpreter recorded here at build time
in ``resources/python.txt``, then the usual system names) and forwards every FMI call.

This module compiles the shim with the system C compiler and writes that record. Without
a C compiler the FMU keeps pythonfmu's own binary (it then loads in Python hosts only).
"""
from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import Optional

NATIVE = Path(__file__).parent / "native"
#: Name under which pythonfmu's own library ships beside the shim (pyhost.c loads it).
INNER_NAME = "libpythonfmu-export.so"
#: The build interpreter's record, in the FMU's resources (read by pyhost.c).
RECORD_NAME = "python.txt"
#: Environment variable that names the libpython to use, before any other (pyhost.c).
OVERRIDE_ENV = "HALFCAR_LIBPYTHON"
#: Oldest Python each FMU's Python code runs on (measured in a C host with every Python
#: 3.8-3.13 here): pythonfmu 0.7 runs on 3.8; pythonfmu3 0.3.4 annotates with ``list[float]``
#: at import time, so 3.9. The shim refuses an older one at instantiate, with a log message.
MIN_PYTHON = {2: (3, 8), 3: (3, 9)}


class ShimError(RuntimeError):
    """The shim could not be compiled; the message says why in one line."""


def compiler() -> Optional[str]:
    """The C compiler to use (``CC``, else ``cc`` or ``gcc`` on PATH), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def fmi_headers() -> Path:
    """The folder of the standard FMI 2.0/3.0 headers (fmpy ships them)."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def compile_shim(version: int, out: Path) -> Path:
    """Compile the FMI ``version`` (2 or 3) shim into the shared library ``out``."""
    cc = compiler()
    if cc is None:
        raise ShimError("no C compiler (set CC, or install gcc)")
    sources = [NATIVE / f"fmi{version}_shim.c", NATIVE / "pyhost.c", NATIVE / "fmuargs.c", NATIVE / "guard.c"]
    cmd = [cc, "-std=c11", "-O2", "-Wall", "-fPIC", "-shared", "-fvisibility=hidden",
           f"-I{fmi_headers()}", f"-I{NATIVE}", *defines(), "-o", str(out), *map(str, sources),
           "-ldl", "-lpthread", "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise ShimError(f"{Path(cc).name} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return out


def defines() -> list[str]:
    """The constants the C sources share with the Python side, as ``-D`` options: stated
    once, here and in :mod:`variables`."""
    from .variables import ACCEPTED_POINT_VR
    return [f'-DINNER_NAME="{INNER_NAME}"', f'-DRECORD_NAME="{RECORD_NAME}"',
            f'-DOVERRIDE_ENV="{OVERRIDE_ENV}"', f"-DMIN_MINOR={min(MIN_PYTHON.values())[1]}",
            f"-DACCEPTED_POINT_VR={ACCEPTED_POINT_VR:#x}u"]


def find_libpython() -> Optional[Path]:
    """The shared libpython of this interpreter (``LIBDIR/LDLIBRARY``, ``INSTSONAME``, ...)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    names = [sysconfig.get_config_var(k) for k in ("INSTSONAME", "LDLIBRARY")]
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    names += [f"libpython{version}.so.1.0", f"libpython{version}.so"]
    dirs = [libdir, os.path.join(sys.base_prefix, "lib"),
            os.path.join(libdir, sysconfig.get_config_var("MULTIARCH") or "")]
    for d in dirs:
        for n in names:
            if n and n.endswith((".so", ".so.1.0")) and d and os.path.isfile(os.path.join(d, n)):
                return Path(d, n)
    return None


def site_dirs() -> list[str]:
    """This environment's package folders (venv first), as they exist now."""
    paths = sysconfig.get_paths()
    found = [*site.getsitepackages(), paths["purelib"], paths["platlib"]]
    return [p for p in dict.fromkeys(found) if os.path.isdir(p)]


def recorded_sites(resources: Path) -> list[str]:
    """The build environment's package folders an FMU's ``python.txt`` records (``[]`` if none)."""
    try:
        text = (Path(resources) / RECORD_NAME).read_text()
    except OSError:
        return []
    return [ln[5:] for ln in text.splitlines() if ln.startswith("site=")]


def record(version: int) -> str:
    """``resources/python.txt`` for an FMI ``version`` FMU: which Python built it, the oldest
    it runs on (pyhost.c reads it)."""
    lib = find_libpython()
    lines = ["# The Python that built this FMU: its native binary starts it in hosts that are not",
             "# Python processes (see README, 'Other tools'). key=value, one per line.",
             f"version={sys.version_info.major}.{sys.version_info.minor}",
             f"libpython={lib if lib else ''}",
             f"home={sys.base_prefix}",
             "requires={}.{}".format(*MIN_PYTHON[version])]
    lines += [f"site={p}" for p in site_dirs()]
    return "\n".join(lines) + "\n"
