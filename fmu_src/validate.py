"""``python -m fmu_src validate PATH.fmu``: check an FMU of this project across tools.

Runs every check that applies to the FMU (FMI 2.0 CS ``HalfCarSeat.fmu`` or FMI 3.0
ME + CS ``HalfCarSeat_fmi3.fmu``), prints one line per check, ``PASS``, ``FAIL`` or
``SKIP`` with the reason and the numbers measured, and exits non-zero on any failure:

``fmpy-validate``
    ``fmpy.validation.validate_fmu``: no problems.
``fmutool-check``
    FMU Manipulation Toolbox ``fmutool -input PATH -check`` (XSD and semantic rules): compliant.
``variables``
    Names, value references, units, descriptions and start values are those of
    :mod:`fmu_src.variables` (FMI 3.0: plus the independent variable ``time``).
``cs-bump``
    fmpy, one ``doStep`` of 3 s: the running peaks reproduce MODEL.md's reference numbers
    to their printed digits.
``cs-fmi2-vs-fmi3`` (FMI 3.0)
    Every output after one ``doStep`` of 3 s is bit-identical to the FMI 2.0 FMU's.
``me-vs-cs`` (FMI 3.0)
    fmpy's CVode integrates the Model Exchange interface; ``max|a_p|``, ``max a_p`` and
    ``max|a_v|`` sampled on the 1 ms grid agree with the FMI 2.0 CS FMU's running peaks
    (one ``doStep`` of 3 s) within 0.1 %.
``me-derivatives`` (FMI 3.0)
    ``fmi3GetContinuousStateDerivatives`` (and the derivative variables) equal
    :func:`fmu_src.model.derivative` bit for bit at random states and times.
``libcosim`` (FMI 2.0)
    libcosim (libcosimpy) runs the FMU with 1 ms steps; all outputs at 1, 2, 3 s match
    fmpy's 1 ms run to 1e-9. libcosim reads FMI 1.0/2.0 only, so the FMI 3.0 FMU skips it.
``c-host``
    The native host ``native/host.c`` (compiled with ``cc``; it does not link libpython)
    runs with an empty environment (``env -i``: no ``LD_PRELOAD``, ``PATH`` or
    ``PYTHONHOME``) and ``dlopen``\\ s the FMU's binary and the other FMI version's: one
    ``doStep`` of 3 s gives fmpy's ``a_p_absmax`` and ``a_v_absmax`` bit for bit,
    ``fmiReset`` and rerun gives them again, two instances of each FMU stepped in turn equal
    the same configurations run alone; the FMU's log names its integration path.
``c-host-me`` (FMI 3.0)
    The same host drives Model Exchange with a fixed-step RK4 loop and an adaptive
    Dormand-Prince loop with time events, every output flag pre-set to ``true``: both
    terminate and their ``max|a_p|``, ``max|a_v|`` agree with the CS peaks within 0.1 %.
``c-host-no-python``
    ``HALFCAR_LIBPYTHON`` names a library that does not exist: instantiate returns NULL and
    the log lists what was tried; the host exits normally.
``c-host-other-python``
    Each other Python 3 on the machine (``python3.X`` on PATH, pyenv's versions) is chosen
    with ``HALFCAR_LIBPYTHON``: the FMU gives fmpy's numbers, or (older than the FMU's
    Python code supports) is refused at instantiate with a log message.
``one-process``
    fmpy, one Python process: two instances with different ``k_p`` and the other FMI
    version's FMU, stepped in turn, equal their runs alone, bit for bit.
``reset-rerun``
    ``fmiReset`` and a second run give bit-identical outputs (FMI 3.0: CS and ME).
``capability ...``
    Every capability flag the FMU advertises is exercised (state get/set, serialization,
    variable communication step size; per interface); a flag advertised but not
    exercised here fails.

An FMI 3.0 FMU is compared with an FMI 2.0 FMU: ``--reference PATH``, or one built from
this working tree into a temporary folder (and the FMI 2.0 FMU's one-process checks use
``--partner PATH`` or a freshly built FMI 3.0 FMU).
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from . import chost, model, shim, variables

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"
T_END = model.T_END
#: ME vs CS agreement of the peaks (relative).
ME_TOLERANCE = 1e-3
#: libcosim vs fmpy agreement of the outputs (absolute).
LIBCOSIM_TOLERANCE = 1e-9
#: k_p of the second configuration in the independence checks (the paper's optimum).
K_P_OTHER = 105000.0
#: MODEL.md reference numbers, un-optimized design: name -> printed value.
MODEL_MD_REFERENCE = {"a_p_max": "6.3968", "a_p_absmax": "6.4617", "a_v_absmax": "7.3695",
                      "tire_defl_f_absmax": "0.01661", "tire_defl_r_absmax": "0.02071"}


@dataclass
class Result:
    """Outcome of one check."""
    check: str
    status: str
    detail: str
    seconds: float = 0.0

    def line(self) -> str:
        return f"{self.status} {self.check}: {self.detail} [{self.seconds:.1f} s]"


class Skip(Exception):
    """The check cannot run here (tool missing, not applicable); the message says why."""


class Fail(Exception):
    """The check ran and found a problem."""


def _require(condition: bool, message: str):
    if not condition:
        raise Fail(message)


# -- FMUs -------------------------------------------------------------------------------------

class Fmu:
    """An FMU extracted into ``workdir``, with its model description and value references."""

    def __init__(self, path: Path | str, workdir: Path):
        import fmpy
        self.path = Path(path)
        self.md = fmpy.read_model_description(str(self.path))
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.dir = Path(tempfile.mkdtemp(prefix=f"fmi{self.version}_", dir=workdir))
        with zipfile.ZipFile(self.path) as zf:
            zf.extractall(self.dir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.cs = self.md.coSimulation
        self.me = self.md.modelExchange
        self.token = self.md.guid
        self.label = f"FMI {self.md.fmiVersion}"
        self._serial = 0

    @property
    def binary(self) -> Path:
        ident = (self.cs or self.me).modelIdentifier
        platform = "linux64" if self.version == 2 else "x86_64-linux"
        return self.dir / "binaries" / platform / f"{ident}.so"

    def _name(self, prefix):
        self._serial += 1
        return f"{prefix}{self._serial}"

    # Co-Simulation through fmpy

    def slave(self, params: Optional[dict] = None, name: str = "cs"):
        """An initialized co-simulation instance with ``params`` set."""
        if self.version == 2:
            from fmpy.fmi2 import FMU2Slave
            inst = FMU2Slave(guid=self.token, unzipDirectory=str(self.dir),
                             modelIdentifier=self.cs.modelIdentifier,
                             instanceName=self._name(name))
            inst.instantiate()
        else:
            from fmpy.fmi3 import FMU3Slave
            inst = FMU3Slave(guid=self.token, unzipDirectory=str(self.dir),
                             modelIdentifier=self.cs.modelIdentifier,
                             instanceName=self._name(name))
            inst.instantiate()
        self.initialize(inst, params)
        return inst

    def initialize(self, inst, params: Optional[dict] = None):
        params = params or {}
        if params:
            self.set(inst, params)
        if self.version == 2:
            inst.setupExperiment(startTime=0.0)
            inst.enterInitializationMode()
            inst.exitInitializationMode()
        else:
            inst.enterInitializationMode(startTime=0.0)
            inst.exitInitializationMode()

    def set(self, inst, values: dict):
        vrs = [self.vr[n] for n in values]
        if self.version == 2:
            inst.setReal(vrs, list(values.values()))
        else:
            inst.setFloat64(vrs, list(values.values()))

    def get(self, inst, names) -> list:
        vrs = [self.vr[n] for n in names]
        return list(inst.getReal(vrs) if self.version == 2 else inst.getFloat64(vrs))

    def step(self, inst, t, h):
        if self.version == 2:
            status = inst.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        else:
            status = inst.doStep(t, h)
        return status

    def run(self, params: Optional[dict] = None, steps=((0.0, T_END),)) -> dict:
        """Outputs after the given ``(t, h)`` steps from a fresh instance."""
        inst = self.slave(params)
        try:
            for t, h in steps:
                self.step(inst, t, h)
            return dict(zip(self.outputs, self.get(inst, self.outputs)))
        finally:
            inst.terminate()
            free_instance(inst)

    # Model Exchange through fmpy (FMI 3.0)

    def model_instance(self, name: str = "me"):
        """An FMI 3.0 ME instance, initialized and in continuous-time mode."""
        from fmpy.fmi3 import FMU3Model
        inst = FMU3Model(guid=self.token, unzipDirectory=str(self.dir),
                         modelIdentifier=self.me.modelIdentifier, instanceName=self._name(name))
        inst.instantiate()
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        inst.updateDiscreteStates()
        inst.enterContinuousTimeMode()
        return inst


def free_instance(inst):
    """``fmiFreeInstance`` without unloading the binary (see :func:`check_host_exit`)."""
    if hasattr(inst, "fmi2FreeInstance"):
        inst.fmi2FreeInstance(inst.component)
    else:
        inst.fmi3FreeInstance(inst.component)


def chunks(n: int, h: float):
    return tuple((i * h, h) for i in range(n))


def _same(a: dict, b: dict) -> list:
    """Names whose values differ (bitwise; NaN equals NaN)."""
    return [k for k in a if not (a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])))]


def _rel(a, b):
    return abs(a - b) / abs(b)


# -- checks -----------------------------------------------------------------------------------

def check_fmpy_validate(ctx):
    import fmpy
    from fmpy.validation import validate_fmu
    problems = validate_fmu(str(ctx.fmu.path))
    _require(not problems, f"{len(problems)} problem(s): " + "; ".join(problems[:5]))
    return f"no problems (fmpy {fmpy.__version__})"


def check_fmutool(ctx):
    try:
        import fmu_manipulation_toolbox  # noqa: F401
        from fmu_manipulation_toolbox.version import __version__ as fmt_version
    except ImportError:
        raise Skip("FMU Manipulation Toolbox missing: pip install fmu-manipulation-toolbox")
    code = ("import sys; from fmu_manipulation_toolbox.cli.fmutool import fmutool; "
            "sys.argv[0] = 'fmutool'; fmutool()")
    proc = subprocess.run([sys.executable, "-c", code, "-input", str(ctx.fmu.path), "-check"],
                          capture_output=True, text=True, timeout=120)
    text = proc.stdout + proc.stderr
    errors = [ln.strip() for ln in text.splitlines() if ln.startswith(("ERROR", "FATAL"))]
    compliant = f"compliant with FMI-{ctx.fmu.md.fmiVersion}" in text
    semantic = "No semantic error" in text
    _require(proc.returncode == 0 and compliant and semantic and not errors,
             f"fmutool -check exit {proc.returncode}: " + "; ".join(errors[:5]))
    return (f"fmutool {fmt_version} -check: XSD compliant with FMI-{ctx.fmu.md.fmiVersion}, "
            f"no semantic error")


def check_variables(ctx):
    fmu = ctx.fmu
    mvs = list(fmu.md.modelVariables)
    rows = list(variables.VARIABLES)
    problems = []
    if fmu.version == 3:
        extra = [v for v in mvs if v.name not in variables.BY_NAME]
        if [(v.name, v.causality) for v in extra] != [("time", "independent")]:
            problems.append(f"unexpected extra variables {[v.name for v in extra]}")
        mvs = [v for v in mvs if v.name in variables.BY_NAME]
    if [v.name for v in mvs] != [r.name for r in rows]:
        problems.append("variable names/order differ from fmu_src.variables")
    for mv, row in zip(mvs, rows):
        if mv.valueReference != rows.index(row):
            problems.append(f"{row.name}: valueReference {mv.valueReference}")
        if not row.integer and mv.unit != row.unit:
            problems.append(f"{row.name}: unit {mv.unit!r} != {row.unit!r}")
        desc = row.description
        if fmu.version == 3 and row.name in model.METRIC_NAMES:
            desc += " (Co-Simulation only: NaN once the FMU runs as Model Exchange)"
        if mv.description != desc:
            problems.append(f"{row.name}: description differs")
        if row.kind in ("parameter", "input"):
            start = None if mv.start is None else float(mv.start)
            if start != float(row.start):
                problems.append(f"{row.name}: start {mv.start} != {row.start}")
    _require(not problems, "; ".join(problems[:6]))
    return f"{len(rows)} variables as in fmu_src/variables.py (names, units, descriptions, starts)"


def check_cs_bump(ctx):
    peaks = ctx.cs_peaks(ctx.fmu)
    bad = []
    for name, printed in MODEL_MD_REFERENCE.items():
        digits = len(printed.split(".")[1])
        if round(peaks[name], digits) != float(printed):
            bad.append(f"{name} = {peaks[name]:.6g} (MODEL.md {printed})")
    _require(not bad, "; ".join(bad))
    return ("one doStep of 3 s: a_p_max %.6f, a_p_absmax %.6f, a_v_absmax %.6f, tire %.5f/%.5f m "
            "= MODEL.md to its printed digits" % tuple(
                peaks[n] for n in ("a_p_max", "a_p_absmax", "a_v_absmax",
                                   "tire_defl_f_absmax", "tire_defl_r_absmax")))


def check_cs_fmi2_vs_fmi3(ctx):
    ref = ctx.reference()
    a, b = ctx.cs_outputs(ctx.fmu), ctx.cs_outputs(ref)
    diff = _same(b, a)
    _require(not diff, "outputs differ: " + ", ".join(f"{k} {a[k]!r} vs {b[k]!r}" for k in diff[:4]))
    return (f"all {len(a)} outputs after one doStep of 3 s bit-identical to the FMI 2.0 FMU "
            f"(a_p_absmax {a['a_p_absmax']!r})")


def me_peaks(fmu: Fmu, rtol: float = 1e-8):
    """Peaks of a CVode ME run sampled on the 1 ms grid (event rows dropped)."""
    import fmpy
    import numpy as np
    from fmpy.fmi3 import FMU3Model
    inst = FMU3Model(guid=fmu.token, unzipDirectory=str(fmu.dir),
                     modelIdentifier=fmu.me.modelIdentifier, instanceName="me_peaks")
    inst.instantiate()
    try:
        res = fmpy.simulate_fmu(str(fmu.dir), model_description=fmu.md, fmi_type="ModelExchange",
                                fmu_instance=inst, solver="CVode", start_time=0.0, stop_time=T_END,
                                output_interval=1e-3, relative_tolerance=rtol,
                                output=["a_p", "a_v", "a_p_absmax"])
    finally:
        free_instance(inst)
    grid = np.abs(res["time"] * 1000.0 - np.round(res["time"] * 1000.0)) < 1e-6
    t = res["time"][grid]
    _, first = np.unique(np.round(t * 1000.0), return_index=True)  # one row per grid point
    rows = res[grid][first]
    return {"a_p_absmax": float(np.abs(rows["a_p"]).max()),
            "a_p_max": float(rows["a_p"].max()),
            "a_v_absmax": float(np.abs(rows["a_v"]).max()),
            "samples": len(rows), "rows": len(res),
            "peak_outputs_nan": bool(np.isnan(res["a_p_absmax"][1:]).all())}


def check_me_vs_cs(ctx):
    ref = ctx.cs_peaks(ctx.reference())
    me = me_peaks(ctx.fmu)
    rel = {n: _rel(me[n], ref[n]) for n in ("a_p_absmax", "a_p_max", "a_v_absmax")}
    _require(me["samples"] == round(T_END * 1000) + 1, f"{me['samples']} samples on the 1 ms grid")
    _require(all(r <= ME_TOLERANCE for r in rel.values()),
             "; ".join(f"{n}: ME {me[n]:.7g} vs CS {ref[n]:.7g} ({rel[n]:.2e})" for n in rel))
    _require(me["peak_outputs_nan"], "the CS-only peak outputs are not NaN in ME")
    return ("CVode rtol 1e-8, %d samples: " % me["samples"] + ", ".join(
        f"{n} {me[n]:.7f} vs {ref[n]:.7f} (rel {rel[n]:.1e})" for n in rel)
        + f" <= {ME_TOLERANCE:g}; peak outputs NaN in ME as documented")


def _road_u(r, t):
    from .road import ROAD_BUMP
    return model.road_at(ROAD_BUMP, r, t)


def check_me_derivatives(ctx, n: int = 5, seed: int = 2019):
    fmu = ctx.fmu
    derivs = [d.variable for d in fmu.md.derivatives]
    _require([d.derivative.name for d in derivs] == list(model.STATE_NAMES),
             f"states {[d.derivative.name for d in derivs]}")
    inst = fmu.model_instance()
    try:
        nx = inst.getNumberOfContinuousStates()
        _require(nx == 10, f"{nx} continuous states")
        p = model.parameter_tuple({})
        r = model.bump_road(p)
        rng = random.Random(seed)
        for _ in range(n):
            y = tuple(rng.uniform(-0.05, 0.05) for _ in range(5)) + tuple(
                rng.uniform(-0.5, 0.5) for _ in range(5))
            t = rng.uniform(0.0, 0.8)
            inst.setTime(t)
            x = (ctypes.c_double * 10)(*y)
            inst.setContinuousStates(x, 10)
            dx = (ctypes.c_double * 10)()
            inst.getContinuousStateDerivatives(dx, 10)
            expect = model.derivative(y, p, _road_u(r, t))
            _require(list(dx) == list(expect),
                     f"t={t}: fmi3GetContinuousStateDerivatives {list(dx)} != {list(expect)}")
            via_vars = inst.getFloat64([d.valueReference for d in derivs])
            _require(list(via_vars) == list(expect), f"t={t}: derivative variables differ")
            back = (ctypes.c_double * 10)()
            inst.getContinuousStates(back, 10)
            _require(list(back) == list(y), "fmi3GetContinuousStates does not return the states set")
        inst.terminate()
    finally:
        free_instance(inst)
    return (f"{n} random states/times: fmi3GetContinuousStateDerivatives and the 10 derivative "
            f"variables == fmu_src.model.derivative bit for bit")


_LIBCOSIM_SCRIPT = r"""
import json, sys
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
path, names = sys.argv[1], sys.argv[2].split(",")
ex = CosimExecution.from_step_size(step_size=int(1e6))   # 1 ms, in ns
idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="halfcar"))
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
refs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
out = {}
for k in (1, 2, 3):
    if not ex.step(1000):
        sys.exit("libcosim step failed: %s" % ex.status())
    out[k] = obs.last_real_values(idx, [refs[n] for n in names])
