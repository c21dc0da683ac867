"""SSP 1.0 (System Structure and Parameterization, Modelica Association) for any FMU.

Parameter sets (``.ssv``) name the FMU's variables in SSP's types (Real, Integer, Boolean,
String, Binary; an Enumeration as the Integer FMI sets) with the units the modelDescription
declares, defined as SSP ``Unit`` elements from its ``UnitDefinitions``. A system package (``.ssp``)
holds a ``SystemStructure.ssd`` with the FMU as its one component, the parameter sets bound
to it (the fixed values, then the design: a later binding wins) and the run's stop time as
the default experiment; the plant's communication step, which SSP 1.0 has no element for,
is the ``FixedStepMaster`` annotation OMSimulator reads.

fmpy reads SSP but writes none, so the writer is here (``xml.etree``); files are read with
fmpy's :func:`fmpy.ssp.ssd.read_ssv` (schema-validated), and a parameter set read as a design
is checked against the FMU: every refusal is one line naming the file and the element.
"""
from __future__ import annotations

import io
import math
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping
from xml.etree import ElementTree as ET

from .atomic import atomic_write
from .config import ConfigError
from .fmi import BINARY_TYPES, BOOLEAN_TYPES, FLOAT_TYPES, INTEGER_TYPES, STRING_TYPES

SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: OMSimulator's annotations (where it reads a fixed communication step).
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
for _prefix, _uri in (("ssc", SSC), ("ssd", SSD), ("ssv", SSV), ("oms", OMS)):
    ET.register_namespace(_prefix, _uri)

#: The one component of a system package, and where its files lie in the archive.
COMPONENT = "model"
RESOURCES = "resources"
#: SSP's base-unit exponents, in the order of its BaseUnit attributes.
EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
#: Largest parameter set read (kilobytes in practice; a bigger one is not a parameter set).
SSV_MAX = 16 << 20


class SspError(ConfigError):
    """A parameter set cannot be read as a design of the FMU (one line: file and element)."""


@dataclass(frozen=True)
class Unit:
    """An FMI/SSP unit: SI base-unit exponents, and ``value_SI = factor * value + offset``.
    ``exponents`` None: the unit is declared without a BaseUnit (it cannot be converted)."""
    name: str
    exponents: tuple[int, ...] | None = None
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Model:
    """What SSP needs of an FMU's modelDescription."""
    path: str
    name: str
    fmi_version: str
    variables: dict = field(repr=False)       # name -> fmpy ScalarVariable
    units: dict[str, Unit] = field(repr=False)

    @classmethod
    def read(cls, fmu_path: str | Path) -> "Model":
        from fmpy import read_model_description
        md = read_model_description(str(fmu_path))
        units = {}
        for u in md.unitDefinitions or ():
            b = u.baseUnit
            units[u.name] = Unit(u.name) if b is None else Unit(
                u.name, tuple(int(getattr(b, e)) for e in EXPONENTS), float(b.factor),
                float(b.offset))
        return cls(str(fmu_path), md.modelName, md.fmiVersion,
                   {v.name: v for v in md.modelVariables}, units)

    def unit_of(self, name: str) -> str:
        """The variable's declared unit (its own, else its type's), ``""`` if none."""
        v = self.variables[name]
        unit = getattr(v, "unit", None)
        declared = getattr(v, "declaredType", None)
        if not unit and declared is not None:
            unit = getattr(declared, "unit", None)
        return unit or ""

    def ssp_unit(self, name: str) -> str:
        """The unit an SSP file gives the Real variable ``name``: its declared unit where
        the modelDescription defines it with a BaseUnit (SSP's Unit needs one), else none."""
        unit = self.unit_of(name)
        u = self.units.get(unit)
        return unit if u is not None and u.exponents is not None else ""


# -- writing -------------------------------------------------------------------------------

def _el(parent: ET.Element | None, ns: str, tag: str, **attrib: str) -> ET.Element:
    attrib = {k: v for k, v in attrib.items() if v is not None}
    if parent is None:
        return ET.Element(f"{{{ns}}}{tag}", attrib)
    return ET.SubElement(parent, f"{{{ns}}}{tag}", attrib)


def _double(x: float) -> str:
    """``x`` as xs:double, the shortest text that reads back to the same float."""
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(x)


