"""Build ``HalfCarSeat.fmu`` with pythonfmu from the slave and a copy of the model core."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
#: Modules of the model core that travel inside the FMU (as package ``halfcar_core``).
CORE_MODULES = ("_jit.py", "binary.py", "cosim.py", "kernel.py", "model.py", "road.py",
                "variables.py", "iso2631.py", "iso8608.py")
CORE_PACKAGE = "halfcar_core"
FMU_NAME = "HalfCarSeat.fmu"
#: The FMI 3.0 Model Exchange + Co-Simulation FMU (slave module ``HalfCarSeat_fmi3``).
FMI3_FMU_NAME = "HalfCarSeat_fmi3.fmu"
FMI3_SLAVE = "HalfCarSeat_fmi3.py"
DEFAULT_OUT = Path("build")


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


def _build(builder, slave: str, name: str, out: Path | str) -> Path:
    """Stage ``slave`` with the core, build it with ``builder`` and move it to ``out/name``.

    The FMU is written beside its final name and renamed into place, so a failed build
    never leaves a half-written FMU.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / name
    with tempfile.TemporaryDirectory(prefix="halfcar_stage_") as tmp:
        tmp = Path(tmp)
        (tmp / "src").mkdir()
        (tmp / "dist").mkdir()
        script = stage(tmp / "src", slave)
        partial = builder.build_FMU(script, dest=tmp / "dist",
                                    project_files=[script.parent / CORE_PACKAGE])
        shutil.move(str(partial), str(target.with_suffix(".fmu.part")))
    target.with_suffix(".fmu.part").replace(target)
    return target


def build(out: Path | str = DEFAULT_OUT) -> Path:
    """Build the FMI 2.0 co-simulation FMU (pythonfmu) into ``out``; return its path."""
    from pythonfmu import FmuBuilder
    return _build(FmuBuilder, "HalfCarSeat.py", FMU_NAME, out)


def build_fmi3(out: Path | str = DEFAULT_OUT) -> Path:
    """Build the FMI 3.0 Model Exchange + Co-Simulation FMU (pythonfmu3) into ``out``.

    Same core (``halfcar_core``) and variable table as :func:`build`; the slave module is
    ``HalfCarSeat_fmi3`` so that both FMUs can be loaded into one interpreter. The model
    identifier stays ``HalfCarSeat`` (binary ``binaries/x86_64-linux/HalfCarSeat.so``).
    """
    from pythonfmu3 import FmuBuilder as Fmu3Builder
    return _build(Fmu3Builder, FMI3_SLAVE, FMI3_FMU_NAME, out)