print("RESULT " + json.dumps(out))
"""


def check_libcosim(ctx):
    fmu = ctx.fmu
    if fmu.version != 2:
        raise Skip("not applicable: libcosim (libcosimpy) loads FMI 1.0/2.0 FMUs only "
                   "(the FMI 3.0 FMU is checked in fmpy and the C host)")
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        raise Skip("libcosimpy missing: pip install libcosimpy")
    names = fmu.outputs
    proc = subprocess.run([sys.executable, "-c", _LIBCOSIM_SCRIPT, str(fmu.path), ",".join(names)],
                          capture_output=True, text=True, timeout=300)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    _require(proc.returncode == 0 and lines,
             f"libcosim run failed (exit {proc.returncode}): {proc.stderr.strip()[-300:]}")
    cosim = {int(k): v for k, v in json.loads(lines[0][7:]).items()}
    inst = fmu.slave()
    worst, where = 0.0, ""
    try:
        for i in range(3000):
            fmu.step(inst, i * 1e-3, 1e-3)
            if (i + 1) % 1000 == 0:
                k = (i + 1) // 1000
                for name, a, b in zip(names, fmu.get(inst, names), cosim[k]):
                    if abs(a - b) > worst:
                        worst, where = abs(a - b), f"{name} at {k} s"
    finally:
        inst.terminate()
        free_instance(inst)
    _require(worst <= LIBCOSIM_TOLERANCE, f"max |libcosim - fmpy| = {worst:.3e} ({where})")
    return (f"1 ms steps, {len(names)} outputs at 1/2/3 s: max |libcosim - fmpy| = {worst:.1e} "
            f"<= {LIBCOSIM_TOLERANCE:g}; a_p_absmax {cosim[3][names.index('a_p_absmax')]:.12f}")


def _host(ctx) -> Path:
    """The compiled native host (``native/host.c``), once per validation."""
    if "host" not in ctx._cache:
        try:
            ctx._cache["host"] = chost.compile_host(ctx.workdir / "host")
        except chost.HostError as error:
            raise Skip(str(error))
    return ctx._cache["host"]


def _host_spec(fmu: Fmu) -> str:
    if not (fmu.binary.parent / shim.INNER_NAME).is_file():
        raise Skip(f"{fmu.path.name} was built without the native shim (no C compiler at build "
                   f"time): it loads in Python hosts only")
    return chost.spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token, fmu.vr)


def check_c_host(ctx):
    """Co-simulation from a C process with an empty environment: the numbers fmpy gives."""
    exe = _host(ctx)
    fmus = [ctx.fmu] + ([ctx.partner()] if ctx.partner() is not None else [])
    run = chost.run(exe, "cs", [_host_spec(f) for f in fmus], cwd=ctx.workdir)
    _require(run.returncode == 0, f"host exit {run.returncode}: {run.tail()}")
    got = run.values
    problems, parts = [], []
    for i, fmu in enumerate(fmus):
        fm = ctx.cs_peaks(fmu)
        fm_pair = (fm["a_p_absmax"], fm["a_v_absmax"])
        single = got[("single", i)]
        if single != fm_pair:
            problems.append(f"{fmu.label}: C a_p_absmax {single[0]!r} != fmpy {fm_pair[0]!r}")
        if got[("reset", i)] != single:
            problems.append(f"{fmu.label}: rerun after fmiReset differs")
        for cfg in ("default", "kp"):
            if got[(f"together_{cfg}", i)] != got[(f"solo_{cfg}", i)]:
                problems.append(f"{fmu.label}: {cfg} instance differs when run beside the others")
        if got[("solo_kp", i)] == got[("solo_default", i)]:
            problems.append(f"{fmu.label}: k_p = {K_P_OTHER:g} did not change the result")
        parts.append(f"{fmu.label} max|a_p| {single[0]:.6f} max|a_v| {single[1]:.6f} (= fmpy bit for "
                     f"bit), 3 s in {got[('seconds_first', i)][0]:.3f} s first (Python start, kernel "
                     f"load) and {1e3 * got[('seconds_rerun', i)][0]:.2f} ms after fmiReset")
    _require(not problems, "; ".join(problems))
    ctx._cache["c_host"] = got  # the memory-callback count, for its capability check
    _require(run.kernel, f"the FMU did not log its integration path: {run.tail()}")
    return ("C host (no libpython linked), empty environment, no LD_PRELOAD: " + "; ".join(parts)
            + f"; kernel: {run.kernel}; reset+rerun identical; {2 * len(fmus)} instances of "
              f"{len(fmus)} FMU(s) in one process stepped in turn = alone")


def check_c_host_me(ctx):
    """FMI 3.0 Model Exchange from the C host, flags pre-set to true: terminates, matches CS."""
    exe = _host(ctx)
    spec = _host_spec(ctx.fmu)
    cs = ctx.cs_peaks(ctx.reference())
    parts, problems = [], []
    for mode in ("me-fixed", "me-adaptive"):
        try:
            run = chost.run(exe, mode, [spec], cwd=ctx.workdir, timeout=120)
        except subprocess.TimeoutExpired:
            problems.append(f"{mode}: did not terminate in 120 s")
            continue
        if run.returncode != 0:
            problems.append(f"{mode}: host exit {run.returncode}: {run.tail(300)}")
            continue
        a_p, a_v = run.values[("me", 0)]
        accepted, rejected, events = run.values[("steps", 0)]
        err = max(_rel(a_p, cs["a_p_absmax"]), _rel(a_v, cs["a_v_absmax"]))
        if err > ME_TOLERANCE:
            problems.append(f"{mode}: peaks {a_p:.6f}, {a_v:.6f} differ from CS by {err:.2e}")
        parts.append(f"{mode} max|a_p| {a_p:.6f} max|a_v| {a_v:.6f} (vs CS {err:.1e}; {accepted:.0f} "
                     f"steps, {rejected:.0f} rejected, {events:.0f} event iterations)")
    _require(not problems, "; ".join(problems))
    return "C host ME, every output flag pre-set to true, terminates: " + "; ".join(parts)


def check_c_host_no_python(ctx):
    """No usable libpython: instantiate fails with a log of what was tried; the host lives."""
    exe = _host(ctx)
    missing = ctx.workdir / "no-such-python" / "libpython3.so"
    run = chost.run(exe, "cs", [_host_spec(ctx.fmu)], env={shim.OVERRIDE_ENV: str(missing)},
                    cwd=ctx.workdir)
    _require(run.returncode == 4, f"host exit {run.returncode} (want 4: instantiate failed, "
                                  f"reported): {run.tail()}")
    _require(str(missing) in run.log and "tried" in run.log and "nstantiate" in run.log,
             f"the log does not say what was tried: {run.tail()}")
    line = next(ln for ln in run.log.splitlines() if str(missing) in ln).strip()
    return f"{shim.OVERRIDE_ENV}={missing.name} in another folder: instantiate returns NULL, log: {line!r}"


def check_c_host_other_python(ctx):
    """The FMU in the C host on every other Python 3 here: same numbers, or a clean refusal."""
    others = chost.other_pythons()
    if not others:
        raise Skip("no other Python 3 with a shared libpython on this machine")
    exe = _host(ctx)
    spec = _host_spec(ctx.fmu)
    want = ctx.cs_peaks(ctx.fmu)
    want = (want["a_p_absmax"], want["a_v_absmax"])
    oldest = shim.MIN_PYTHON[ctx.fmu.version]
    ran, refused, problems = [], [], []
    for other in others:
        version = other.version
        run = chost.run(exe, "cs", [spec], env={shim.OVERRIDE_ENV: str(other.libpython)},
                        cwd=ctx.workdir)
        if other.version_info < oldest:
            if run.returncode == 4 and "is not supported by this FMU" in run.log:
                refused.append(version)
            else:
                problems.append(f"{version}: want a refusal at instantiate, got exit "
                                f"{run.returncode}: {run.tail(200)}")
        elif run.returncode != 0:
            problems.append(f"{version}: host exit {run.returncode}: {run.tail(200)}")
        elif run.values[("single", 0)] != want:
            problems.append(f"{version}: max|a_p| {run.values[('single', 0)][0]!r} != fmpy {want[0]!r}")
        else:
            ran.append(f"{version} ({run.kernel.split(';')[0]}, "
                       f"{1e3 * run.values[('seconds_rerun', 0)][0]:.0f} ms per 3 s)")
    _require(not problems, "; ".join(problems))
    _require(ran, "no other Python could run the FMU")
    return (f"{shim.OVERRIDE_ENV} = another Python's libpython: {', '.join(ran)}: same numbers as fmpy; "
            + (f"refused at instantiate, with a log message: {', '.join(refused)} "
               f"(needs {oldest[0]}.{oldest[1]}+)" if refused else "none refused"))


def check_one_process(ctx):
    fmu = ctx.fmu
    other = ctx.partner()
    steps = chunks(6, 0.5)
    configs = [(fmu, {}), (fmu, {"k_p": K_P_OTHER})] + ([(other, {})] if other else [])
    alone = [f.run(p, steps) for f, p in configs]
    insts = [f.slave(p) for f, p in configs]
    try:
        for t, h in steps:
            for (f, _), inst in zip(configs, insts):
                f.step(inst, t, h)
        together = [dict(zip(f.outputs, f.get(inst, f.outputs))) for (f, _), inst in zip(configs, insts)]
    finally:
        for inst in insts:
            inst.terminate()
            free_instance(inst)
    for k, (a, b) in enumerate(zip(alone, together)):
        diff = _same(a, b)
        _require(not diff, f"configuration {k} differs when run beside the others: {diff[:4]}")
    _require(alone[0]["a_p_absmax"] != alone[1]["a_p_absmax"], "k_p had no effect")
    if other is None:
        raise Skip("two instances independent, but no FMU of the other FMI version to load beside it "
                   "(pythonfmu/pythonfmu3 missing)")
    return (f"fmpy, 2 instances (k_p default / {K_P_OTHER:g}) + the {other.label} FMU stepped in turn: "
            f"all outputs bit-identical to their runs alone")


def check_reset_rerun(ctx):
    fmu = ctx.fmu
    notes = []
    inst = fmu.slave()
    try:
        fmu.step(inst, 0.0, T_END)
        first = dict(zip(fmu.outputs, fmu.get(inst, fmu.outputs)))
        inst.reset()
        fmu.initialize(inst)
        fmu.step(inst, 0.0, T_END)
        second = dict(zip(fmu.outputs, fmu.get(inst, fmu.outputs)))
        inst.terminate()
    finally:
        free_instance(inst)
    diff = _same(first, second)
    _require(not diff, f"CS outputs differ after reset: {diff[:4]}")
    notes.append(f"CS: all {len(first)} outputs")
    if fmu.me is not None:
        import fmpy
        import numpy as np
        from fmpy.fmi3 import FMU3Model
        m = FMU3Model(guid=fmu.token, unzipDirectory=str(fmu.dir),
                      modelIdentifier=fmu.me.modelIdentifier, instanceName="me_reset")
        m.instantiate()
        try:
            runs = []
            for k in range(2):
                if k:
                    m.reset()
                runs.append(fmpy.simulate_fmu(str(fmu.dir), model_description=fmu.md,
                                              fmi_type="ModelExchange", fmu_instance=m,
                                              stop_time=T_END, output_interval=1e-3,
                                              relative_tolerance=1e-8,
                                              output=["a_p", "a_v", "x_p", "theta"]))
        finally:
            free_instance(m)
        a, b = runs
        same = a.shape == b.shape and all(np.array_equal(a[n], b[n]) for n in a.dtype.names)
        _require(same, "ME (CVode) trajectories differ after fmi3Reset")
        notes.append(f"ME: CVode trajectory of {len(a)} rows")
    return "fmiReset + rerun bit-identical (" + "; ".join(notes) + ")"


_EXIT_SCRIPT = r"""
import sys, fmpy
path, fmi_type = sys.argv[1], sys.argv[2]
for _ in range(2):
    fmpy.simulate_fmu(path, fmi_type=fmi_type, stop_time=3.0,
                      **({"step_size": 3.0} if fmi_type == "CoSimulation" else {"output_interval": 0.01}))
