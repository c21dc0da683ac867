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
    the same configurations run alone; the FMU's log names its integration path and the
    numpy it loaded, which is the build environment's (numba runs against it).
``c-host-me`` (FMI 3.0)
    The same host drives Model Exchange with a fixed-step RK4 loop and an adaptive
    Dormand-Prince loop with time events, every output flag pre-set to ``true``: both
    terminate and their ``max|a_p|``, ``max|a_v|`` agree with the CS peaks within 0.1 %.
``c-host-refusals``
    The host with loggers as strict as OMSimulator's (a NULL category or instance name
    aborts) and as fmpy's (an FMI 2.0 message is the printf format): ``V = -1``,
    ``dt = 0.5``, a missing ``road_file`` whose path holds ``%``, ``fmiTerminate`` in
    Initialization Mode are refused with an error status, the host lives, every message
    has a category of the modelDescription's LogCategories and the path arrives as text.
``c-host-accumulated-time``
    1 ms doSteps with accumulated time (``t += h``, as OMSimulator) and counted time
    (``t = k h``, as fmpy), in the C host and through fmpy: the peaks are the same, bit
    for bit.
``c-host-finite``
    Every Float64 output read after every doStep, with the strict loggers, in a host that
    refuses a NaN (OMSimulator records no sample then): none is NaN.
``c-host-me-finite`` (FMI 3.0)
    The same in Model Exchange: RK4 at 1 ms with time events and
    ``fmi3CompletedIntegratorStep``, every output read at every point.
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
    variable communication step size, completed integrator steps; per interface); a flag
    advertised but not exercised here fails.

An FMI 3.0 FMU is compared with an FMI 2.0 FMU: ``--reference PATH``, or one built from
this working tree into a temporary folder (and the FMI 2.0 FMU's one-process checks use
``--partner PATH`` or a freshly built FMI 3.0 FMU).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

from .checks import FAIL, PASS, SKIP, Result, Skip, run_check
from .checks import capabilities, halfcar, tools
from .checks.harness import Fmu
from . import model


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


CHECKS = [
    ("fmpy-validate", tools.check_fmpy_validate, None),
    ("fmutool-check", tools.check_fmutool, None),
    ("variables", halfcar.check_variables, None),
    ("cs-bump", halfcar.check_cs_bump, None),
    ("cs-fmi2-vs-fmi3", halfcar.check_cs_fmi2_vs_fmi3, 3),
    ("me-vs-cs", halfcar.check_me_vs_cs, 3),
    ("me-derivatives", halfcar.check_me_derivatives, 3),
    ("libcosim", tools.check_libcosim, None),
    ("c-host", tools.check_c_host, None),
    ("c-host-outputs", tools.check_c_host_outputs, None),
    ("c-host-me", tools.check_c_host_me, 3),
    ("c-host-refusals", tools.check_c_host_refusals, None),
    ("c-host-accumulated-time", tools.check_c_host_accumulated_time, None),
    ("c-host-finite", tools.check_c_host_finite, None),
    ("c-host-me-finite", tools.check_c_host_me_finite, 3),
    ("c-host-no-python", tools.check_c_host_no_python, None),
    ("c-host-other-python", tools.check_c_host_other_python, None),
    ("one-process", halfcar.check_one_process, None),
    ("reset-rerun", halfcar.check_reset_rerun, None),
    ("host-exit", tools.check_host_exit, None),
]
#: The checks that know no model: ``--generic`` runs these on any FMU (a user's own).
GENERIC = ("fmpy-validate", "fmutool-check", "c-host-outputs", "c-host-finite",
           "c-host-me-finite", "host-exit")
#: Seconds each ``--generic`` check may take (an FMU's default experiment may be a year of
#: microsecond steps); ``--time-limit`` sets another.
TIME_LIMIT = 120.0


