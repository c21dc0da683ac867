"""Build the FMUs with pythonfmu / pythonfmu3 from the slaves and a copy of the model core.

pythonfmu's FMU is then finished here (:func:`finish`): its Linux binary is replaced by the
native shim of :mod:`shim` (so that the FMU loads in hosts that are not Python processes),
and the archive is made reproducible: the GUID / instantiation token is derived from the
content, ``generationDateAndTime`` is dropped (or taken from ``SOURCE_DATE_EPOCH``), and
the zip has sorted entries with fixed timestamps and permissions. The same sources and
build environment give byte-identical FMUs.
"""
from __future__ import annotations

import hashlib
import io
import os
import re
import shutil
import sys
import tempfile
import time
import uuid
import zipfile
from pathlib import Path
from typing import Optional

from . import shim

HERE = Path(__file__).parent
#: Modules of the model core that travel inside the FMU (as package ``halfcar_core``).
CORE_MODULES = ("_jit.py", "pythonfmu_fixes.py", "cosim.py", "kernel.py", "model.py",
                "model_description.py", "road.py", "slave.py", "variables.py", "iso2631.py",
                "iso8608.py")
CORE_PACKAGE = "halfcar_core"
FMU_NAME = "HalfCarSeat.fmu"
#: The FMI 3.0 Model Exchange + Co-Simulation FMU (slave module ``HalfCarSeat_fmi3``).
FMI3_FMU_NAME = "HalfCarSeat_fmi3.fmu"
FMI3_SLAVE = "HalfCarSeat_fmi3.py"
DEFAULT_OUT = Path("build")
#: Linux binary folder of each FMI version.
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
#: Namespace of the content-derived GUIDs (any fixed UUID; this one names the project).
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "halfcar-pso/HalfCarSeat")
_TOKEN = {2: "guid", 3: "instantiationToken"}
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # the earliest time a zip can hold: fixed, so builds compare


def stage(directory: Path, slave: str = "HalfCarSeat.py") -> Path:
    """Lay out the slave script beside the ``halfcar_core`` package; return the script path."""
    core = directory / CORE_PACKAGE
    core.mkdir()
    (core / "__init__.py").write_text('"""Model core of the HalfCarSeat FMU (copied from fmu_src)."""\n')
    for name in CORE_MODULES:
        shutil.copy2(HERE / name, core / name)
    script = directory / slave
    shutil.copy2(HERE / slave, script)
    return script