print("simulated")
"""


def check_host_exit(ctx):
    """A host that unloads the FMU's binary (fmpy.simulate_fmu does) must still exit cleanly."""
    fmu = ctx.fmu
    kinds = [k for k, i in (("CoSimulation", fmu.cs), ("ModelExchange", fmu.me)) if i is not None]
    runs, bad = 0, []
    for attempt in range(2):
        for kind in kinds:
            proc = subprocess.run([sys.executable, "-c", _EXIT_SCRIPT, str(fmu.path), kind],
                                  capture_output=True, text=True, timeout=300)
            runs += 1
            if proc.returncode != 0 or "simulated" not in proc.stdout:
                tail = (proc.stderr.strip().splitlines() or [""])[-1]
                bad.append(f"{kind} exit {proc.returncode} ({tail[:120]})")
    _require(not bad, f"{len(bad)} of {runs} fmpy.simulate_fmu processes did not exit cleanly "
                      f"after unloading the FMU binary: " + "; ".join(bad[:3]))
    return (f"{runs} fresh processes ({', '.join(kinds)}), fmpy.simulate_fmu twice each "
            f"(load + unload of the binary): exit status 0")


# -- capabilities -----------------------------------------------------------------------------

def interface_flags(fmu: Fmu) -> dict:
    """``{"CS"|"ME": {attribute: value}}`` of the interface elements of modelDescription.xml."""
    from xml.etree import ElementTree
    root = ElementTree.fromstring((fmu.dir / "modelDescription.xml").read_bytes())
    out = {}
    for kind, tag in (("ME", "ModelExchange"), ("CS", "CoSimulation")):
        node = root.find(tag)
        if node is not None:
            out[kind] = {k: v for k, v in node.attrib.items()
                         if k not in ("modelIdentifier", "sourceFileName")}
    return out


