"""The FMU in other tools: fmpy's validator, fmutool, libcosim, the native C host, host exit."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from .. import chost, shim
from . import Fail, Skip, require
from .harness import Fmu, differing, free_instance, relative_error
from .halfcar import K_P_OTHER, ME_TOLERANCE

#: libcosim vs fmpy agreement of the outputs (absolute).
LIBCOSIM_TOLERANCE = 1e-9


def check_fmpy_validate(ctx):
    import fmpy
    from fmpy.validation import validate_fmu
    problems = validate_fmu(str(ctx.fmu.path))
    require(not problems, f"{len(problems)} problem(s): " + "; ".join(problems[:5]))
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
    require(proc.returncode == 0 and compliant and semantic and not errors,
             f"fmutool -check exit {proc.returncode}: " + "; ".join(errors[:5]))
    return (f"fmutool {fmt_version} -check: XSD compliant with FMI-{ctx.fmu.md.fmiVersion}, "
            f"no semantic error")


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
    require(proc.returncode == 0 and lines,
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
    require(worst <= LIBCOSIM_TOLERANCE, f"max |libcosim - fmpy| = {worst:.3e} ({where})")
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
    require(run.returncode == 0, f"host exit {run.returncode}: {run.tail()}")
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
    require(not problems, "; ".join(problems))
    ctx._cache["c_host"] = got  # the memory-callback count, for its capability check
    require(run.kernel, f"the FMU did not log its integration path: {run.tail()}")
    numpy_dir = _numpy_dir(run.kernel)
    sites = shim.recorded_sites(ctx.fmu.dir / "resources")
    require(not numpy_dir or not sites or numpy_dir in sites,
            f"numpy was loaded from {numpy_dir}, not from the build environment's "
            f"site-packages {sites} (numba runs against it)")
    return ("C host (no libpython linked), empty environment, no LD_PRELOAD: " + "; ".join(parts)
            + f"; kernel: {run.kernel}; reset+rerun identical; {2 * len(fmus)} instances of "
              f"{len(fmus)} FMU(s) in one process stepped in turn = alone")


def check_c_host_outputs(ctx, steps: int = 100):
    """Any co-simulation FMU in the C host, empty environment: every Float64 output equals fmpy's."""
    fmu = ctx.fmu
    if fmu.cs is None:
        raise Skip("no co-simulation interface")
    exe = _host(ctx)
    names = fmu.outputs
    if not names:
        raise Skip("no Real/Float64 outputs to compare")
    stop = fmu.stop_time
    spec = chost.outputs_spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token, stop,
                              steps, [fmu.vr[n] for n in names], fmu.tolerance)
    run = chost.run(exe, "outputs", [spec], cwd=ctx.workdir)
    if "undefined symbol: _Py" in run.log or "undefined symbol: Py" in run.log:
        raise Fail("the binary calls the Python C API without linking libpython: it loads only "
                   "into Python processes (" + run.tail(160) + ")")
    require(run.returncode == 0, f"host exit {run.returncode}: {run.tail()}")
    lines = [ln.split() for ln in run.stdout.splitlines() if ln.startswith("out ")]
    got = {r: {int(i): float(v) for tag, rr, i, v in lines if tag == "out" and int(rr) == r}
           for r in (0, 1)}
    grid = tuple((stop * j / steps, stop * (j + 1) / steps - stop * j / steps) for j in range(steps))
    want = fmu.run(steps=grid)
    c_host = {n: got[0][i] for i, n in enumerate(names)}
    diff = differing(want, c_host)
    require(not diff, "C host differs from fmpy: " + ", ".join(
        f"{n} {c_host[n]!r} vs {want[n]!r}" for n in diff[:4]))
    require(got[0] == got[1], "rerun after fmiReset differs in the C host")
    return (f"{len(names)} Float64 outputs after {steps} doSteps to {stop:g} s in a C process with an "
            f"empty environment: = fmpy bit for bit; fmiReset + rerun identical")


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
        err = max(relative_error(a_p, cs["a_p_absmax"]), relative_error(a_v, cs["a_v_absmax"]))
        if err > ME_TOLERANCE:
            problems.append(f"{mode}: peaks {a_p:.6f}, {a_v:.6f} differ from CS by {err:.2e}")
        parts.append(f"{mode} max|a_p| {a_p:.6f} max|a_v| {a_v:.6f} (vs CS {err:.1e}; {accepted:.0f} "
                     f"steps, {rejected:.0f} rejected, {events:.0f} event iterations)")
    require(not problems, "; ".join(problems))
    return "C host ME, every output flag pre-set to true, terminates: " + "; ".join(parts)


