"""This model's FMUs: variables, reference numbers, ME against CS and the core, instances."""
from __future__ import annotations

import ctypes
import random

from .. import model, reference, variables
from . import Skip, require
from .harness import Fmu, chunks, differing, free_instance, relative_error

#: ME vs CS agreement of the peaks (relative).
ME_TOLERANCE = 1e-3
#: ME vs CS agreement of the ride measures formed from integrals (relative): ME's r.m.s. is
#: over time, CS's over the 3001 samples of 1 ms (t = 0 included): the two differ by about
#: 1/(2 n) = 1.7e-4 for a response that has decayed by 3 s (measured 1.3e-4 to 1.7e-4).
ME_RIDE_TOLERANCE = 1e-3
#: The ride measures Model Exchange forms from its ride states (model.me_metric_values).
ME_RIDE_MEASURES = ("a_p_rms", "a_p_w_rms", "a_p_vdv", "DLC_f", "DLC_r")
#: k_p of the second configuration in the independence checks (the paper's optimum).
K_P_OTHER = 105000.0


def check_variables(ctx):
    fmu = ctx.fmu
    mvs = list(fmu.md.modelVariables)
    rows = list(variables.VARIABLES)
    problems = []
    if fmu.version == 3:
        extra = [v for v in mvs if v.name not in variables.BY_NAME]
        # time, then Model Exchange's ride states and their derivatives, in pairs
        expected = [("time", "independent", "s", None)] + [
            (row.name, "local", row.unit, None if k == 0 else pair[0].name)
            for pair in variables.ME_STATES for k, row in enumerate(pair)]
        got = [(v.name, v.causality, v.unit, v.derivative.name if v.derivative else None)
               for v in extra]
        if got != expected:
            problems.append(f"unexpected extra variables {[v.name for v in extra]}")
        described = {row.name: row.description for pair in variables.ME_STATES for row in pair}
        for v in extra[1:]:
            if v.description != described.get(v.name):
                problems.append(f"{v.name}: description differs")
        mvs = [v for v in mvs if v.name in variables.BY_NAME]
    if [v.name for v in mvs] != [r.name for r in rows]:
        problems.append("variable names/order differ from fmu_src.variables")
    for mv, row in zip(mvs, rows):
        if mv.valueReference != rows.index(row):
            problems.append(f"{row.name}: valueReference {mv.valueReference}")
        if not (row.integer or row.string) and mv.unit != row.unit:
            problems.append(f"{row.name}: unit {mv.unit!r} != {row.unit!r}")
        desc = row.description
        if fmu.version == 3 and row.name in model.EXTREMUM_NAMES:
            desc += (" (Model Exchange: over the points the host accepted: the initial sample, "
                     "every completed integrator step and event)")
        elif fmu.version == 3 and row.name in model.METRIC_NAMES:
            desc += " (Model Exchange: over time, from the ride states)"
        if mv.description != desc:
            problems.append(f"{row.name}: description differs")
        if row.kind in ("parameter", "input"):
            convert = str if row.string else float  # road_file is a String
            start = None if mv.start is None else convert(mv.start)
            if start != convert(row.start):
                problems.append(f"{row.name}: start {mv.start} != {row.start}")
    require(not problems, "; ".join(problems[:6]))
    return f"{len(rows)} variables as in fmu_src/variables.py (names, units, descriptions, starts)"


def check_cs_bump(ctx):
    peaks = ctx.cs_peaks(ctx.fmu)
    bad = []
    ref = reference.load()
    for name, printed in ref.printed["unoptimized"].items():
        if name not in peaks:  # F is the optimizer's, not an FMU output
            continue
        if round(peaks[name], ref.digits("unoptimized", name)) != float(printed):
            bad.append(f"{name} = {peaks[name]:.6g} (reference.toml {printed})")
    require(not bad, "; ".join(bad))
    return ("one doStep of 3 s: a_p_max %.6f, a_p_absmax %.6f, a_v_absmax %.6f, tire %.5f/%.5f m "
            "= MODEL.md to its printed digits" % tuple(
                peaks[n] for n in ("a_p_max", "a_p_absmax", "a_v_absmax",
                                   "tire_defl_f_absmax", "tire_defl_r_absmax")))