def _advertised(value: str) -> bool:
    if value in ("true", "false"):
        return value == "true"
    try:
        return float(value) != 0.0
    except ValueError:
        return True


def cap_state_cs(ctx):
    fmu = ctx.fmu
    inst = fmu.slave()
    try:
        fmu.step(inst, 0.0, 1.0)
        state = inst.getFMUState()
        fmu.step(inst, 1.0, 2.0)
        after = fmu.get(inst, fmu.outputs)
        inst.setFMUState(state)
        fmu.step(inst, 1.0, 2.0)
        again = fmu.get(inst, fmu.outputs)
        inst.freeFMUState(state)
        inst.terminate()
    finally:
        free_instance(inst)
    _require(after == again, "continuing from the restored state gives different outputs")
    return "getFMUState at 1 s, step to 3 s, setFMUState, step again: all outputs bit-identical"


def cap_serialize_cs(ctx):
    fmu = ctx.fmu
    inst = fmu.slave()
    try:
        fmu.step(inst, 0.0, 1.0)
        state = inst.getFMUState()
        blob = inst.serializeFMUState(state)
        inst.freeFMUState(state)
        fmu.step(inst, 1.0, 2.0)
        after = fmu.get(inst, fmu.outputs)
        inst.terminate()
    finally:
        free_instance(inst)
    fresh = fmu.slave({"k_p": K_P_OTHER})  # a different configuration: the state must carry it
    try:
        state = fresh.deserializeFMUState(blob)
        fresh.setFMUState(state)
        fresh.freeFMUState(state)
        fmu.step(fresh, 1.0, 2.0)
        again = fmu.get(fresh, fmu.outputs)
        fresh.terminate()
    finally:
        free_instance(fresh)
    _require(after == again, "a fresh instance continuing from the deserialized state differs")
    return (f"state at 1 s serialized ({len(blob)} bytes), restored into a fresh instance "
            f"(other k_p), step to 3 s: all outputs bit-identical")