def check_c_host_no_python(ctx):
    """No usable libpython: instantiate fails with a log of what was tried; the host lives."""
    exe = _host(ctx)
    missing = ctx.workdir / "no-such-python" / "libpython3.so"
    run = chost.run(exe, "cs", [_host_spec(ctx.fmu)], env={shim.OVERRIDE_ENV: str(missing)},
                    cwd=ctx.workdir)
    require(run.returncode == 4, f"host exit {run.returncode} (want 4: instantiate failed, "
                                  f"reported): {run.tail()}")
    require(str(missing) in run.log and "tried" in run.log and "nstantiate" in run.log,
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
    require(not problems, "; ".join(problems))
    require(ran, "no other Python could run the FMU")
    return (f"{shim.OVERRIDE_ENV} = another Python's libpython: {', '.join(ran)}: same numbers as fmpy; "
            + (f"refused at instantiate, with a log message: {', '.join(refused)} "
               f"(needs {oldest[0]}.{oldest[1]}+)" if refused else "none refused"))


_EXIT_SCRIPT = r"""
import sys, fmpy
path, fmi_type = sys.argv[1], sys.argv[2]
said = []
def log(*args):  # FMI 2.0 and 3.0 loggers both end with the message
    if args[-1]:
        said.append(args[-1].decode("utf-8", "replace"))
try:
    for _ in range(2):
        fmpy.simulate_fmu(path, fmi_type=fmi_type, stop_time=3.0, logger=log,
                          **({"step_size": 3.0} if fmi_type == "CoSimulation" else {"output_interval": 0.01}))
except Exception as error:  # the simulation failed, not the exit: say so
    text = f"{type(error).__name__}: {error}" + (f" (the FMU's log: {said[-1]})" if said else "")
    print("simulation failed: " + " ".join(text.split()))
    sys.exit(3)
print("simulated")
"""


def check_host_exit(ctx):
    """A host that unloads the FMU's binary (fmpy.simulate_fmu does) must still exit cleanly."""
    fmu = ctx.fmu
    kinds = [k for k, i in (("CoSimulation", fmu.cs), ("ModelExchange", fmu.me)) if i is not None]
    runs, failed, bad = 0, [], []
    for attempt in range(2):
        for kind in kinds:
            proc = subprocess.run([sys.executable, "-c", _EXIT_SCRIPT, str(fmu.path), kind],
                                  capture_output=True, text=True, timeout=300)
            runs += 1
            said = [ln for ln in proc.stdout.splitlines() if ln.startswith("simulation failed: ")]
            if said:
                failed.append(f"{kind}: {said[0][len('simulation failed: '):][:200]}")
            elif "simulated" not in proc.stdout:  # died inside the simulation (a crash)
                tail = (proc.stderr.strip().splitlines() or [""])[-1]
                failed.append(f"{kind}: the process died (exit {proc.returncode}) "
                              f"while simulating ({tail[:120]})")
            elif proc.returncode != 0:
                tail = (proc.stderr.strip().splitlines() or [""])[-1]
                bad.append(f"{kind} exit {proc.returncode} ({tail[:120]})")
    require(not failed, f"fmpy.simulate_fmu (3 s) failed in {len(failed)} of {runs} processes, "
                        f"before the exit was reached: " + "; ".join(dict.fromkeys(failed)))
    require(not bad, f"{len(bad)} of {runs} fmpy.simulate_fmu processes simulated but did not exit "
                     f"cleanly after unloading the FMU binary: " + "; ".join(bad[:3]))
    return (f"{runs} fresh processes ({', '.join(kinds)}), fmpy.simulate_fmu twice each "
            f"(load + unload of the binary): exit status 0")


#: What the strict loggers of the host print before each message: ``[fmi2 name status category]``
#: or ``[fmi3 status category]`` (an empty category leaves ``[fmi3 4 ]``).
_LOG_PREFIX = re.compile(r"^\[fmi(?:2 \S* (\d+) (.*?)|3 (\d+) (.*?))\] ", re.M)


def _categories(fmu: Fmu, log: str) -> tuple[list, set]:
    """The categories of the messages in ``log`` and those the modelDescription declares."""
    declared = {c.name for c in fmu.md.logCategories}
    seen = [m.group(2) if m.group(2) is not None else m.group(4) for m in _LOG_PREFIX.finditer(log)]
    return seen, declared


def check_c_host_refusals(ctx):
    """Refused calls in a host whose logger aborts on a NULL category and formats an FMI 2.0
    message as the printf format (OMSimulator, fmpy with debug logging): the host lives, every
    message has a declared category, a ``%`` in a road_file path reaches it as text."""
    fmu = ctx.fmu
    if not all(n in fmu.vr for n in ("V", "dt", "road", "road_file")):
        raise Skip("not the half-car FMU (no V, dt, road, road_file)")
    exe = _host(ctx)
    _host_spec(fmu)  # skips an FMU built without the native shim
    road_file = str(ctx.workdir / "no such %s %% road" / "road.csv")
    spec = chost.refusals_spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token, fmu.vr,
                               road_file)
    run = chost.run(exe, "refusals", [spec], cwd=ctx.workdir, timeout=120)
    seen, declared = _categories(fmu, run.log)
    statuses = dict(ln.split()[1:3] for ln in run.stdout.splitlines() if ln.startswith("refused "))
    problems = []
    if f"'{road_file}'" not in run.log:
        problems.append("the road_file path did not reach the logger as text (a message was "
                        "used as the printf format): " + run.tail(200))
    if run.returncode != 0:
        problems.append(f"host exit {run.returncode} (a NULL category or name aborts it, as "
                        f"OMSimulator): {run.tail(200)}")
    undeclared = sorted({c for c in seen if c not in declared})
    if undeclared:
        problems.append(f"categories not in LogCategories: {undeclared!r}")
    cases = ("V", "dt", "road_file", "terminate")
    if run.returncode == 0 and (set(statuses) != set(cases)
                                or any(int(s) < 3 for s in statuses.values())):
        problems.append(f"want an error status for each of {cases}, got {statuses}")
    require(not problems, "; ".join(problems))
    return (f"V = -1, dt = 0.5, road_file {road_file!r} (missing), terminate in Initialization "
            f"Mode: statuses {', '.join(f'{k} {v}' for k, v in statuses.items())}; the host "
            f"lives; {len(seen)} messages, categories {sorted(set(seen))} (declared); the path "
            f"with '%' arrives as text")


