"""The plant: any FMI 2.0 or 3.0 co-simulation FMU, driven through fmpy.

Per process the FMU is extracted once and instantiated once; per evaluation it is reset,
given its parameters (before enterInitializationMode wherever FMI allows it, as fmpy does:
some exporters read them only then), initialized, checked to hold every value it was given
(read back), simulated and read. Any FMI scalar type can be given; numeric ones are read.
Measures whose ``running_output`` is declared (the FMU computes the reduction itself) are
read after one ``doStep`` over the horizon; the others' output signals are sampled every
``output_interval`` and reduced here. Nothing is inferred from variable names. An FMU's
speed switch (:class:`OutputSwitch`, named by the spec) is set where nothing the plant reads
depends on it. A failing
FMI call or a non-finite result is returned as a failed :class:`Evaluation` with its reason,
never raised.
"""
from __future__ import annotations

import functools
import math
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import fmi, pythonfmu_host
from .fmi import (BINARY_TYPES, BOOLEAN_TYPES, FLOAT_TYPES, INTEGER_RANGES, INTEGER_TYPES,
                  STRING_TYPES)
from .errors import PlantError
from .objective import Measure


@dataclass(frozen=True)
class Condition:
    """Parameter values and a stop time applied on top of the spec's for some evaluations
    (a study's scenario: road, speed, passenger mass, ...). ``where``: the config field the
    values came from, named in errors."""
    parameters: tuple[tuple[str, float | int | str], ...] = ()
    stop_time: float | None = None  # None: the spec's
    where: str = "fmu.parameters"
    #: Times at which the spec's ``series`` outputs are read (a measured record's, increasing,
    #: in [0, stop time]); empty: the measures are computed instead.
    times: tuple[float, ...] = ()


@dataclass(frozen=True)
class OutputSwitch:
    """An integer parameter of an FMU that, set to ``value``, leaves ``outputs`` uncomputed
    (they read a placeholder) and every other output as it is, bit for bit, in less time
    (this project's FMU: ``ride_measures = 0``). The plant sets it for a simulation that
    reads none of ``outputs``, where the FMU declares the parameter (a settable integer
    parameter whose range holds ``value``) and every one of ``outputs``, and the spec does
    not fix the parameter itself."""
    parameter: str
    value: int
    outputs: frozenset[str]


@dataclass(frozen=True)
class PlantSpec:
    """What a worker needs to build a plant (picklable, small)."""
    fmu_path: str
    design_names: tuple[str, ...]
    measures: tuple[Measure, ...]
    parameters: tuple[tuple[str, float | int | bool | str], ...] = ()  # any FMI scalar type
    stop_time: float = 3.0
    output_interval: float = 1e-3
    #: Folder to extract the FMU into (a fresh temporary folder inside it); "": the system's.
    workdir: str = ""
    #: The conditions an evaluation may name by index; empty: one, the spec's own.
    conditions: tuple[Condition, ...] = ()
    #: Relative tolerance handed to the FMU at set-up (a variable-step FMU's solver);
    #: 0: the modelDescription's DefaultExperiment tolerance, undefined without one.
    tolerance: float = 0.0
    #: Data files among the fixed parameters, ``(absolute path, sha256)``: an executor gives
    #: its workers pinned copies (:func:`optimizer.datafiles.pin`).
    data: tuple[tuple[str, str], ...] = ()
    #: Outputs read at each condition's ``times`` (:attr:`Evaluation.series`).
    series: tuple[str, ...] = ()
    #: Speed switches the plant may set (:class:`OutputSwitch`).
    switches: tuple[OutputSwitch, ...] = ()

    def condition(self, index: int) -> tuple[tuple[tuple[str, float | int | str], ...], float]:
        """Fixed parameters and stop time of condition ``index`` (its values over the spec's)."""
        if not self.conditions:
            if index:
                raise IndexError(f"condition {index}: the spec has none")
            return self.parameters, self.stop_time
        c = self.conditions[index]
        merged = dict(self.parameters)
        merged.update(c.parameters)
        return tuple(merged.items()), (self.stop_time if c.stop_time is None else c.stop_time)


