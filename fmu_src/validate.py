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
    A C program (written here, compiled with ``cc``) ``dlopen``\\ s the FMU's binary and the
    other FMI version's, with libpython in ``LD_PRELOAD``: one ``doStep`` of 3 s gives the
    same ``a_p_absmax`` as fmpy, ``fmiReset`` and rerun gives it again, and two instances
    of each FMU stepped in turn in one process equal the same configurations run alone.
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
import sysconfig
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from . import model, variables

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
        if not (row.integer or row.string) and mv.unit != row.unit:
            problems.append(f"{row.name}: unit {mv.unit!r} != {row.unit!r}")
        desc = row.description
        if fmu.version == 3 and row.name in model.METRIC_NAMES:
            desc += " (Co-Simulation only: NaN once the FMU runs as Model Exchange)"
        if mv.description != desc:
            problems.append(f"{row.name}: description differs")
        if row.kind in ("parameter", "input"):
            convert = str if row.string else float  # road_file is a String
            start = None if mv.start is None else convert(mv.start)
            if start != convert(row.start):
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


_C_HOST = r"""
/* Minimal non-Python FMI host, written and compiled by fmu_src.validate.
 * usage: host SPEC [SPEC], SPEC = version,library,resources,token,vr_a_p_absmax,vr_a_v_absmax,vr_k_p
 * (version 2 or 3; FMI 2.0: resources as a file:// URI, FMI 3.0: a path ending in '/').
 * Prints "<label> <spec index> <a_p_absmax> <a_v_absmax>" (%.17g) per run. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *inst_t;
typedef unsigned int vr_t;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} fmi2Callbacks;
typedef inst_t (*fmi2Instantiate_t)(const char *, int, const char *, const char *, const fmi2Callbacks *, int, int);
typedef int (*fmi2SetupExperiment_t)(inst_t, int, double, double, int, double);
typedef int (*fmi2Inst_t)(inst_t);
typedef void (*fmi2Free_t)(inst_t);
typedef int (*fmi2DoStep_t)(inst_t, double, double, int);
typedef int (*fmi2GetReal_t)(inst_t, const vr_t *, size_t, double *);
typedef int (*fmi2SetReal_t)(inst_t, const vr_t *, size_t, const double *);
typedef void (*fmi3Log_t)(void *, int, const char *, const char *);
typedef inst_t (*fmi3InstantiateCS_t)(const char *, const char *, const char *, bool, bool, bool, bool,
                                      const vr_t *, size_t, void *, fmi3Log_t, void *);
typedef int (*fmi3EnterInit_t)(inst_t, bool, double, double, bool, double);
typedef int (*fmi3Inst_t)(inst_t);
typedef void (*fmi3Free_t)(inst_t);
typedef int (*fmi3DoStep_t)(inst_t, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*fmi3GetF64_t)(inst_t, const vr_t *, size_t, double *, size_t);
typedef int (*fmi3SetF64_t)(inst_t, const vr_t *, size_t, const double *, size_t);

typedef struct { int version; const char *resources, *token; vr_t vr_peaks[2], vr_k_p; void *lib; } Spec;

static void *sym(Spec *s, const char *name) {
    void *f = dlsym(s->lib, name);
    if (!f) { fprintf(stderr, "missing symbol %s: %s\n", name, dlerror()); exit(3); }
    return f;
}
static void logger2(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    va_list ap; va_start(ap, msg);
    fprintf(stderr, "[fmi2 %s %d %s] ", name, status, cat); vfprintf(stderr, msg, ap); fputc('\n', stderr);
    va_end(ap);
}
static void logger3(void *env, int status, const char *cat, const char *msg) {
    fprintf(stderr, "[fmi3 %d %s] %s\n", status, cat, msg);
}
static unsigned long memory_calls = 0;  /* canNotUseMemoryManagementFunctions: must stay 0 */
static void *counting_calloc(size_t n, size_t size) { memory_calls++; return calloc(n, size); }
static void counting_free(void *p) { if (p) memory_calls++; free(p); }
static const fmi2Callbacks callbacks2 = {logger2, counting_calloc, counting_free, NULL, NULL};
static void check(int status, const char *what) {
    if (status != 0) { fprintf(stderr, "%s returned %d\n", what, status); exit(4); }
}
static void init(Spec *s, inst_t c) {
    if (s->version == 2) {
        check(((fmi2SetupExperiment_t)sym(s, "fmi2SetupExperiment"))(c, 0, 0.0, 0.0, 1, 3.0), "fmi2SetupExperiment");
        check(((fmi2Inst_t)sym(s, "fmi2EnterInitializationMode"))(c), "fmi2EnterInitializationMode");
        check(((fmi2Inst_t)sym(s, "fmi2ExitInitializationMode"))(c), "fmi2ExitInitializationMode");
    } else {
        check(((fmi3EnterInit_t)sym(s, "fmi3EnterInitializationMode"))(c, false, 0.0, 0.0, true, 3.0),
              "fmi3EnterInitializationMode");
        check(((fmi3Inst_t)sym(s, "fmi3ExitInitializationMode"))(c), "fmi3ExitInitializationMode");
    }
}
static inst_t start(Spec *s, const char *name, double k_p) {
    inst_t c;
    if (s->version == 2) {
        c = ((fmi2Instantiate_t)sym(s, "fmi2Instantiate"))(name, 1, s->token, s->resources, &callbacks2, 0, 0);
        if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); exit(4); }
        if (k_p > 0) check(((fmi2SetReal_t)sym(s, "fmi2SetReal"))(c, &s->vr_k_p, 1, &k_p), "fmi2SetReal");
    } else {
        c = ((fmi3InstantiateCS_t)sym(s, "fmi3InstantiateCoSimulation"))(name, s->token, s->resources, false, false,
                                                                         false, false, NULL, 0, NULL, logger3, NULL);
        if (!c) { fprintf(stderr, "fmi3InstantiateCoSimulation failed\n"); exit(4); }
        if (k_p > 0) check(((fmi3SetF64_t)sym(s, "fmi3SetFloat64"))(c, &s->vr_k_p, 1, &k_p, 1), "fmi3SetFloat64");
    }
    init(s, c);
    return c;
}
static void step(Spec *s, inst_t c, double t, double h) {
    if (s->version == 2) {
        check(((fmi2DoStep_t)sym(s, "fmi2DoStep"))(c, t, h, 1), "fmi2DoStep");
    } else {
        bool event = false, terminate = false, early = false;
        double last = 0.0;
        check(((fmi3DoStep_t)sym(s, "fmi3DoStep"))(c, t, h, true, &event, &terminate, &early, &last), "fmi3DoStep");
        if (terminate || early || last != t + h) { fprintf(stderr, "fmi3DoStep did not complete\n"); exit(4); }
    }
}
static void report(Spec *s, inst_t c, const char *label, int index) {
    double v[2];
    if (s->version == 2) check(((fmi2GetReal_t)sym(s, "fmi2GetReal"))(c, s->vr_peaks, 2, v), "fmi2GetReal");
    else check(((fmi3GetF64_t)sym(s, "fmi3GetFloat64"))(c, s->vr_peaks, 2, v, 2), "fmi3GetFloat64");
    printf("%s %d %.17g %.17g\n", label, index, v[0], v[1]);
    fflush(stdout);
}
static void reset(Spec *s, inst_t c) {
    check(((fmi2Inst_t)sym(s, s->version == 2 ? "fmi2Reset" : "fmi3Reset"))(c), "fmiReset");
    init(s, c);
}
static void stop(Spec *s, inst_t c) {
    check(((fmi2Inst_t)sym(s, s->version == 2 ? "fmi2Terminate" : "fmi3Terminate"))(c), "fmiTerminate");
    ((fmi2Free_t)sym(s, s->version == 2 ? "fmi2FreeInstance" : "fmi3FreeInstance"))(c);
}

#define CHUNKS 6
#define K_P_OTHER K_P_OTHER_VALUE

int main(int argc, char **argv) {
    Spec specs[2];
    int n = argc - 1;
    if (n < 1 || n > 2) { fprintf(stderr, "usage: host SPEC [SPEC]\n"); return 2; }
    for (int i = 0; i < n; i++) {
        Spec *s = &specs[i];
        char *f[7], *p = strdup(argv[i + 1]);
        for (int k = 0; k < 7; k++) {
            f[k] = p; p = strchr(p, ',');
            if (p) *p++ = 0; else if (k < 6) { fprintf(stderr, "bad SPEC\n"); return 2; }
        }
        s->version = atoi(f[0]); s->resources = f[2]; s->token = f[3];
        s->vr_peaks[0] = (vr_t)atoi(f[4]); s->vr_peaks[1] = (vr_t)atoi(f[5]); s->vr_k_p = (vr_t)atoi(f[6]);
        s->lib = dlopen(f[1], RTLD_NOW | RTLD_LOCAL);
        if (!s->lib) { fprintf(stderr, "dlopen %s: %s\n", f[1], dlerror()); return 3; }
    }
    for (int i = 0; i < n; i++) {          /* one instance, one step of 3 s; reset; again */
        inst_t c = start(&specs[i], "single", 0.0);
        step(&specs[i], c, 0.0, 3.0);
        report(&specs[i], c, "single", i);
        reset(&specs[i], c);
        step(&specs[i], c, 0.0, 3.0);
        report(&specs[i], c, "reset", i);
        stop(&specs[i], c);
    }
    for (int i = 0; i < n; i++)            /* each configuration alone, CHUNKS steps of 0.5 s */
        for (int k = 0; k < 2; k++) {
            inst_t c = start(&specs[i], "solo", k ? K_P_OTHER : 0.0);
            for (int j = 0; j < CHUNKS; j++) step(&specs[i], c, 0.5 * j, 0.5);
            report(&specs[i], c, k ? "solo_kp" : "solo_default", i);
            stop(&specs[i], c);
        }
    inst_t all[4];                         /* all at once: 2 instances per FMU, stepped in turn */
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 2; k++) all[2 * i + k] = start(&specs[i], k ? "kp" : "default", k ? K_P_OTHER : 0.0);
    for (int j = 0; j < CHUNKS; j++)
        for (int m = 2 * n - 1; m >= 0; m--) step(&specs[m / 2], all[m], 0.5 * j, 0.5);
    for (int m = 0; m < 2 * n; m++) {
        report(&specs[m / 2], all[m], m % 2 ? "together_kp" : "together_default", m / 2);
        stop(&specs[m / 2], all[m]);
    }
    printf("memory_callbacks 0 %lu 0\n", memory_calls);
    /* no dlclose(): the first library to unload would finalize the interpreter both share.
       pythonfmu's binaries release their interpreter state twice at exit (a static
       shared_ptr and a destructor function; see fmu_src/binary.py): release it once here,
       the library that started Python last, while the process is whole. */
    for (int i = n - 1; i >= 0; i--) {
        void (*release)(void) = (void (*)(void))dlsym(specs[i].lib, "finalizePythonInterpreter");
        if (release) release();
    }
    return 0;
}
"""