def cap_variable_step(ctx):
    fmu = ctx.fmu
    pattern = (0.0007, 0.0013, 0.001, 0.0025, 0.0005, 0.004, 0.0002)
    steps, t = [], 0.0
    while t < T_END - 1e-12:
        h = min(pattern[len(steps) % len(pattern)], T_END - t)
        steps.append((t, h))
        t += h
    varied = fmu.run(steps=steps)
    ref = ctx.cs_outputs(fmu)
    rel = {n: _rel(varied[n], ref[n]) for n in ("a_p_absmax", "a_v_absmax", "a_p_max")}
    _require(all(r < 1e-3 for r in rel.values()), f"peaks moved: {rel}")
    return (f"{len(steps)} steps of 0.2-4 ms: a_p_absmax {varied['a_p_absmax']:.6f}, a_v_absmax "
            f"{varied['a_v_absmax']:.6f} (rel. to one 3 s step <= {max(rel.values()):.1e})")


def cap_state_me(ctx, serialize: bool):
    fmu = ctx.fmu
    p = model.parameter_tuple({})
    r = model.bump_road(p)
    y1 = (0.01, -0.02, 0.015, 0.005, 0.003, 0.2, -0.1, 0.3, 0.05, -0.04)
    y2 = tuple(-v for v in y1)
    inst = fmu.model_instance()
    try:
        inst.setTime(0.2)
        inst.setContinuousStates((ctypes.c_double * 10)(*y1), 10)
        state = inst.getFMUState()
        blob = inst.serializeFMUState(state) if serialize else None
        inst.setTime(0.7)
        inst.setContinuousStates((ctypes.c_double * 10)(*y2), 10)
        target = inst
        if serialize:
            inst.freeFMUState(state)
            target = fmu.model_instance()
            state = target.deserializeFMUState(blob)
        target.setFMUState(state)
        target.freeFMUState(state)
        x = (ctypes.c_double * 10)()
        dx = (ctypes.c_double * 10)()
        target.getContinuousStates(x, 10)
        target.getContinuousStateDerivatives(dx, 10)
        t_now = target.getFloat64([fmu.vr["time"]])[0]
        if target is not inst:
            free_instance(target)
    finally:
        free_instance(inst)
    _require(list(x) == list(y1) and t_now == 0.2, f"restored state {list(x)} at t={t_now}")
    _require(list(dx) == list(model.derivative(y1, p, _road_u(r, 0.2))),
             "derivatives after restoring differ from fmu_src.model.derivative")
    how = f"serialized ({len(blob)} bytes) into a fresh instance" if serialize else "restored"
    return f"ME state (t = 0.2 s, 10 states) {how}: states, time and derivatives as saved"


