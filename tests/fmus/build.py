"""Build the test FMUs of this folder by name (``build_named``): ``<name>/<name>.c`` +
``modelDescription.xml`` compiled with the system C compiler (``build``), a variant of one of
them with a changed modelDescription.xml (``VARIANTS``), ``<Name>.py`` built by pythonfmu
(``build_python``).

Each C FMU's C file defines the FMI functions its model needs; every other function of the
FMI version's standard header gets a stub that returns ``Error`` (fmpy loads every
function of the interface, used or not), generated here from the header's typedefs. The
headers are the standard's, as fmpy ships them (``fmpy/c-code``).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

HERE = Path(__file__).parent

#: ``typedef <return type> fmi2XyzTYPE(<parameters>);`` in the standard's headers.
_TYPEDEF = re.compile(r"typedef\s+([\w\s\*]+?)\s*\b(fmi[23]\w+)TYPE\s*\(([^;]*?)\)\s*;", re.S)


def headers() -> Path:
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def _named(params: str) -> str:
    """The parameter list with a name given to each unnamed parameter."""
    if params.strip() == "void":
        return "void"
    out = []
    for i, p in enumerate(" ".join(params.split()).split(",")):
        p = p.strip()
        words = re.sub(r"[\*\[\]]|\bconst\b", " ", p).split()
        if len(words) == 1:  # a type alone (fmi2Byte[]): name it
            p = p.replace("[]", f" arg{i}[]") if "[]" in p else f"{p} arg{i}"
        out.append(p)
    return ", ".join(out)


def stubs(version: int, defined: set[str]) -> str:
    """C definitions of the FMI ``version`` functions not in ``defined``."""
    text = (headers() / f"fmi{version}FunctionTypes.h").read_text()
    lines = [f'#include "fmi{version}Functions.h"', "#include <stddef.h>", ""]
    for ret, name, params in _TYPEDEF.findall(text):
        ret = " ".join(ret.split())
        if name in defined:
            continue
        value = {"void": "", f"fmi{version}Status": f" fmi{version}Error"}.get(ret, " NULL")
        body = "" if ret == "void" else f"return{value};"
        lines.append(f"{ret} {name}({_named(params)}) {{ {body} }}")
    # every parameter of a stub is unused
    return "#pragma GCC diagnostic ignored \"-Wunused-parameter\"\n" + "\n".join(lines) + "\n"


def _run(cmd: list[str], name: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed for {name}: {proc.stderr[-2000:]}")
    return proc.stdout


def build(name: str, out: Path, description: str | None = None) -> Path:
    """``out/<name>.fmu`` compiled from ``<name>/`` with the system C compiler;
    ``description``: another modelDescription.xml text (a variant of the same model)."""
    src = HERE / name
    xml = description or (src / "modelDescription.xml").read_text()
    version = 3 if 'fmiVersion="3.0"' in xml else 2
    identifier = re.search(r'modelIdentifier="(\w+)"', xml).group(1)
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) to build the test FMUs")
    work = out / f"{name}_build"
    work.mkdir(parents=True, exist_ok=True)
    flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC", f"-I{headers()}"]
    model = work / f"{name}.o"
    _run([cc, *flags, "-c", "-o", str(model), str(src / f"{name}.c")], name)
    symbols = _run(["nm", "-g", "--defined-only", str(model)], name).split()
    (work / "stubs.c").write_text(stubs(version, {s for s in symbols if s.startswith("fmi")}))
    platform = "linux64" if version == 2 else "x86_64-linux"
    binary = work / "binaries" / platform / f"{identifier}.so"
    binary.parent.mkdir(parents=True, exist_ok=True)
    _run([cc, *flags, "-shared", "-o", str(binary), str(model), str(work / "stubs.c"), "-lm"],
         name)
    fmu = out / f"{name}.fmu"
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(binary, f"binaries/{platform}/{identifier}.so")
        z.write(src / f"{name}.c", f"sources/{name}.c")
    return fmu


def build_python(name: str, out: Path) -> Path:
    """``out/<name>.fmu`` (FMI 2.0 co-simulation) built by pythonfmu from ``<name>.py``."""
    from pythonfmu import FmuBuilder
    # pythonfmu imports the script from a folder it puts on sys.path: a copy of its own, so
    # that this folder (build.py) does not land on the test session's path.
    src = out / f"{name}_src"
    src.mkdir(parents=True, exist_ok=True)
    shutil.copy2(HERE / f"{name}.py", src)
    return Path(FmuBuilder.build_FMU(src / f"{name}.py", dest=out))


#: name -> (C FMU it is built from, text of its modelDescription.xml, the text that replaces it).
VARIANTS = {
    # typed with a default stop time of 1e8 s (1e11 internal steps): never ends
    "typed_endless": ("typed", 'stopTime="10"', 'stopTime="1e8"'),
    # adaptive asked 1e-14 over steps of 3 s: one such doStep is too much work for its solver
    "adaptive_strict": ("adaptive", 'tolerance="1e-9" stepSize="0.01"',
                        'tolerance="1e-14" stepSize="3"'),
}


def names() -> list[str]:
    """Every test FMU ``build_named`` builds: the C folders, their variants, the scripts."""
    c = sorted(p.name for p in HERE.iterdir() if (p / "modelDescription.xml").is_file())
    python = sorted(p.stem for p in HERE.glob("*.py") if p.stem[0].isupper())
    return [*c, *VARIANTS, *python]


def build_named(name: str, out: Path) -> Path:
    """``out/<name>.fmu``, the test FMU ``name`` (one of ``names()``); a variant goes into
    ``out/<name>/`` under its source's name."""
    if name in VARIANTS:
        source, old, new = VARIANTS[name]
        xml = (HERE / source / "modelDescription.xml").read_text()
        if old not in xml:
            raise RuntimeError(f"{source}/modelDescription.xml has no {old} for {name}")
        return build(source, out / name, xml.replace(old, new))
    if (HERE / name / "modelDescription.xml").is_file():
        return build(name, out)
    if (HERE / f"{name}.py").is_file() and name[0].isupper():
        return build_python(name, out)
    raise KeyError(f"no test FMU {name!r} in {HERE} (there are {', '.join(names())})")


if __name__ == "__main__":  # python tests/fmus/build.py OUT_DIR: every FMU of this folder
    import sys
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/fmus/build.py OUT_DIR")
    for fmu_name in names():
        print(build_named(fmu_name, Path(sys.argv[1])))