def check_c_host_accumulated_time(ctx):
    """A host that accumulates time (``t += h``, OMSimulator) gives the peaks of one that counts
    its steps (``t = k h``, fmpy), bit for bit, 1 ms steps in the C host and in fmpy."""
    fmu = ctx.fmu
    if not all(n in fmu.vr for n in ("a_p_absmax", "a_v_absmax", "a_p_max", "k_p", "a_p", "a_v")):
        raise Skip("not the half-car FMU (no a_p_absmax, a_v_absmax, ...)")
    exe = _host(ctx)
    h = 1e-3
    run = chost.run(exe, "accumulate", [_host_spec(fmu), repr(h)], cwd=ctx.workdir)
    require(run.returncode == 0, f"host exit {run.returncode}: {run.tail()}")
    acc, counted = run.values[("accumulated", 0)], run.values[("counted", 0)]
    drift = run.values[("accumulated_end", 0)][0] - run.values[("counted_end", 0)][0]
    names = ["a_p_absmax", "a_v_absmax", "a_p_max"]
    fm = {}
    for mode in ("counted", "accumulated"):  # fmpy's low-level API, the same two grids
        inst = fmu.slave()
        try:
            t = 0.0
            for k in range(round(fmu.stop_time / h)):
                fmu.step(inst, t, h)
                t = (k + 1) * h if mode == "counted" else t + h
            fm[mode] = tuple(fmu.get(inst, names))
        finally:
            inst.terminate()
            free_instance(inst)
    problems = []
    if acc != counted:
        problems.append(f"C host: accumulated a_p_absmax {acc[0]!r} a_v_absmax {acc[1]!r} != "
                        f"counted {counted[0]!r} {counted[1]!r}")
    if fm["accumulated"] != fm["counted"]:
        problems.append(f"fmpy: accumulated {fm['accumulated']!r} != counted {fm['counted']!r}")
    if counted != fm["counted"][:2]:
        problems.append(f"C host counted {counted!r} != fmpy {fm['counted'][:2]!r}")
    require(not problems, "; ".join(problems))
    return (f"{round(fmu.stop_time / h)} steps of {h:g} s, t += h drifts {drift:.1e} s by the end: "
            f"a_p_absmax {acc[0]!r}, a_v_absmax {acc[1]!r} (C host and fmpy, accumulated = "
            f"counted, bit for bit)")