def check_cs_fmi2_vs_fmi3(ctx):
    ref = ctx.reference()
    a, b = ctx.cs_outputs(ctx.fmu), ctx.cs_outputs(ref)
    diff = differing(b, a)
    require(not diff, "outputs differ: " + ", ".join(f"{k} {a[k]!r} vs {b[k]!r}" for k in diff[:4]))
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
                                fmu_instance=inst, solver="CVode", start_time=0.0, stop_time=model.T_END,
                                output_interval=1e-3, relative_tolerance=rtol,
                                output=["a_p", "a_v", "F_tire_f", "F_tire_r", "a_p_w", "ms_a_p_w",
                                        *ME_PEAKS, *ME_RIDE_MEASURES])
    finally:
        free_instance(inst)
    grid = np.abs(res["time"] * 1000.0 - np.round(res["time"] * 1000.0)) < 1e-6
    t = res["time"][grid]
    _, first = np.unique(np.round(t * 1000.0), return_index=True)  # one row per grid point
    rows = res[grid][first]
    return {"a_p_absmax": float(np.abs(rows["a_p"]).max()),
            "a_p_max": float(rows["a_p"].max()),
            "a_v_absmax": float(np.abs(rows["a_v"]).max()),
            **{n: float(res[n][-1]) for n in ME_RIDE_MEASURES},
            "samples": len(rows), "rows": len(res),
            "outputs": {n: float(res[n][-1]) for n in ME_PEAKS},
            # the extrema over every row fmpy recorded: the points it accepted (output points
            # and events), where it calls fmi3CompletedIntegratorStep
            "rows_extrema": _row_extrema(res, fmu)}


#: Model Exchange's running extrema compared with the rows a host recorded.
ME_PEAKS = ("a_p_absmax", "a_p_max", "a_v_absmax", "a_p_mtvv", "a_p_w_crest", "a_p_w_rms",
            "F_tire_f_min", "F_tire_r_min")


def _row_extrema(res, fmu: Fmu) -> dict:
    """The extremum outputs formed from the recorded rows of a Model Exchange run: max |a_p|,
    max a_p, max |a_v|, MTVV from the largest running mean square, the crest factor over the
    final r.m.s., the smallest dynamic tire force plus the static load (MODEL.md (ride) 4)."""
    import numpy as np
    F_sf, F_sr = model.static_loads(model.parameter_tuple({}))
    w_rms = float(res["a_p_w_rms"][-1])
    return {"a_p_absmax": float(np.abs(res["a_p"]).max()), "a_p_max": float(res["a_p"].max()),
            "a_v_absmax": float(np.abs(res["a_v"]).max()),
            "a_p_mtvv": float(np.sqrt(res["ms_a_p_w"].max())),
            "a_p_w_crest": float(np.abs(res["a_p_w"]).max()) / w_rms,
            "F_tire_f_min": float((res["F_tire_f"] + F_sf).min()),
            "F_tire_r_min": float((res["F_tire_r"] + F_sr).min())}


def check_me_vs_cs(ctx):
    ref = ctx.cs_peaks(ctx.reference())
    me = me_peaks(ctx.fmu)
    rel = {n: relative_error(me[n], ref[n]) for n in ("a_p_absmax", "a_p_max", "a_v_absmax")}
    require(me["samples"] == round(model.T_END * 1000) + 1, f"{me['samples']} samples on the 1 ms grid")
    require(all(r <= ME_TOLERANCE for r in rel.values()),
             "; ".join(f"{n}: ME {me[n]:.7g} vs CS {ref[n]:.7g} ({rel[n]:.2e})" for n in rel))
    off = {n: relative_error(me["outputs"][n], v) for n, v in me["rows_extrema"].items()}
    require(all(r <= 1e-12 for r in off.values()),
            "ME's extremum outputs are not the extrema over the accepted points: " + "; ".join(
                f"{n} {me['outputs'][n]!r} vs rows {me['rows_extrema'][n]!r}" for n in off
                if off[n] > 1e-12))
    ride = {n: relative_error(me[n], ref[n]) for n in ME_RIDE_MEASURES}
    require(all(r <= ME_RIDE_TOLERANCE for r in ride.values()),
            "; ".join(f"{n}: ME {me[n]:.7g} vs CS {ref[n]:.7g} ({ride[n]:.2e})" for n in ride))
    return ("CVode rtol 1e-8, %d samples: " % me["samples"] + ", ".join(
        f"{n} {me[n]:.7f} vs {ref[n]:.7f} (rel {rel[n]:.1e})" for n in rel)
        + f" <= {ME_TOLERANCE:g}; the extremum outputs ({len(off)}) = the extrema over the "
        f"{me['rows']} rows fmpy recorded (max rel {max(off.values()):.1e}); ride measures from the "
        f"ME ride states: " + ", ".join(f"{n} {me[n]:.6g} (rel {ride[n]:.1e})" for n in ride)
        + f" <= {ME_RIDE_TOLERANCE:g}")