@dataclass(frozen=True)
class Refusal:
    """An FMI setter refused a value: the call (``fmi2SetReal``), the FMU's own message,
    and the scenario it was set in (``""``: the only condition)."""
    function: str
    message: str
    scenario: str = ""


@dataclass(frozen=True)
class Evaluation:
    """One simulation's outcome. ``status`` is ``ok``, ``fmu_error`` or ``nonfinite`` (and,
    from the executor, ``worker_died`` or ``timeout``)."""
    design: dict[str, float]
    metrics: dict[str, float]
    status: str = "ok"
    reason: str = ""
    #: Warnings the FMU logged during this evaluation (e.g. a value outside a design box).
    warnings: tuple[str, ...] = ()
    #: The FMI call that refused a value it was given, if one did (not recorded).
    refusal: "Refusal | None" = None
    #: The spec's ``series`` outputs at the condition's ``times`` (rows: times), or None.
    series: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @classmethod
    def done(cls, design: dict[str, float], metrics: dict[str, float],
             warnings: tuple[str, ...]) -> "Evaluation":
        """``Evaluation(design, metrics, warnings=warnings)``, made without the frozen
        ``__init__``'s seven ``object.__setattr__`` calls (a few µs of every evaluation)."""
        e = object.__new__(cls)
        e.__dict__.update(design=design, metrics=metrics, status="ok", reason="",
                          warnings=warnings, refusal=None, series=None)
        return e


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _log_reason(log: list[tuple[int, str]]) -> str:
    """The FMU's first two log messages, worst first, as the reason of a failed call;
    pythonfmu's generic trailer only when the FMU logged nothing of its own."""
    own = [(st, m) for st, m in log if not pythonfmu_host.is_generic(m)] or log
    ordered = sorted(own, key=lambda entry: -entry[0] if entry[0] < 4 else 0)
    return " | ".join(m.strip() for _, m in ordered[:2]) or "no log message"


def interval(lo: float, hi: float) -> str:
    """``[lo, hi]`` as the modelDescription declares it: FMI's min and max are inclusive, an
    infinite end is open, and a min of the smallest positive normal double (the way an FMU
    says "> 0" with an inclusive min; ours does) reads ``(0``."""
    left = ("(-inf" if lo == -math.inf else "(0" if lo == sys.float_info.min else f"[{lo:g}")
    return f"{left}, {hi:g}{')' if hi == math.inf else ']'}"


def _reduce(values: np.ndarray, reduction: str) -> float:
    if reduction == "max":
        return float(np.max(values))
    if reduction == "min":
        return float(np.min(values))
    if reduction == "absmax":
        return float(np.max(np.abs(values)))
    if reduction == "final":
        return float(values[-1])
    return float(np.sqrt(np.mean(values ** 2)))