def check_c_host_finite(ctx, steps: int = 100):
    """Any co-simulation FMU in a C host that refuses a NaN output (OMSimulator records no
    sample then) and has the strict loggers: every Float64 output is a number after every step."""
    fmu = ctx.fmu
    if fmu.cs is None:
        raise Skip("no co-simulation interface")
    exe = _host(ctx)
    names = fmu.outputs
    if not names:
        raise Skip("no Real/Float64 outputs")
    spec = chost.outputs_spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token,
                              fmu.stop_time, steps, [fmu.vr[n] for n in names], fmu.tolerance)
    settings = [[]]
    if fmu.types.get("ride_measures") in ("Integer", "Int32"):  # this model's speed switch
        settings.append([f"{fmu.vr['ride_measures']}=0"])
    for setting in settings:
        run = chost.run(exe, "outputs-finite", [spec, *setting], cwd=ctx.workdir)
        require(run.returncode == 0, f"host exit {run.returncode}"
                + (" with ride_measures = 0" if setting else "") + f": {_named(run.tail(), fmu)}")
    return (f"{len(names)} Float64 outputs read after each of {steps} doSteps to "
            f"{fmu.stop_time:g} s" + (", also with ride_measures = 0" if len(settings) > 1 else "")
            + ": no NaN")


def check_c_host_me_finite(ctx):
    """FMI 3.0 Model Exchange in a C host that refuses a NaN output: RK4 at 1 ms with time
    events and fmi3CompletedIntegratorStep, every Float64 output read at every point."""
    fmu = ctx.fmu
    if fmu.me is None:
        raise Skip("no Model Exchange interface")
    exe = _host(ctx)
    names = fmu.outputs
    spec = chost.outputs_spec(fmu.version, fmu.binary, fmu.dir / "resources", fmu.token,
                              fmu.stop_time, 0, [fmu.vr[n] for n in names], fmu.tolerance)
    run = chost.run(exe, "me-outputs", [spec], cwd=ctx.workdir, timeout=300)
    require(run.returncode == 0, f"host exit {run.returncode}: {_named(run.tail(), fmu)}")
    got = {names[int(i)]: float(v) for tag, _, i, v in
           (ln.split() for ln in run.stdout.splitlines() if ln.startswith("out "))}
    ctx._cache["c_host_me_outputs"] = got
    detail = ""
    if "a_p_absmax" in got and "a_v_absmax" in got:
        detail = f"; at {fmu.stop_time:g} s a_p_absmax {got['a_p_absmax']:.9g}, a_v_absmax {got['a_v_absmax']:.9g}"
    return (f"{len(names)} Float64 outputs read at each 1 ms point to {fmu.stop_time:g} s: no NaN"
            + detail)


def _named(text: str, fmu: Fmu) -> str:
    """``text`` with "valueReference N" followed by the variable's name."""
    names = {vr: n for n, vr in fmu.vr.items()}
    return re.sub(r"valueReference (\d+)",
                  lambda m: f"{m.group(0)} ({names.get(int(m.group(1)), '?')})", text)


def _numpy_dir(kernel: str) -> str:
    """The folder the FMU's log says numpy was loaded from (``cosim.kernel_note``), or ''."""
    match = re.search(r"numpy \S+ from (.+)$", kernel)
    return match.group(1).strip() if match else ""