def _items(v) -> dict[str, int]:
    return {i.name: int(i.value) for i in getattr(v.declaredType, "items", None) or ()}


def _typed(parent: ET.Element, ns: str, v, value: Any, unit: str) -> None:
    """The type element of a parameter (``ssv``) or connector (``ssc``) of variable ``v``;
    ``value`` None: a connector's (no value)."""
    kind = _ssp_type(v)
    if kind:
        _el(parent, ns, kind, value=None if value is None else _text(v, kind, value),
            unit=(unit or None) if kind == "Real" else None)


def _ssp_type(v) -> str:
    """The SSP type of FMU variable ``v`` (``""``: none, a Clock). An Enumeration is the
    Integer FMI sets (fmi2SetInteger): fmpy's and OMSimulator's SSP importers read no
    ``<Enumeration>`` (an item name)."""
    return ("Real" if v.type in FLOAT_TYPES else "Integer" if v.type in INTEGER_TYPES
            else "Boolean" if v.type in BOOLEAN_TYPES else "String" if v.type in STRING_TYPES
            else "Binary" if v.type in BINARY_TYPES else "")


def _text(v, kind: str, value: Any) -> str:
    if kind == "Real":
        return _double(value)
    if kind == "Integer":  # an Enumeration's item name as its value
        return str(_items(v)[value] if isinstance(value, str) else int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return str(value)


def _units(parent: ET.Element, ns: str, model: Model, names: Iterable[str]) -> None:
    """A ``Units`` element defining the units of the Real variables ``names`` that the
    modelDescription defines with a BaseUnit (the units the values name)."""
    used = sorted({model.ssp_unit(n) for n in names
                   if _ssp_type(model.variables[n]) == "Real"} - {""})
    if not used:
        return
    units = _el(parent, ns, "Units")
    for name in used:
        u = model.units[name]
        base = {e: str(x) for e, x in zip(EXPONENTS, u.exponents) if x}
        if u.factor != 1.0:
            base["factor"] = _double(u.factor)
        if u.offset != 0.0:
            base["offset"] = _double(u.offset)
        _el(_el(units, SSC, "Unit", name=name), SSC, "BaseUnit", **base)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def parameter_set(name: str, values: Mapping[str, Any], model: Model,
                  description: str = "") -> bytes:
    """An SSV file: ``values`` (FMU variable name -> value in its own unit) in the FMU's
    types, each Real with its declared unit (defined in the file's ``Units`` where the
    modelDescription gives it a BaseUnit)."""
    root = _el(None, SSV, "ParameterSet", version="1.0", name=name,
               description=description or None,
               generationTool="halfcar-pso (python -m optimizer)")
    params = _el(root, SSV, "Parameters")
    for n, value in values.items():
        _typed(_el(params, SSV, "Parameter", name=n), SSV, model.variables[n], value,
               model.ssp_unit(n))
    _units(root, SSV, model, values)
    return _xml(root)


def write_parameter_set(path: Path, name: str, values: Mapping[str, Any], model: Model,
                        description: str = "") -> None:
    """:func:`parameter_set` written to ``path`` (atomically)."""
    atomic_write(path, parameter_set(name, values, model, description))


def safe_stem(name: str) -> str:
    """``name`` as a file name of a run folder: letters, digits, ``_ - .``, never a hidden
    file or a path."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".")
    return stem or "_"


@dataclass(frozen=True)
class Condition:
    """One scenario of a system package: its name (``""``: the run without scenarios), the
    fixed values, the stop time and the communication step."""
    name: str
    parameters: Mapping[str, Any]
    stop_time: float
    step: float


def system_description(name: str, model: Model, fmu: str, bindings: list[str],
                       condition: Condition, outputs: Iterable[str]) -> bytes:
    """A SystemStructure.ssd: one component (the FMU at ``fmu`` in the archive) with the
    parameter sets ``bindings`` bound in order (a later one wins), a connector per output
    in ``outputs``, the condition's stop time as the default experiment and its step as
    OMSimulator's fixed-step master."""
    root = _el(None, SSD, "SystemStructureDescription", version="1.0", name=name,
               generationTool="halfcar-pso (python -m optimizer)")
    system = _el(root, SSD, "System", name="root",
                 description=f"scenario {condition.name}" if condition.name else None)
    elements = _el(system, SSD, "Elements")
    comp = _el(elements, SSD, "Component", name=COMPONENT, type="application/x-fmu-sharedlibrary",
               source=fmu)
    outputs = list(outputs)
    if outputs:
        connectors = _el(comp, SSD, "Connectors")
        for n in outputs:
            _typed(_el(connectors, SSD, "Connector", name=n, kind="output"), SSC,
                   model.variables[n], None, model.ssp_unit(n))
    pb = _el(comp, SSD, "ParameterBindings")
    for source in bindings:
        _el(pb, SSD, "ParameterBinding", source=source)
    annotation = _el(_el(system, SSD, "Annotations"), SSC, "Annotation", type="org.openmodelica")
    info = _el(_el(annotation, OMS, "Annotations"), OMS, "SimulationInformation")
    _el(info, OMS, "FixedStepMaster", description="oms-ma", stepSize=_double(condition.step))
    _units(root, SSD, model, outputs)
    experiment = _el(root, SSD, "DefaultExperiment", startTime="0.0",
                     stopTime=_double(condition.stop_time))
    # OMSimulator's result file (its doubles in full: a .mat; its .csv has 12 digits)
    annotation = _el(_el(experiment, SSD, "Annotations"), SSC, "Annotation",
                     type="org.openmodelica")
    _el(_el(annotation, OMS, "Annotations"), OMS, "SimulationInformation",
        resultFile=f"{safe_stem(name)}_res.mat", loggingInterval="0", bufferSize="10")
    return _xml(root)


def variant(scenario: str) -> str:
    """The SSD of scenario ``scenario`` in a system package (scenario names are letters,
    digits, ``_`` and ``-``, so it never is ``SystemStructure.ssd``)."""
    return f"scenario-{scenario}.ssd"


def system_package(path: Path, model: Model, design_name: str, design: Mapping[str, Any],
                   conditions: list[Condition], outputs: Iterable[str],
                   description: str = "") -> None:
    """Write ``path`` (``.ssp``): the FMU, the design as ``resources/<design_name>.ssv``, and
    per condition its fixed values as a parameter set and an SSD binding them before the
    design. The first condition's SSD is ``SystemStructure.ssd`` (what a tool opens by
    default); with scenarios each has its own SSD too, :func:`variant` (an SSP variant), all
    sharing the one FMU and the one design: one archive per design, not per scenario, so
    that the FMU and the design are stored once and a tool offers the scenarios as the
    variants of one system."""
    fmu = f"{RESOURCES}/{safe_stem(Path(model.path).name)}"
    design_file = f"{RESOURCES}/{safe_stem(design_name)}.ssv"
    files: dict[str, bytes] = {design_file: parameter_set(design_name, design, model,
                                                          description)}
    outputs = list(outputs)
    for i, c in enumerate(conditions):
        fixed = f"{RESOURCES}/fixed{'-' + c.name if c.name else ''}.ssv"
        files[fixed] = parameter_set(c.name or "fixed", c.parameters, model,
                                     f"fixed values of scenario {c.name}" if c.name
                                     else "fixed values of the run")
        ssd = system_description(c.name or design_name, model, fmu, [fixed, design_file], c,
                                 outputs)
        if i == 0:
            files["SystemStructure.ssd"] = ssd
        if c.name:
            files[variant(c.name)] = ssd
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        # fixed timestamps: the same run writes the same archive
        def add(name: str, data: bytes) -> None:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
        add("SystemStructure.ssd", files.pop("SystemStructure.ssd"))
        add(fmu, Path(model.path).read_bytes())
        for name, data in files.items():
            add(name, data)
    atomic_write(path, buf.getvalue())


# -- reading -------------------------------------------------------------------------------

def _read_bytes(path: Path) -> bytes:
    """The file's bytes, opened without following a link and without blocking on a FIFO."""
    import stat
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise SspError(f"{path}: {e.strerror}") from None
    with open(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise SspError(f"{path}: not a regular file")
        data = f.read(SSV_MAX + 1)
    if len(data) > SSV_MAX:
        raise SspError(f"{path}: larger than {SSV_MAX >> 20} MiB, not a parameter set")
    return data


def _ssv_units(data: bytes) -> dict[str, Unit]:
    """The units an SSV file defines (fmpy's reader leaves them out)."""
    root = ET.fromstring(data)
    out = {}
    for u in root.findall(f"{{{SSV}}}Units/{{{SSC}}}Unit"):
        b = u.find(f"{{{SSC}}}BaseUnit")
        out[u.get("name")] = Unit(u.get("name"), tuple(int(b.get(e, 0)) for e in EXPONENTS),
                                  float(b.get("factor", 1.0)), float(b.get("offset", 0.0)))
    return out


@dataclass(frozen=True)
class Value:
    """One parameter of a parameter set, in the FMU's type and unit."""
    name: str
    value: float | int | bool | str


def read_parameters(path: str | Path, model: Model) -> list[Value]:
    """The parameters of SSV file ``path`` as values of ``model``'s variables, each checked:
    a variable of the FMU, the SSP type its FMI type takes, a unit the file defines and that
    converts (same base-unit exponents) to the variable's own, a value in its range. Raises
    :class:`SspError` (one line: the file and the element)."""
    from fmpy.ssp.ssd import read_ssv
    path = Path(path)
    data = _read_bytes(path)
    try:
        ps = read_ssv(io.BytesIO(data), validate=True)
    except Exception as e:  # lxml's syntax errors; fmpy's validation raises bare Exceptions
        lines = [s for s in str(e).splitlines() if s.strip()]
        detail = lines[1] if len(lines) > 1 and lines[0].startswith("Failed to validate") \
            else (lines[0] if lines else type(e).__name__)
        raise SspError(f"{path}: not a valid SSP parameter set: {detail.strip()}") from None
    units = _ssv_units(data)
    out = []
    for p in ps.parameters:
        where = f'{path}: <Parameter name="{p.name}">'
        v = model.variables.get(p.name)
        if v is None:
            raise SspError(f"{where}: the FMU has no variable {p.name!r}")
        out.append(Value(p.name, _value(p, v, units, model, where)))
    return out


def _value(p, v, units: dict[str, Unit], model: Model, where: str):
    kind = p.type
    if v.type in FLOAT_TYPES:
        if kind != "Real":
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is {v.type} "
                           f"(an SSP Real)")
        x = float(p.value)
        if p.unit is not None:
            x = _convert(x, p.unit, units, p.name, model, where)
    elif v.type == "Enumeration":
        items = _items(v)
        if kind == "Enumeration":
            if p.value not in items:
                raise SspError(f"{where}: <Enumeration value={p.value!r}> must be one of "
                               f"{', '.join(items)}")
            x = items[p.value]
        elif kind == "Integer":
            x = int(p.value)
            if items and x not in items.values():
                raise SspError(f"{where}: <Integer value=\"{x}\"> must be one of "
                               f"{', '.join(f'{i} ({n})' for n, i in items.items())}")
        else:
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is an Enumeration "
                           f"({', '.join(items)})")
    elif v.type in INTEGER_TYPES:
        if kind != "Integer":
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is {v.type} "
                           f"(an SSP Integer)")
        x = int(p.value)
    elif v.type in BOOLEAN_TYPES:
        if kind != "Boolean":
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is Boolean")
        x = p.value in ("true", "1")
    elif v.type in STRING_TYPES:
        if kind != "String":
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is String")
        x = p.value
    elif v.type in BINARY_TYPES:
        if kind != "Binary":
            raise SspError(f"{where}: <{kind}> given, the FMU's {p.name} is Binary")
        x = p.value.lower()  # hexadecimal digits, as a fixed value of the config
    else:
        raise SspError(f"{where}: the FMU's {p.name} is {v.type}, which cannot be set")
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        from .plant import ModelInfo, PlantError
        info = ModelInfo("", "", model.variables, model.fmi_version)
        try:
            info.check_value(p.name, x, f"{where}: value")
        except PlantError as e:
            raise SspError(str(e)) from None
    return x