def run_limited(name: str, fn: Callable, ctx, limit: float) -> Result:
    """:func:`run_check` in a child process (forked, its own process group, its temporary
    files inside the validation's folder), killed with whatever it started if it has not
    finished within ``limit`` seconds: an FMU that never ends fails its check, not the run."""
    import multiprocessing
    import signal
    fork = multiprocessing.get_context("fork")
    receive, send = fork.Pipe(duplex=False)
    scratch = ctx.workdir / f"tmp_{name.split()[0]}"
    scratch.mkdir(exist_ok=True)

    def child():
        os.setpgid(0, 0)
        os.environ["TMPDIR"] = str(scratch)  # for the tools it starts, too
        tempfile.tempdir = str(scratch)
        send.send(run_check(name, fn, ctx))
        exit_now(0)

    t0 = time.perf_counter()
    process = fork.Process(target=child)
    process.start()
    send.close()
    result = None
    try:
        if receive.poll(limit):
            result = receive.recv()
    except EOFError:  # it died without a result (the FMU crashed the process)
        process.join()
        return Result(name, FAIL, f"the check's process died (exit {process.exitcode}): the FMU "
                                  f"crashed it", time.perf_counter() - t0)
    finally:
        for kill in (lambda: os.killpg(process.pid, signal.SIGKILL), process.kill):
            try:
                kill()
            except (ProcessLookupError, PermissionError):
                pass
        process.join()
        receive.close()
    if result is None:
        return Result(name, FAIL, f"did not finish within {limit:g} s (killed, with the processes "
                                  f"it started; --time-limit sets the limit)",
                      time.perf_counter() - t0)
    return result


def validate(path, reference=None, partner=None, echo: Optional[Callable[[str], None]] = print,
             generic: bool = False, time_limit: float = TIME_LIMIT) -> list:
    """Run every applicable check on the FMU at ``path``; return the results (echoed as they come).

    ``generic``: only the checks that know no model (:data:`GENERIC`, plus the FMU state
    round trip where advertised), for any FMU, each in a child process given ``time_limit``
    seconds. Every temporary file is inside one folder, removed at the end.
    """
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
            if (version is not None and version != ctx.fmu.version) or (generic and name not in GENERIC):
                continue
            emit(run_limited(name, fn, ctx, time_limit) if generic else run_check(name, fn, ctx))
        if generic:
            if ctx.fmu.cs is not None and _advertised_state(ctx.fmu):
                emit(run_limited("state-roundtrip (CS)", capabilities.cap_state_cs, ctx,
                                 time_limit))
            return results
        for result in capabilities.check_capabilities(ctx):
            emit(result)
    return results


def _advertised_state(fmu: Fmu) -> bool:
    flags = capabilities.interface_flags(fmu).get("CS", {})
    return any(k.lower() == "cangetandsetfmustate" and capabilities.advertised(v) for k, v in flags.items())


def main(argv: Optional[list] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu_src validate",
                                     description="Check an FMU of this project across tools.")
    parser.add_argument("fmu", help="the FMU to check (HalfCarSeat.fmu or HalfCarSeat_fmi3.fmu)")
    parser.add_argument("--generic", action="store_true",
                        help="any FMU: only the checks that know no model (modelDescription, "
                             "fmutool, the C host, FMU state round trip, host exit)")
    parser.add_argument("--reference", help="FMI 2.0 FMU to compare an FMI 3.0 FMU with "
                                            "(default: built from this tree)")
    parser.add_argument("--partner", help="FMI 3.0 FMU loaded beside an FMI 2.0 FMU "
                                          "(default: built from this tree)")
    parser.add_argument("--time-limit", type=float, default=TIME_LIMIT,
                        help=f"seconds per --generic check (default {TIME_LIMIT:g})")
    args = parser.parse_args(argv)
    if not args.time_limit > 0:
        parser.error(f"--time-limit = {args.time_limit:g} must be > 0")
    _exit_on_term()
    t0 = time.perf_counter()
    try:
        results = validate(args.fmu, reference=args.reference, partner=args.partner,
                           generic=args.generic, time_limit=args.time_limit)
    except KeyboardInterrupt:
        print("interrupted; the temporary files are removed", file=sys.stderr)
        return 130
    counts = {s: sum(r.status == s for r in results) for s in (PASS, FAIL, SKIP)}
    print(f"{counts[PASS]} passed, {counts[FAIL]} failed, {counts[SKIP]} skipped "
          f"in {time.perf_counter() - t0:.1f} s")
    return 1 if counts[FAIL] or not results else 0


def _exit_on_term() -> None:
    """SIGTERM unwinds like Ctrl-C, so that the temporary folder is removed."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)


def exit_now(code: int):
    """Exit without interpreter finalization: the FMU binaries loaded into this process must
    not decide the exit status (a crash at exit is reported by the host-exit check instead)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    exit_now(main())