@dataclass
class ModelInfo:
    """The parts of a modelDescription the plant uses."""
    guid: str
    model_identifier: str
    variables: dict            # name -> fmpy ScalarVariable
    fmi_version: str
    #: The DefaultExperiment's tolerance, None if it gives none.
    tolerance: float | None = None

    @classmethod
    def read(cls, path: str | Path) -> "ModelInfo":
        from fmpy import read_model_description

        from .datafiles import DataFileError, regular
        where = f"fmu.path = {str(path)!r}"
        try:  # a FIFO would block, a device would be read for ever
            regular(path, where)
        except DataFileError as e:
            raise PlantError(str(e)) from None
        try:
            md = read_model_description(str(path))
        except Exception as e:  # fmpy raises bare Exceptions for unreadable files
            raise PlantError(f"{where} is not a readable FMU: {_one_line(e)}") from None
        if not isinstance(md.fmiVersion, str) or not md.fmiVersion.startswith(("2.", "3.")):
            raise PlantError(f"{where} is FMI {md.fmiVersion}; the plant drives FMI 2.0 and "
                             f"3.0 co-simulation FMUs")
        if md.coSimulation is None or not md.coSimulation.modelIdentifier:
            raise PlantError(f"{where} has no co-simulation interface")
        if not md.guid:
            raise PlantError(f"{where}: its modelDescription has no guid / instantiationToken")
        de = md.defaultExperiment
        tolerance = float(de.tolerance) if de is not None and de.tolerance is not None else None
        return cls(md.guid, md.coSimulation.modelIdentifier,
                   {v.name: v for v in md.modelVariables}, md.fmiVersion, tolerance)

    def _range(self, name: str) -> tuple[float, float]:
        """The variable's min/max, within its integer type's own range."""
        v = self.variables[name]
        lo, hi = INTEGER_RANGES.get(v.type, (-math.inf, math.inf))
        return (lo if v.min is None else max(lo, float(v.min)),
                hi if v.max is None else min(hi, float(v.max)))

    def _scalar(self, name: str, where: str, what: str):
        """The variable ``name``; :class:`PlantError` if the FMU has none or it is an array."""
        v = self.variables.get(name)
        if v is None:
            raise PlantError(f"{where}: {name!r} is not a variable of the FMU")
        if getattr(v, "dimensions", None):
            shape = "x".join(map(str, getattr(v, "shape", None) or ["?"] * len(v.dimensions)))
            raise PlantError(f"{where}: {name!r} is an FMI 3.0 array ({v.type}[{shape}]); the "
                             f"plant sets and reads scalar variables only, so it cannot be {what}")
        return v

    def check_fixed(self, name: str, value, where: str = "fmu.parameters") -> None:
        """Raise :class:`PlantError` unless ``value`` can fix parameter ``name`` (a value from
        ``where``: ``[fmu.parameters]``, a scenario's, an SSP parameter set's): a settable
        scalar variable of the FMU, given as its type needs, in its range."""
        v = self._scalar(name, where, "a fixed value")
        kind = _fixed_kind(v)
        if v.causality not in ("parameter", "input") or not kind:
            raise PlantError(f"{where}: {name!r} cannot be set (it is {v.causality}, {v.type}; "
                             f"settable: parameters and inputs of every scalar type but Clock)")
        if not (_before(v) or _in_initialization(v)):
            raise PlantError(f"{where}: {name!r} cannot be set (FMI allows no fmiSet on a "
                             f"{v.variability} {v.causality} with initial = {v.initial})")
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        ok = {"float": number,
              "integer": number and math.isfinite(value) and float(value) == int(value),
              "boolean": isinstance(value, bool),
              "string": isinstance(value, str),
              "binary": isinstance(value, str) and _hex(value) is not None}[kind]
        if not ok:
            need = {"float": "a number", "integer": "an integer", "boolean": "true or false",
                    "string": "a string", "binary": "a string of hexadecimal digits"}[kind]
            items = getattr(v.declaredType, "items", None) or ()
            named = (": " + ", ".join(f"{i.name} = {i.value}" for i in items)) if items else ""
            raise PlantError(f"{where}.{name} = {value!r} must be {need} (the FMU's "
                             f"{name} is {v.type}{named})")
        if kind in ("float", "integer"):  # fixed values are checked like design bounds
            self.check_value(name, value, f"{where}.{name}")

    def check_signal(self, name: str, where: str) -> None:
        """Raise :class:`PlantError` unless ``name`` is a numeric scalar variable (one a
        measure or a figure can read)."""
        v = self._scalar(name, where, "read as a signal")
        if v.type not in NUMERIC_TYPES:
            raise PlantError(f"{where}: {name!r} is {v.type}; signals are numeric variables "
                             f"(Float64, Float32, Int8..UInt64, FMI 2.0 Real and Integer)")

    def check_value(self, name: str, value: float, where: str) -> None:
        """Raise :class:`PlantError` if ``value`` of variable ``name`` (a value from field
        ``where``) lies outside the FMU's min/max."""
        vmin, vmax = self._range(name)
        if not math.isfinite(value):  # FMI allows them; no parameter of a study means one
            raise PlantError(f"{where} = {value:g} must be a finite number (the FMU's range "
                             f"is {interval(vmin, vmax)})")
        if not vmin <= value <= vmax:
            raise PlantError(f"{where} = {value:g} is outside the FMU's range "
                             f"{interval(vmin, vmax)}")

    def check(self, spec: PlantSpec, bounds: dict[str, tuple[float, float]] | None = None) -> None:
        """Raise :class:`PlantError` naming the first design variable, parameter or measure
        the FMU cannot serve (unknown name, wrong kind, bound outside its min/max)."""
        for name in spec.design_names:
            v = self._scalar(name, "design", "a design variable")
            if v.type not in DESIGN_TYPES or v.causality not in ("parameter", "input"):
                raise PlantError(f"design: {name!r} is {v.causality}, {v.type}; a design "
                                 f"variable is a parameter or input of type Float64, Float32 "
                                 f"or an integer type (rounded to the nearest integer)")
            if not (_before(v) or _in_initialization(v)):
                raise PlantError(f"design: {name!r} cannot be set (FMI allows no fmiSet on a "
                                 f"{v.variability} {v.causality} with initial = {v.initial})")
        for where, parameters in (("fmu.parameters", spec.parameters),
                                  *((c.where, c.parameters) for c in spec.conditions)):
            for name, value in parameters:
                if name in spec.design_names:  # it would be overwritten by every design
                    raise PlantError(f"{where}.{name}: a design variable cannot be fixed")
                self.check_fixed(name, value, where)
        for name, (lo, hi) in (bounds or {}).items():
            vmin, vmax = self._range(name)
            if lo < vmin or hi > vmax:
                raise PlantError(f"design.{name}: bounds [{lo:g}, {hi:g}] leave the FMU's range "
                                 f"{interval(vmin, vmax)}")
        for name in spec.series:
            self.check_signal(name, "calibrate.signals: output")
        for m in spec.measures:
            name = m.running_output or m.output
            what = "running_output" if m.running_output else "output"
            v = self.variables.get(name)
            if v is None:
                raise PlantError(f"objective: {what} {name!r} (measure {m.name}) is not a "
                                 f"variable of the FMU")
            self.check_signal(name, f"objective: {what} of measure {m.name}")
            if m.running_output and v.causality != "output":
                raise PlantError(f"objective: running_output {name!r} (measure {m.name}) is not "
                                 f"an output of the FMU (it is {v.causality})")


