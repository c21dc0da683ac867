"""Every capability flag the FMU advertises, exercised."""
from __future__ import annotations

import ctypes
import math

from .. import model
from . import FAIL, PASS, Result, Skip, require, run_check
from .harness import Fmu, free_instance, relative_error
from .halfcar import K_P_OTHER, road_u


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


def advertised(value: str) -> bool:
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
    if after == again:
        return "getFMUState at 1 s, step to 3 s, setFMUState, step again: all outputs bit-identical"
    # A variable-step solver's step size is not state: continuing from a restored state takes
    # other steps and agrees to within the solver's tolerance, not bit for bit.
    rtol = state_tolerance(fmu)
    scale = max([abs(v) for v in after + again if math.isfinite(v)] + [1e-300])
    worst, name = max((abs(a - b), n) for n, a, b in zip(fmu.outputs, after, again))
    require(worst <= rtol * scale, f"continuing from the restored state differs by {worst:.3g} "
                                   f"({name}), more than {rtol:g} x the largest output {scale:.3g}")
    return (f"getFMUState at 1 s, step to 3 s, setFMUState, step again: outputs agree within "
            f"{worst:.2g} ({name}; {worst / scale:.2g} of the largest output, <= {rtol:g})")


#: Relative agreement asked of a continuation from a restored FMU state: ten times the
#: FMU's DefaultExperiment tolerance (a solver meets its tolerance per step, not over many).
STATE_TOLERANCE_FACTOR = 10.0
#: ... and without a DefaultExperiment tolerance, ten times fmpy's default (1e-4).
STATE_TOLERANCE_DEFAULT = 1e-3


def state_tolerance(fmu: Fmu) -> float:
    de = fmu.md.defaultExperiment
    if de is not None and de.tolerance is not None:
        return STATE_TOLERANCE_FACTOR * float(de.tolerance)
    return STATE_TOLERANCE_DEFAULT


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
    require(after == again, "a fresh instance continuing from the deserialized state differs")
    return (f"state at 1 s serialized ({len(blob)} bytes), restored into a fresh instance "
            f"(other k_p), step to 3 s: all outputs bit-identical")


def cap_variable_step(ctx):
    fmu = ctx.fmu
    pattern = (0.0007, 0.0013, 0.001, 0.0025, 0.0005, 0.004, 0.0002)
    steps, t = [], 0.0
    while t < model.T_END - 1e-12:
        h = min(pattern[len(steps) % len(pattern)], model.T_END - t)
        steps.append((t, h))
        t += h
    varied = fmu.run(steps=steps)
    ref = ctx.cs_outputs(fmu)
    rel = {n: relative_error(varied[n], ref[n]) for n in ("a_p_absmax", "a_v_absmax", "a_p_max")}
    require(all(r < 1e-3 for r in rel.values()), f"peaks moved: {rel}")
    return (f"{len(steps)} steps of 0.2-4 ms: a_p_absmax {varied['a_p_absmax']:.6f}, a_v_absmax "
            f"{varied['a_v_absmax']:.6f} (rel. to one 3 s step <= {max(rel.values()):.1e})")


def cap_state_me(ctx, serialize: bool):
    fmu = ctx.fmu
    p = model.parameter_tuple({})
    r = model.bump_road(p)
    nx = len(model.STATE_NAMES + model.RIDE_STATE_NAMES)
    y1 = (0.01, -0.02, 0.015, 0.005, 0.003, 0.2, -0.1, 0.3, 0.05, -0.04)
    z1 = tuple(0.01 * (k + 1) for k in range(nx - 10))
    y2 = tuple(-v for v in y1)
    inst = fmu.model_instance()
    try:
        inst.setTime(0.2)
        inst.setContinuousStates((ctypes.c_double * nx)(*y1, *z1), nx)
        state = inst.getFMUState()
        blob = inst.serializeFMUState(state) if serialize else None
        inst.setTime(0.7)
        inst.setContinuousStates((ctypes.c_double * nx)(*y2, *z1[::-1]), nx)
        target = inst
        if serialize:
            inst.freeFMUState(state)
            target = fmu.model_instance()
            state = target.deserializeFMUState(blob)
        target.setFMUState(state)
        target.freeFMUState(state)
        x = (ctypes.c_double * nx)()
        dx = (ctypes.c_double * nx)()
        target.getContinuousStates(x, nx)
        target.getContinuousStateDerivatives(dx, nx)
        t_now = target.getFloat64([fmu.vr["time"]])[0]
        if target is not inst:
            free_instance(target)
    finally:
        free_instance(inst)
    require(list(x) == list(y1 + z1) and t_now == 0.2, f"restored state {list(x)} at t={t_now}")
    u = road_u(r, 0.2)
    k = model.derivative(y1, p, u)
    require(list(dx) == list(k) + list(model.ride_rates(z1, y1, p, u, k[5])),
             "derivatives after restoring differ from fmu_src.model.derivative, ride_rates")
    how = f"serialized ({len(blob)} bytes) into a fresh instance" if serialize else "restored"
    return f"ME state (t = 0.2 s, {nx} states) {how}: states, time and derivatives as saved"