def _convert(x: float, unit: str, units: dict[str, Unit], name: str, model: Model,
             where: str) -> float:
    """``x`` in ``unit`` (defined in the file) as a value of variable ``name`` in the FMU's
    unit."""
    target = model.unit_of(name)
    if unit not in units:
        raise SspError(f'{where}: unit="{unit}" is not defined in the file\'s <Units>')
    given = units[unit]
    own = model.units.get(target)
    if unit == target and own is not None and (own.exponents, own.factor, own.offset) == (
            given.exponents, given.factor, given.offset):
        return x  # the FMU's own unit: the value as written, bit for bit
    if own is None or own.exponents is None:
        what = f"declares {target!r} without a BaseUnit" if own is not None else (
            f"declares {target!r}" if target else "declares no unit")
        raise SspError(f'{where}: unit="{unit}" cannot be converted: the FMU {what} for '
                       f'{name}')
    if given.exponents != own.exponents:
        raise SspError(f'{where}: unit="{unit}" cannot be converted to the FMU\'s '
                       f'{target!r} (other SI base units)')
    return (given.factor * x + given.offset - own.offset) / own.factor


def read_design(path: str | Path, model: Model, names: Iterable[str], where: str) -> dict:
    """A design (every design variable ``names``) from SSV file ``path``: each parameter of
    the file must be one of them (a fixed value in a design would be ignored, silently).
    ``where``: the config field naming the file."""
    names = tuple(names)
    values = read_parameters(path, model)
    design = {}
    for p in values:
        if p.name not in names:
            raise SspError(f'{path}: <Parameter name="{p.name}"> is not a design variable of '
                           f'{where} (the design: {", ".join(names)})')
        design[p.name] = float(p.value)
    missing = [n for n in names if n not in design]
    if missing:
        raise SspError(f"{path}: no <Parameter name=\"{missing[0]}\"> (every design variable "
                       f"needs a value; {where})")
    return {n: design[n] for n in names}