#: fmpy type names a measure (or a figure) can read: numbers.
NUMERIC_TYPES = FLOAT_TYPES + tuple(k for k in INTEGER_TYPES if k != "Enumeration")
#: fmpy type names a design variable can have; an integer type's value is rounded.
DESIGN_TYPES = NUMERIC_TYPES


def _fixed_kind(v) -> str:
    """How a fixed value of FMU variable ``v`` is given: "float", "integer", "boolean",
    "string" or "binary"; "" for a type that cannot be set (Clock)."""
    return ("float" if v.type in FLOAT_TYPES else "integer" if v.type in INTEGER_TYPES
            else "boolean" if v.type in BOOLEAN_TYPES else "string" if v.type in STRING_TYPES
            else "binary" if v.type in BINARY_TYPES else "")


def _before(v) -> bool:
    """FMI lets a host set ``v`` before Initialization Mode (FMI 2.0 and 3.0: inputs and
    non-constant variables whose initial is exact or approx)."""
    return v.causality == "input" or (v.variability != "constant"
                                      and v.initial in ("exact", "approx"))


def _in_initialization(v) -> bool:
    """FMI lets a host set ``v`` in Initialization Mode."""
    return (v.causality == "input" or (v.causality != "parameter" and v.variability == "tunable")
            or (v.variability != "constant" and v.initial == "exact"))


def _hex(text: str) -> bytes | None:
    try:
        return bytes.fromhex(text)
    except ValueError:
        return None


def _rounded(value) -> int:
    """``value`` rounded to the nearest integer, halves away from zero."""
    x = float(value)
    return int(math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5))


def _single(value) -> float:
    """``value`` rounded to single precision."""
    return float(np.float32(value))


def _same(value):
    return value


def _conversion(v):
    """How the FMU variable ``v`` takes a value (:func:`_as_set`)."""
    kind = _fixed_kind(v)
    if kind == "integer":
        return _rounded
    if kind == "float":
        return _single if v.type == "Float32" else float
    if kind == "binary":
        return _hex
    return _same


def _as_set(v, value):
    """``value`` as the FMU variable ``v`` takes it: an integer type's rounded to the nearest
    integer (halves away from zero), a Float32's rounded to single precision, Binary as bytes."""
    return _conversion(v)(value)