def _build(builder, slave: str, name: str, out: Path | str, version: int) -> Path:
    """Stage ``slave`` with the core, build it with ``builder``, finish it into ``out/name``.

    The FMU is written beside its final name and renamed into place, so a failed build
    never leaves a half-written FMU.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / name
    part = target.with_suffix(".fmu.part")
    with tempfile.TemporaryDirectory(prefix="halfcar_stage_") as tmp:
        tmp = Path(tmp)
        (tmp / "src").mkdir()
        (tmp / "dist").mkdir()
        script = stage(tmp / "src", slave)
        partial = builder.build_FMU(script, dest=tmp / "dist",
                                    project_files=[script.parent / CORE_PACKAGE])
        _forget_staged_modules(tmp)
        note = finish(Path(partial), part, version, tmp)
    part.replace(target)
    if note:
        print(f"{target}: {note}", file=sys.stderr)
    return target


def _forget_staged_modules(staging: Path) -> None:
    """Drop the modules the builder imported from the staging folder (the slave and
    ``halfcar_core``): an FMU later loaded into this process must import its own copy, not
    find stale modules whose files are deleted with the folder."""
    root = str(staging.resolve())
    for name, module in list(sys.modules.items()):
        path = getattr(module, "__file__", None) or ""
        if path and str(Path(path).resolve()).startswith(root):
            del sys.modules[name]


def finish(fmu: Path, out: Path, version: int, workdir: Path) -> Optional[str]:
    """Write the pythonfmu (``version`` 2) or pythonfmu3 (3) FMU ``fmu`` as ``out`` with the
    native shim and reproducible metadata. Any pythonfmu FMU can be finished so.

    Returns None, or one line saying what could not be done (no C compiler: the FMU keeps
    pythonfmu's binary and loads only in Python hosts).
    """
    with zipfile.ZipFile(fmu) as z:
        # No sources/: pythonfmu3 ships its C++ library's, which build a binary without the
        # shim (and without the buildDescription.xml FMI 3.0 asks of an FMU with sources);
        # the FMU is built from this project (python -m fmu_src build).
        files = {i.filename: z.read(i) for i in z.infolist()
                 if not i.is_dir() and not i.filename.startswith("sources/")}
    note = None
    identifier = re.search(rb'modelIdentifier="([^"]+)"', files["modelDescription.xml"]).group(1).decode()
    binary = f"binaries/{PLATFORM[version]}/{identifier}.so"
    if binary not in files:
        note = f"no {binary} in pythonfmu's FMU: native hosts not supported on this platform"
    else:
        try:
            compiled = shim.compile_shim(version, workdir / "shim.so").read_bytes()
        except shim.ShimError as exc:
            note = f"{exc}: the FMU keeps pythonfmu's binary and loads in Python hosts only"
        else:
            files[f"binaries/{PLATFORM[version]}/{shim.INNER_NAME}"] = files[binary]
            files[binary] = compiled
            files[f"resources/{shim.RECORD_NAME}"] = shim.record(version).encode()
    files["modelDescription.xml"] = _stable_description(files, version)
    _write_zip(files, out)
    return note


def _stable_description(files: dict[str, bytes], version: int) -> bytes:
    """modelDescription.xml with a content-derived token and no build clock."""
    xml = files["modelDescription.xml"].decode("utf-8")
    stamp = os.environ.get("SOURCE_DATE_EPOCH")
    when = (f' generationDateAndTime="{time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(int(stamp)))}"'
            if stamp else "")
    xml = re.sub(r' generationDateAndTime="[^"]*"', when, xml, count=1)
    attr = _TOKEN[version]
    blank = re.sub(rf' {attr}="[^"]*"', f' {attr}=""', xml, count=1)
    digest = hashlib.sha256(blank.encode("utf-8"))
    for name in sorted(files):
        if name != "modelDescription.xml":
            digest.update(name.encode("utf-8") + b"\0" + hashlib.sha256(files[name]).digest())
    token = "{" + str(uuid.uuid5(GUID_NAMESPACE, digest.hexdigest())) + "}"
    return blank.replace(f' {attr}=""', f' {attr}="{token}"', 1).encode("utf-8")


def _write_zip(files: dict[str, bytes], out: Path) -> None:
    """A zip that depends on nothing but ``files``: sorted, fixed times and modes."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so that the modes below are read
            mode = 0o755 if name.startswith("binaries/") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            z.writestr(info, files[name])
    out.write_bytes(buffer.getvalue())


def source_key() -> str:
    """SHA-256 (hex) of everything an FMU built here depends on: the sources it is built
    from (core, slaves, build and shim code, native C sources), the Python environment the
    shim records, the builders' versions and ``SOURCE_DATE_EPOCH``. Equal keys, equal FMUs:
    the key names a cached build (:func:`optimizer.default_fmu.project_fmu`)."""
    from importlib.metadata import PackageNotFoundError, version
    digest = hashlib.sha256()
    files = [HERE / n for n in (*CORE_MODULES, "HalfCarSeat.py", FMI3_SLAVE, "build.py",
                                "shim.py")] + sorted(shim.NATIVE.glob("*.[ch]"))
    for path in files:
        data = path.read_bytes()
        digest.update(path.name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    for v in (2, 3):
        digest.update(shim.record(v).encode())
    for pkg in ("pythonfmu", "pythonfmu3"):
        try:
            digest.update(f"{pkg}={version(pkg)}\0".encode())
        except PackageNotFoundError:
            digest.update(f"{pkg}=\0".encode())
    digest.update(f"SOURCE_DATE_EPOCH={os.environ.get('SOURCE_DATE_EPOCH', '')}".encode())
    return digest.hexdigest()


def build(out: Path | str = DEFAULT_OUT) -> Path:
    """Build the FMI 2.0 co-simulation FMU (pythonfmu) into ``out``; return its path."""
    from pythonfmu import FmuBuilder
    return _build(FmuBuilder, "HalfCarSeat.py", FMU_NAME, out, 2)


def build_fmi3(out: Path | str = DEFAULT_OUT) -> Path:
    """Build the FMI 3.0 Model Exchange + Co-Simulation FMU (pythonfmu3) into ``out``.

    Same core (``halfcar_core``) and variable table as :func:`build`; the slave module is
    ``HalfCarSeat_fmi3`` so that both FMUs can be loaded into one interpreter. The model
    identifier stays ``HalfCarSeat`` (binary ``binaries/x86_64-linux/HalfCarSeat.so``).
    """
    from pythonfmu3 import FmuBuilder as Fmu3Builder
    return _build(Fmu3Builder, FMI3_SLAVE, FMI3_FMU_NAME, out, 3)