def find_libpython() -> Optional[Path]:
    """The shared libpython of this interpreter (``LIBDIR/LDLIBRARY``, ``INSTSONAME``, ...)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    names = [sysconfig.get_config_var(k) for k in ("LDLIBRARY", "INSTSONAME")]
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    names += [f"libpython{version}.so.1.0", f"libpython{version}.so"]
    dirs = [libdir, os.path.join(sys.base_prefix, "lib"),
            os.path.join(libdir, sysconfig.get_config_var("MULTIARCH") or "")]
    for d in dirs:
        for n in names:
            if n and n.endswith((".so", ".so.1.0")) and d and os.path.isfile(os.path.join(d, n)):
                return Path(d, n)
    return None


def c_host_env(libpython: Path) -> dict:
    """Environment for a C host loading a pythonfmu FMU.

    ``LD_PRELOAD`` is required: the FMU binaries reference the Python C API but do not link
    libpython (they expect to be loaded into a process that has it). ``PYTHONHOME`` (this
    interpreter's ``sys.base_prefix``) lets the embedded interpreter find its standard
    library even when libpython was moved after it was built; ``PYTHONPATH`` gives it this
    environment's site-packages (numba for the compiled kernel: without it the core runs
    its pure-Python path, same numbers).
    """
    env = dict(os.environ)
    env["LD_PRELOAD"] = str(libpython)
    env["PYTHONHOME"] = sys.base_prefix
    paths = sysconfig.get_paths()
    site = [paths["purelib"], paths["platlib"]]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(p for p in site if os.path.isdir(p)))
    env.pop("PYTHONSTARTUP", None)
    return env


def _spec(fmu: Fmu) -> str:
    resources = (fmu.dir / "resources").resolve()
    where = resources.as_uri() if fmu.version == 2 else str(resources) + os.sep
    return ",".join([str(fmu.version), str(fmu.binary), where, fmu.token,
                     str(fmu.vr["a_p_absmax"]), str(fmu.vr["a_v_absmax"]), str(fmu.vr["k_p"])])


def check_c_host(ctx):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise Skip("no C compiler: apt-get install gcc (libc6-dev)")
    libpython = find_libpython()
    if libpython is None:
        raise Skip("no shared libpython for this interpreter (Debian: apt-get install libpython3-dev; "
                   "pyenv: PYTHON_CONFIGURE_OPTS=--enable-shared)")
    fmus = [ctx.fmu] + ([ctx.partner()] if ctx.partner() is not None else [])
    src = ctx.workdir / "host.c"
    exe = ctx.workdir / "host"
    src.write_text(_C_HOST.replace("K_P_OTHER_VALUE", repr(K_P_OTHER)))
    comp = subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Werror", "-o", str(exe), str(src), "-ldl"],
                          capture_output=True, text=True)
    _require(comp.returncode == 0, f"cc failed: {comp.stderr.strip()[-400:]}")
    proc = subprocess.run([str(exe)] + [_spec(f) for f in fmus], capture_output=True, text=True,
                          env=c_host_env(libpython), timeout=300, cwd=ctx.workdir)
    _require(proc.returncode == 0,
             f"host exit {proc.returncode}: {(proc.stderr or proc.stdout).strip()[-400:]}")
    got = {}
    for ln in proc.stdout.splitlines():
        label, index, a_p, a_v = ln.split()
        got[(label, int(index))] = (float(a_p), float(a_v))
    ctx._cache["c_host"] = got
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
        parts.append(f"{fmu.label} a_p_absmax {single[0]!r} (= fmpy)")
    _require(not problems, "; ".join(problems))
    kp = got[("solo_kp", 0)][0]
    return (f"cc + dlopen, LD_PRELOAD={libpython.name}: " + ", ".join(parts)
            + f"; reset+rerun identical; {2 * len(fmus)} instances of {len(fmus)} FMU(s) in one "
              f"process stepped in turn = alone (k_p {K_P_OTHER:g}: a_p_absmax {kp:.6f})")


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
                results.append(Result(name, PASS, "a Python 3 interpreter (libpython): the c-host "
                                                  "check supplies it by LD_PRELOAD"))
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