def _setting(v, value) -> tuple:
    """The :data:`optimizer.fmi.Setting` that gives ``v`` the value ``value``."""
    return (v.type, v.valueReference, _as_set(v, value), _before(v))


@dataclass(frozen=True)
class _Setup:
    """One condition's fixed values as FMI calls take them; ``switches``: the speed switches
    it may set, each ``(outputs it leaves uncomputed, setting, parameter name)``."""
    settings: list
    names: list
    stop_time: float
    switches: tuple = ()
    #: ``(kind, value references)`` of the fixed values and the design, in that order, where
    #: they are all of one type (read back in one call); None otherwise.
    held: tuple | None = None
    times: tuple[float, ...] = ()

    @functools.cached_property
    def fixed(self) -> list:
        """The fixed values, in :attr:`settings`' order."""
        return [st[2] for st in self.settings]

    def switched(self, outputs) -> list:
        """The settings of the switches a simulation that reads ``outputs`` sets: those that
        leave none of them uncomputed."""
        return [st for skipped, st, _ in self.switches if skipped.isdisjoint(outputs)]


class NotHeld(Exception):
    """The FMU does not hold a value it was given (read back after initialization)."""


@dataclass
class FmuPlant:
    """An FMU instance kept alive across evaluations. Use as a context manager or ``close()``."""
    spec: PlantSpec
    info: ModelInfo | None = None
    _dir: str = field(default="", init=False)
    _fmu: object = field(default=None, init=False)
    _log: list = field(default_factory=list, init=False)
    _readers: dict = field(default_factory=dict, init=False)

    def __post_init__(self):
        from fmpy import extract
        from fmpy.fmi1 import FMICallException
        self._fmi_error = FMICallException
        self.info = self.info or ModelInfo.read(self.spec.fmu_path)
        self.info.check(self.spec)
        self._dir = tempfile.mkdtemp(prefix="fmu_", dir=self.spec.workdir or None)
        extract(self.spec.fmu_path, self._dir)
        v = self.info.variables
        self._design_vars = [v[n] for n in self.spec.design_names]
        self._design_names = list(self.spec.design_names)
        #: per design variable: its setting without the value, and how it takes a value
        self._design_setters = [(x.type, x.valueReference, _before(x), _conversion(x))
                                for x in self._design_vars]
        #: the design's settings without their values (:meth:`fmi.Instance.initializer`)
        self._design_layout = [(kind, vr, None, before)
                               for kind, vr, before, _ in self._design_setters]
        self._converts = [convert for _, _, _, convert in self._design_setters]
        #: every design variable takes a float as it is (the values evaluate forms)
        self._as_floats = all(convert is float for convert in self._converts)
        self._setups = [self._setup(i) for i in range(max(1, len(self.spec.conditions)))]
        self._tolerance = self.spec.tolerance or self.info.tolerance
        running = [m for m in self.spec.measures if m.running_output]
        self._sampled = [m for m in self.spec.measures if not m.running_output]
        self._read_names = [m.name for m in running]
        self._read = [m.running_output for m in running]
        self._signal_names = sorted({m.output for m in self._sampled})
        #: per condition, the speed switches an evaluation sets (by what it reads)
        self._switches = [setup.switched(set(self._read) | set(self._signal_names)
                                         | set(self.spec.series))
                          for setup in self._setups]
        #: per condition, ``(kind, value references)`` of one getter call after the step that
        #: reads the values back and the running outputs (all of one type), or None
        read_kinds = {v[n].type for n in self._read}
        self._merged = [(setup.held[0], setup.held[1] + [v[n].valueReference for n in self._read])
                        if setup.held is not None and not self._sampled and not setup.times
                        and self._read and read_kinds == {setup.held[0]} else None
                        for setup in self._setups]
        try:
            self._instantiate()
        except Exception as e:  # a missing or broken binary, a refused instantiation
            shutil.rmtree(self._dir, ignore_errors=True)
            raise PlantError(f"fmu.path = {self.spec.fmu_path!r} cannot be instantiated: "
                             f"{_one_line(e)}") from None
        try:
            self._probe()
        except PlantError:
            self.close()
            raise

    def _setup(self, condition: int) -> "_Setup":
        """The FMI calls that fix condition ``condition``'s parameters, prepared once."""
        v = self.info.variables
        parameters, stop_time = self.spec.condition(condition)
        fixed = {n for n, _ in parameters}
        switches = tuple((sw.outputs, _setting(v[sw.parameter], sw.value), sw.parameter)
                         for sw in self.spec.switches
                         if sw.parameter not in fixed and self._switchable(sw))
        settings = [_setting(v[n], x) for n, x in parameters]
        kinds = {st[0] for st in settings} | {ds[0] for ds in self._design_setters}
        held = ((kinds.pop(), [st[1] for st in settings] + [ds[1] for ds in self._design_setters])
                if len(kinds) == 1 else None)
        times = self.spec.conditions[condition].times if self.spec.conditions else ()
        return _Setup(settings, [n for n, _ in parameters], stop_time, switches, held, times)

    def _switchable(self, sw: OutputSwitch) -> bool:
        """Whether the FMU declares ``sw``: its parameter (a settable integer parameter
        whose range holds the value) and each of its outputs."""
        v = self.info.variables.get(sw.parameter)
        if v is None or v.causality != "parameter" or _fixed_kind(v) != "integer" \
                or v.type == "Enumeration" or not _before(v) or getattr(v, "dimensions", None):
            return False
        lo, hi = self.info._range(sw.parameter)
        outputs = self.info.variables
        return lo <= sw.value <= hi and all(
            name in outputs and outputs[name].causality == "output" for name in sw.outputs)

    def _probe(self) -> None:
        """Initialize once per condition, the design variables at the FMU's start values, and
        read every value back: an FMU that ignores the fixed values where FMI allows them to
        be set is refused here, before it scores a single design (every evaluation reads its
        values back too). The start values are the FMU's own, so the probe does not run a
        design the FMU may fail on."""
        starts = [v.start for v in self._design_vars]
        if any(x is None for x in starts):
            return
        for setup in self._setups:
            self._log.clear()
            try:
                self._initialize([float(x) for x in starts], setup)
            except NotHeld as e:
                raise PlantError(f"fmu.path = {self.spec.fmu_path!r} is refused: {e}") from None
            except Exception:  # a value the FMU rejects: the evaluation will say so
                self._reinstantiate()

    # -- FMI plumbing ------------------------------------------------------------------------

    def _instantiate(self) -> None:
        self._fmu = fmi.instantiate(self.info.fmi_version, self.info.guid,
                                    self.info.model_identifier, self._dir, self._log)
        self._fresh = True
        self._inits: dict = {}  # the instance's prepared initializations (:meth:`_initializer`)
        self._reads: dict = {}  # per condition: evaluate's read after the step (prepared)

    def _reinstantiate(self) -> None:
        """After an error or fatal status FMI allows only freeInstance: start a new instance."""
        self._fmu.free()
        self._instantiate()

    def _initializer(self, setup: "_Setup", switches: list):
        """The instance's initialization with ``setup``'s fixed values, a design and
        ``switches`` (:meth:`fmi.Instance.initializer`), prepared once per instance."""
        key = (id(setup), tuple(switches))
        init = self._inits.get(key)
        if init is None:
            layout = setup.settings + self._design_layout + list(switches)
            init = self._inits[key] = self._fmu.initializer(setup.stop_time, layout,
                                                            self._tolerance)
        return init

    def _prepare_read(self, condition: int):
        """The read of :attr:`_merged`'s values of ``condition`` by this instance."""
        read = self._reads[condition] = self._fmu.reader(*self._merged[condition])
        return read

    def _initialize(self, design_values: list[float], setup: "_Setup",
                    switches: list = (), check: bool = True) -> list:
        """Reset, set the condition's fixed values, the design and ``switches`` (settings of
        speed switches), initialize, read the values back (not the switches: one the FMU
        ignored costs time, never a value) unless ``check`` is false. Returns the values set
        that are read back (the fixed values, then the design, as the FMU takes them)."""
        if not self._fresh:
            self._fmu.reset()
        self._fresh = False
        held = setup.fixed + (design_values if self._as_floats else
                              [convert(x) for convert, x in zip(self._converts, design_values)])
        self._initializer(setup, switches)(
            held + [st[2] for st in switches] if switches else held)
        if check:
            self._check_held(held, setup)
        return held

    def _held_first(self, held: list, setup: "_Setup", error: Exception) -> None:
        """Raise :class:`NotHeld` if the FMU does not hold a value of ``held`` (read back
        after ``error`` ended the simulation that followed initialization): a value not held
        is reported ahead of what it caused, as when it is read back before the step. Not
        after a fatal status (FMI allows no call then); what the read-back logs is dropped."""
        if getattr(error, "status", 0) >= 4:
            return
        logged = len(self._log)
        try:
            self._check_held(held, setup)
        except NotHeld:
            raise
        except Exception:  # the FMU cannot be read now: the error is what it reports
            pass
        finally:
            del self._log[logged:]

    def _check_held(self, held: list, setup: "_Setup", read: list | None = None) -> None:
        """Raise :class:`NotHeld` naming the first value of ``held`` (the values
        :meth:`_initialize` set, in its order) the FMU does not hold after initialization
        (read back with one getter call per type; ``read``: :attr:`_Setup.held`'s values,
        read already)."""
        if setup.held is not None:
            values = self._fmu.get(*setup.held) if read is None else read
            if values == held:  # each equal: all held (the common case)
                return
        settings = [(kind, vr, value, before) for (kind, vr, _, before), value
                    in zip(setup.settings + self._design_layout, held)]
        names = setup.names + self._design_names
        if setup.held is not None:
            got = {setup.held[0]: iter(values)}
        else:
            by_kind: dict[str, list] = {}
            for st in settings:
                by_kind.setdefault(st[0], []).append(st[1])
            got = {kind: iter(self._fmu.get(kind, vrs)) for kind, vrs in by_kind.items()}
        for st, name in zip(settings, names):
            value = next(got[st[0]])
            if value == st[2]:
                continue
            if st[0] in STRING_TYPES:
                value = value.decode("utf-8", "replace") if isinstance(value, bytes) else value
            if value != st[2] and not (isinstance(value, float) and math.isnan(value)
                                       and math.isnan(st[2])):
                when = ("before enterInitializationMode" if st[3]
                        else "in Initialization Mode")
                raise NotHeld(f"{name} = {st[2]!r} set {when} reads {value!r} after "
                              f"initialization (the FMU ignores or replaces values set "
                              f"where FMI allows it)")

    def _values(self, names: list[str]) -> list[float]:
        """The current values of numeric variables ``names``, as floats, in that order."""
        key = tuple(names)
        calls = self._readers.get(key)
        if calls is None:  # one getter call per type (formed once per list of names)
            v = self.info.variables
            by_kind: dict[str, list[str]] = {}
            for n in names:
                by_kind.setdefault(v[n].type, []).append(n)
            calls = [(kind, [v[n].valueReference for n in group], group)
                     for kind, group in by_kind.items()]
            if len(calls) == 1 and calls[0][2] == list(names):
                calls = calls[0][:2]  # one type, in order: the values as they come
            self._readers[key] = calls
        if isinstance(calls, tuple):
            return [float(x) for x in self._fmu.get(*calls)]
        out: dict[str, float] = {}
        for kind, vrs, group in calls:
            out.update(zip(group, map(float, self._fmu.get(kind, vrs))))
        return [out[n] for n in names]

    # -- evaluation --------------------------------------------------------------------------

    def evaluate(self, design: dict[str, float] | list[float], condition: int = 0) -> Evaluation:
        """Simulate one design (``{name: value}`` or values in ``design_names`` order) in
        condition ``condition`` of the spec."""
        if not isinstance(design, dict):
            values = list(map(float, design))
            design = dict(zip(self.spec.design_names, values))
        else:
            values = [float(design[n]) for n in self.spec.design_names]
        setup = self._setups[condition]
        self._log.clear()
        try:
            if self._merged[condition] is not None:  # one doStep, one getter call after it
                read = self._reads.get(condition) or self._prepare_read(condition)
                held = self._initialize(values, setup, self._switches[condition], check=False)
                try:
                    self._fmu.step(0.0, setup.stop_time)
                    got = read()
                except Exception as e:
                    self._held_first(held, setup, e)
                    raise
                n = len(held)
                if got[:n] != held:
                    self._check_held(held, setup, got[:n])
                metrics = dict(zip(self._read_names, map(float, got[n:])))
            else:
                self._initialize(values, setup, self._switches[condition])
                if setup.times:
                    return self._series(design, setup.times)
                metrics = self._sampled_metrics(setup.stop_time) if self._sampled else {}
                if not self._sampled:
                    self._fmu.step(0.0, setup.stop_time)
                metrics.update(zip(self._read_names, self._values(self._read)))
        except (self._fmi_error, fmi.Refused) as e:
            reason = _log_reason(self._log)
            self._reinstantiate()
            refusal = Refusal(e.function, reason) if isinstance(e, fmi.Refused) else None
            return Evaluation(design, {}, "fmu_error", f"{e} {reason}", refusal=refusal)
        except NotHeld as e:
            self._reinstantiate()
            return Evaluation(design, {}, "fmu_error", f"the FMU is unfit: {e}")
        except Exception as e:  # a broken FMU must not end the campaign
            self._reinstantiate()
            return Evaluation(design, {}, "fmu_error", f"{type(e).__name__}: {e}")
        warnings = tuple(m for st, m in self._log if st == 1) if self._log else ()
        if not all(map(math.isfinite, metrics.values())):
            bad = [n for n, x in metrics.items() if not math.isfinite(x)]
            return Evaluation(design, metrics, "nonfinite", f"non-finite {', '.join(bad)}",
                              warnings)
        return Evaluation.done(design, metrics, warnings)

    def _series(self, design: dict[str, float], times: tuple[float, ...]) -> Evaluation:
        """The spec's ``series`` outputs at ``times``: each a communication point (doStep
        from the previous one to it), so the outputs are read at the measured times
        themselves, never interpolated."""
        names = list(self.spec.series)
        rows, t = [], 0.0
        for ti in times:
            if ti > t:
                self._fmu.step(t, ti - t)
                t = ti
            rows.append(self._values(names))
        series = np.array(rows, dtype=float).reshape(len(times), len(names))
        warnings = tuple(m for st, m in self._log if st == 1)
        bad = [n for n, col in zip(names, series.T) if not np.all(np.isfinite(col))]
        if bad:
            return Evaluation(design, {}, "nonfinite", f"non-finite {', '.join(bad)}",
                              warnings, series=series)
        return Evaluation(design, {}, warnings=warnings, series=series)

    def _sampled_metrics(self, stop_time: float) -> dict[str, float]:
        rows = self._sample(self._signal_names, stop_time)
        signals = dict(zip(self._signal_names, rows.T))
        return {m.name: _reduce(signals[m.output], m.reduction) for m in self._sampled}

    def _sample(self, names: list[str], stop_time: float, every: int = 1) -> np.ndarray:
        """Numeric variables ``names`` at t = 0, h, 2h, ... up to stop_time (rows), after
        initialization; h is ``every`` output intervals."""
        h = self.spec.output_interval * every
        n = int(stop_time / h + 1e-9)  # the last step ends within the stop time
        rows = [self._values(names)]
        for i in range(n):
            self._fmu.step(i * h, h)
            rows.append(self._values(names))
        return np.array(rows, dtype=float)

    def signals(self, design: dict[str, float], outputs: list[str],
                condition: int = 0, every: int = 1) -> dict[str, np.ndarray]:
        """Time series of ``outputs`` for one design in condition ``condition``, sampled
        every ``every`` output intervals (each sample a communication point: coarser
        sampling costs fewer FMI calls, never an interpolated value)."""
        values = [float(design[n]) for n in self.spec.design_names]
        setup = self._setups[condition]
        self._initialize(values, setup, setup.switched(outputs))
        rows = self._sample(list(outputs), setup.stop_time, every)
        out = {"time": np.arange(rows.shape[0]) * (self.spec.output_interval * every)}
        out.update(zip(outputs, rows.T))
        return out

    def close(self) -> None:
        if self._fmu is not None:
            self._fmu.free()
            self._fmu = None
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> "FmuPlant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