def designs_from_ssv(d: dict, folder: str | os.PathLike) -> dict:
    """``d`` (a configuration as TOML parses it) with each ``[baseline]`` and
    ``[references.NAME]`` that names a parameter set (``ssv = "file.ssv"``, a relative path
    taken from ``folder``) replaced by the design the file holds, read against the config's
    FMU (:func:`read_design`). Without such a table, ``d`` itself."""
    refs = d.get("references")
    tables = [("baseline", d.get("baseline"))] + (
        [(f"references.{k}", v) for k, v in refs.items()] if isinstance(refs, dict) else [])
    wanted = [(where, t) for where, t in tables if isinstance(t, dict) and "ssv" in t]
    if not wanted:
        return d
    design = d.get("design")
    names = tuple(design) if isinstance(design, dict) else ()
    model = _config_model(d, folder, wanted[0][0])
    out = {**d, "references": dict(refs) if isinstance(refs, dict) else refs}
    for where, t in wanted:
        others = sorted(set(t) - {"ssv"})
        if others:
            raise SspError(f"{where}: ssv names the whole design; {others[0]} cannot stand "
                           f"beside it")
        if not isinstance(t["ssv"], str) or not t["ssv"]:
            raise SspError(f"{where}.ssv = {t['ssv']!r} must be the path of an .ssv file")
        path = Path(folder, t["ssv"]) if not os.path.isabs(t["ssv"]) else Path(t["ssv"])
        values = read_design(os.path.normpath(path), model, names, f"[{where}]")
        if where == "baseline":
            out["baseline"] = values
        else:
            out["references"][where.split(".", 1)[1]] = values
    return out


def _config_model(d: dict, folder, where: str) -> Model:
    """The modelDescription of the FMU configuration ``d`` names (the project's for an
    empty ``fmu.path``)."""
    fmu = d.get("fmu") if isinstance(d.get("fmu"), dict) else {}
    path = fmu.get("path", "")
    if not isinstance(path, str):
        raise ConfigError(f"fmu.path = {path!r} must be a string")
    if path:
        path = path if os.path.isabs(path) else os.path.join(folder, path)
        if not os.path.isfile(path):
            raise SspError(f"{where}.ssv: fmu.path = {path!r} does not exist (a parameter "
                           f"set is read against the FMU's variables and units)")
    else:
        from .halfcar import project_fmu
        path = str(project_fmu())
    from .plant import ModelInfo, PlantError
    try:
        ModelInfo.read(path)  # a readable FMI 2.0/3.0 co-simulation FMU, else one line
    except PlantError as e:
        raise SspError(f"{where}.ssv: {e}") from None
    return Model.read(path)