def road_u(r, t):
    from ..road import ROAD_BUMP
    return model.road_at(ROAD_BUMP, r, t)


def check_me_derivatives(ctx, n: int = 5, seed: int = 2019):
    fmu = ctx.fmu
    derivs = [d.variable for d in fmu.md.derivatives]
    states = list(model.STATE_NAMES + model.RIDE_STATE_NAMES)
    require([d.derivative.name for d in derivs] == states,
             f"states {[d.derivative.name for d in derivs]}")
    nx = len(states)
    inst = fmu.model_instance()
    try:
        got = inst.getNumberOfContinuousStates()
        require(got == nx, f"{got} continuous states, not {nx}")
        p = model.parameter_tuple({})
        r = model.bump_road(p)
        rng = random.Random(seed)
        for _ in range(n):
            y = tuple(rng.uniform(-0.05, 0.05) for _ in range(5)) + tuple(
                rng.uniform(-0.5, 0.5) for _ in range(5))
            z = tuple(rng.uniform(-0.5, 0.5) for _ in model.RIDE_STATE_NAMES)
            t = rng.uniform(0.0, 0.8)
            inst.setTime(t)
            inst.setContinuousStates((ctypes.c_double * nx)(*y, *z), nx)
            dx = (ctypes.c_double * nx)()
            inst.getContinuousStateDerivatives(dx, nx)
            u = road_u(r, t)
            k = model.derivative(y, p, u)
            expect = list(k) + list(model.ride_rates(z, y, p, u, k[5]))
            require(list(dx) == expect,
                     f"t={t}: fmi3GetContinuousStateDerivatives {list(dx)} != {expect}")
            via_vars = inst.getFloat64([d.valueReference for d in derivs])
            require(list(via_vars) == expect, f"t={t}: derivative variables differ")
            back = (ctypes.c_double * nx)()
            inst.getContinuousStates(back, nx)
            require(list(back) == list(y + z), "fmi3GetContinuousStates does not return the states set")
        inst.terminate()
    finally:
        free_instance(inst)
    return (f"{n} random states/times: fmi3GetContinuousStateDerivatives and the {nx} derivative "
            f"variables == fmu_src.model.derivative and ride_rates bit for bit")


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
        diff = differing(a, b)
        require(not diff, f"configuration {k} differs when run beside the others: {diff[:4]}")
    require(alone[0]["a_p_absmax"] != alone[1]["a_p_absmax"], "k_p had no effect")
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
        fmu.step(inst, 0.0, model.T_END)
        first = dict(zip(fmu.outputs, fmu.get(inst, fmu.outputs)))
        inst.reset()
        fmu.initialize(inst)
        fmu.step(inst, 0.0, model.T_END)
        second = dict(zip(fmu.outputs, fmu.get(inst, fmu.outputs)))
        inst.terminate()
    finally:
        free_instance(inst)
    diff = differing(first, second)
    require(not diff, f"CS outputs differ after reset: {diff[:4]}")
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
                                              stop_time=model.T_END, output_interval=1e-3,
                                              relative_tolerance=1e-8,
                                              output=["a_p", "a_v", "x_p", "theta"]))
        finally:
            free_instance(m)
        a, b = runs
        same = a.shape == b.shape and all(np.array_equal(a[n], b[n]) for n in a.dtype.names)
        require(same, "ME (CVode) trajectories differ after fmi3Reset")
        notes.append(f"ME: CVode trajectory of {len(a)} rows")
    return "fmiReset + rerun bit-identical (" + "; ".join(notes) + ")"