def cap_completed_step_me(ctx):
    """needsCompletedIntegratorStep: the FMU takes the point of each completed integrator step
    into its running extrema, and no trial state (set without completing a step)."""
    fmu = ctx.fmu
    names = ("a_p_absmax", "a_v_absmax")
    if not all(n in fmu.vr for n in names):
        raise Skip("not the half-car FMU (no a_p_absmax, a_v_absmax)")
    p = model.parameter_tuple({})
    r = model.bump_road(p)
    nx = len(model.STATE_NAMES + model.RIDE_STATE_NAMES)
    trial = (0.01, -0.02, 0.015, 0.005, 0.003, 0.2, -0.1, 0.3, 0.05, -0.04)
    accepted = tuple(0.5 * v for v in trial)
    zero = (0.0,) * (nx - 10)
    inst = fmu.model_instance()
    try:
        vrs = [fmu.vr[n] for n in names]
        start = inst.getFloat64(vrs)
        inst.setTime(0.2)
        inst.setContinuousStates((ctypes.c_double * nx)(*trial, *zero), nx)
        after_trial = inst.getFloat64(vrs)
        inst.setTime(0.3)
        inst.setContinuousStates((ctypes.c_double * nx)(*accepted, *zero), nx)
        inst.completedIntegratorStep()
        after_step = inst.getFloat64(vrs)
    finally:
        free_instance(inst)
    a = model.accelerations(accepted, p, *road_u(r, 0.3))
    want = [max(start[0], abs(a[0])), max(start[1], abs(a[3]))]
    require(after_trial == start, f"a trial state entered the extrema: {after_trial} (start {start})")
    require(after_step == want, f"after fmi3CompletedIntegratorStep {after_step}, want {want}")
    return (f"a state set without completing a step leaves {names[0]}, {names[1]} as they were; "
            f"after fmi3CompletedIntegratorStep they are the maxima with that point's "
            f"|a_p| {abs(a[0]):.4g}, |a_v| {abs(a[3]):.4g} (fmu_src.model)")


def cap_no_memory_functions(ctx):
    got = ctx._cache.get("c_host")
    if got is None:
        raise Skip("exercised by the c-host check, which did not run")
    calls = int(got[("memory_callbacks", 0)][0])
    require(calls == 0, f"the FMU called the host's allocateMemory/freeMemory {calls} times")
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
        ("ME", "needscompletedintegratorstep"): cap_completed_step_me,
    }
    for kind, flags in interface_flags(ctx.fmu).items():
        quiet = []
        for flag, value in flags.items():
            name = f"capability {flag} ({kind})"
            if not advertised(value):
                quiet.append(flag)
            elif flag == "needsExecutionTool":
                results.append(Result(name, PASS, "a Python 3 installation on the host: the FMU's "
                                                  "binary finds and starts it (c-host checks)"))
            elif (kind, flag.lower()) in exercise:
                results.append(run_check(name, exercise[(kind, flag.lower())], ctx))
            else:
                results.append(Result(name, FAIL, f"advertised ({value}) but not exercised by "
                                                  f"this validator"))
        note = ("; canBeInstantiatedOnlyOncePerProcess=false: several instances per process "
                "exercised by one-process and c-host" if "canBeInstantiatedOnlyOncePerProcess"
                in quiet else "")
        results.append(Result(f"capability flags ({kind})", PASS,
                              "not advertised: " + ", ".join(quiet) + note))
    return results