def cap_no_memory_functions(ctx):
    got = ctx._cache.get("c_host")
    if got is None:
        raise Skip("exercised by the c-host check, which did not run")
    calls = int(got[("memory_callbacks", 0)][0])
    _require(calls == 0, f"the FMU called the host's allocateMemory/freeMemory {calls} times")
    return "c-host passed counting allocateMemory/freeMemory callbacks: 0 calls over all its runs"


def check_capabilities(ctx) -> list:
    """One check per capability the FMU advertises, per interface (read from the XML)."""
    results = []
    exercise = {
        ("CS", "cangetandsetfmustate"): cap_state_cs,
        ("CS", "canserializefmustate"): cap_serialize_cs,
        ("CS", "canhandlevariablecommunicationstepsize"): cap_variable_step,
        ("CS", "cannotusememorymanagementfunctions"): cap_no_memory_functions,
        ("ME", "cangetandsetfmustate"): lambda c: cap_state_me(c, False),
        ("ME", "canserializefmustate"): lambda c: cap_state_me(c, True),
    }
    for kind, flags in interface_flags(ctx.fmu).items():
        quiet = []
        for flag, value in flags.items():
            name = f"capability {flag} ({kind})"
            if not _advertised(value):
                quiet.append(flag)
            elif flag == "needsExecutionTool":
                results.append(Result(name, PASS, "a Python 3 installation on the host: the FMU's "
                                                  "binary finds and starts it (c-host checks)"))
            elif (kind, flag.lower()) in exercise:
                results.append(_run(name, exercise[(kind, flag.lower())], ctx))
            else:
                results.append(Result(name, FAIL, f"advertised ({value}) but not exercised by "
                                                  f"this validator"))
        note = ("; canBeInstantiatedOnlyOncePerProcess=false: several instances per process "
                "exercised by one-process and c-host" if "canBeInstantiatedOnlyOncePerProcess"
                in quiet else "")
        results.append(Result(f"capability flags ({kind})", PASS,
                              "not advertised: " + ", ".join(quiet) + note))
    return results


# -- driver -----------------------------------------------------------------------------------

class Context:
    """The FMU under test, its comparison FMUs (built on demand) and cached runs."""

    def __init__(self, path, workdir: Path, reference=None, partner=None):
        self.workdir = workdir
        self.fmu = Fmu(path, workdir)
        self._reference_path = reference
        self._partner_path = partner
        self._cache = {}

    def _built(self, version: int, given) -> Optional[Fmu]:
        key = ("fmu", version)
        if key not in self._cache:
            if given is not None:
                self._cache[key] = Fmu(given, self.workdir)
            else:
                from . import build
                out = Path(tempfile.mkdtemp(prefix=f"build{version}_", dir=self.workdir))
                try:
                    path = build.build(out) if version == 2 else build.build_fmi3(out)
                except ImportError as error:
                    if version == 2:
                        raise Skip(f"cannot build the FMI 2.0 reference: {error}")
                    self._cache[key] = None
                    return None
                self._cache[key] = Fmu(path, self.workdir)
        return self._cache[key]

    def reference(self) -> Fmu:
        """The FMI 2.0 FMU (the FMU itself if it is one)."""
        if self.fmu.version == 2:
            return self.fmu
        return self._built(2, self._reference_path)

    def partner(self) -> Optional[Fmu]:
        """An FMU of the other FMI version, to share the process with."""
        if self.fmu.version == 3:
            return self.reference()
        return self._built(3, self._partner_path)

    def cs_outputs(self, fmu: Fmu) -> dict:
        key = ("cs", str(fmu.path))
        if key not in self._cache:
            self._cache[key] = fmu.run()
        return self._cache[key]

    def cs_peaks(self, fmu: Fmu) -> dict:
        return {n: v for n, v in self.cs_outputs(fmu).items() if n in model.METRIC_NAMES}


def _run(name: str, fn: Callable, ctx) -> Result:
    t0 = time.perf_counter()
    try:
        detail, status = fn(ctx), PASS
    except Skip as why:
        detail, status = str(why), SKIP
    except Fail as why:
        detail, status = str(why), FAIL
    except Exception as error:  # a crashing tool is a failed check, with its message
        detail, status = f"{type(error).__name__}: {error}", FAIL
    return Result(name, status, detail, time.perf_counter() - t0)


CHECKS = [
    ("fmpy-validate", check_fmpy_validate, None),
    ("fmutool-check", check_fmutool, None),
    ("variables", check_variables, None),
    ("cs-bump", check_cs_bump, None),
    ("cs-fmi2-vs-fmi3", check_cs_fmi2_vs_fmi3, 3),
    ("me-vs-cs", check_me_vs_cs, 3),
    ("me-derivatives", check_me_derivatives, 3),
    ("libcosim", check_libcosim, None),
    ("c-host", check_c_host, None),
    ("c-host-me", check_c_host_me, 3),
    ("c-host-no-python", check_c_host_no_python, None),
    ("c-host-other-python", check_c_host_other_python, None),
    ("one-process", check_one_process, None),
    ("reset-rerun", check_reset_rerun, None),
    ("host-exit", check_host_exit, None),
]


def validate(path, reference=None, partner=None, echo: Optional[Callable[[str], None]] = print) -> list:
    """Run every applicable check on the FMU at ``path``; return the results (echoed as they come)."""
    results = []

    def emit(result):
        results.append(result)
        if echo is not None:
            echo(result.line())

    with tempfile.TemporaryDirectory(prefix="halfcar_validate_") as tmp:
        try:
            ctx = Context(path, Path(tmp), reference, partner)
        except Exception as error:
            emit(Result("read", FAIL, f"cannot read {path}: {type(error).__name__}: {error}"))
            return results
        if echo is not None:
            interfaces = " + ".join(k for k, i in (("ME", ctx.fmu.me), ("CS", ctx.fmu.cs)) if i)
            echo(f"validating {path}: {ctx.fmu.label} {interfaces}")
        for name, fn, version in CHECKS:
            if version is not None and version != ctx.fmu.version:
                continue
            emit(_run(name, fn, ctx))
        for result in check_capabilities(ctx):
            emit(result)
    return results


def main(argv: Optional[list] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu_src validate",
                                     description="Check an FMU of this project across tools.")
    parser.add_argument("fmu", help="the FMU to check (HalfCarSeat.fmu or HalfCarSeat_fmi3.fmu)")
    parser.add_argument("--reference", help="FMI 2.0 FMU to compare an FMI 3.0 FMU with "
                                            "(default: built from this tree)")
    parser.add_argument("--partner", help="FMI 3.0 FMU loaded beside an FMI 2.0 FMU "
                                          "(default: built from this tree)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    results = validate(args.fmu, reference=args.reference, partner=args.partner)
    counts = {s: sum(r.status == s for r in results) for s in (PASS, FAIL, SKIP)}
    print(f"{counts[PASS]} passed, {counts[FAIL]} failed, {counts[SKIP]} skipped "
          f"in {time.perf_counter() - t0:.1f} s")
    return 1 if counts[FAIL] or not results else 0


def exit_now(code: int):
    """Exit without interpreter finalization: the FMU binaries loaded into this process must
    not decide the exit status (a crash at exit is reported by the host-exit check instead)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_now(main())
