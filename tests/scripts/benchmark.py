"""Benchmark of the plant: ``python tests/scripts/benchmark.py [--quick]`` prints one table.

Not a test (pytest collects only ``test_*.py``). Every row is one function returning a dict;
``main`` builds the FMU once, runs the rows and prints the table, so more rows (campaign wall
time, workers) can be added as functions. Measurements that must not share a process (the
pure-Python path, cold/warm JIT, RSS) run this file again as a worker: ``--worker NAME``.

Rows:
  naive      fmpy.simulate_fmu per design (default output interval), per simulation
  plant      one evaluation through the optimizer's plant (optimizer.plant.FmuPlant, a kept-
             instantiated fmpy FMU2Slave): reset, setupExperiment, enterInitializationMode,
             setReal(7 design values), exitInitializationMode, doStep(0, 3 s), getReal(8
             metrics); numba and pure Python
  campaign   the paper campaign (1530 evaluations) in a fresh process at 1 and 2 workers,
             numba and pure Python: start-up (imports, worker processes, FMU extraction) plus
             the evaluations; the report and plots are timed separately
  kernel     the compiled integrate called directly, no FMI, as an evaluation runs it (the road
             read from its samples at the RK4 stage times)
  floor      a minimal compiled scalar RK4 of the same equations written here (road tabulated
             at the half steps, reciprocal masses, the paper's five peaks only, the kernel's
             fast-math flags): the floor the issue quotes, for the ratio of the paper's
             evaluation to it
  first-eval time from starting a fresh Python to the first evaluation's metrics, with an
             empty kernel cache (cold: JIT compile) and with the cache filled (warm)
  rss        RSS of one process after 1,000 and 10,000 plant evaluations
  road       one evaluation (reset ... doStep(0, 3 s) ... getReal) on the paper's bump and on
             an ISO 8608 class-C road (road = 2) through the same FMU2Slave calls, numba,
             in one fresh process; the road's one-time generation is reported apart; in the
             same loop the plant's evaluation of the paper's study (the measures it reads),
             the ratio to the floor that the performance target is about
  kernel-road the compiled integrate on the class-C road (3 s), beside the bump's

``--compare-fmu OLD.fmu`` (repeatable) adds the bump evaluation of other builds (e.g. the commit
before the ride measures) in the same run, for before/after ratios.
  checkpoint the run store's commit per iteration and the checkpoint's size, 10 particles at
             1k and 4k iterations (250 and 1k with --quick): O(1) means equal numbers
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from fmu_src import model  # noqa: E402

#: The paper's design box (the study's: optimizer/paper.toml, [design]).
DESIGN_BOX = tomllib.loads((ROOT / "optimizer" / "paper.toml").read_text())["design"]

METRICS = model.METRIC_NAMES


def designs(n, seed=1):
    rng = random.Random(seed)
    return [[rng.uniform(*DESIGN_BOX[k]) for k in model.DESIGN_NAMES] for _ in range(n)]


def Plant(fmu):
    """The optimizer's plant for the paper's study, as a campaign builds it: ``evaluate(x)``
    is one design evaluation (reset, setupExperiment, the set calls of the design and the
    fixed values, enterInitializationMode, exitInitializationMode, getReal of the values set,
    doStep(0, 3 s), getReal of the running metrics)."""
    from optimizer import paper_config
    from optimizer.campaign import plant_spec
    from optimizer.plant import FmuPlant
    return FmuPlant(plant_spec(paper_config(), Path(fmu)))


def _median_ms(fn, xs, repeats):
    times = []
    for i in range(repeats):
        x = xs[i % len(xs)]
        t = time.perf_counter()
        fn(x)
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def _rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


# -- workers (run in a fresh process) --------------------------------------------------------

def worker_plant(fmu, repeats):
    plant = Plant(fmu)
    xs = designs(50)
    plant.evaluate(xs[0])  # first call: JIT load/compile
    kernel = sys.modules["halfcar_core.kernel"]
    ms = _median_ms(plant.evaluate, xs, repeats)
    return {"ms": ms, "compiled": kernel.COMPILED, "info": kernel.INFO}


def worker_first_eval(fmu, repeats):
    t0 = float(os.environ["BENCH_T0"])
    metrics = Plant(fmu).evaluate(designs(1)[0])
    return {"s": time.time() - t0, "a_p_max": metrics.metrics["a_p_max"]}


def worker_rss(fmu, repeats):
    plant = Plant(fmu)
    xs = designs(100)
    rss = {}
    for i in range(1, repeats + 1):
        plant.evaluate(xs[i % len(xs)])
        if i in (1000, repeats):
            rss[i] = _rss_mb()
    return {"rss": rss}


def worker_campaign(fmu, workers):
    """The paper campaign in this fresh process: start-up + 1530 evaluations, then the report."""
    t0 = time.perf_counter()
    from optimizer import campaign, paper_config
    finish = {}
    real_finish = campaign._finish

    def timed_finish(*args):
        finish["t"] = time.perf_counter()
        return real_finish(*args)
    campaign._finish = timed_finish
    with tempfile.TemporaryDirectory(prefix="halfcar_bench_run_") as out:
        cfg = paper_config().with_overrides(fmu=str(fmu), workers=workers, out=out)
        r = campaign.run(cfg, progress=False)
    t1 = time.perf_counter()
    return {"campaign_s": finish["t"] - t0, "loop_s": r.wall_time, "total_s": t1 - t0,
            "best": r.best.objective, "evaluations": r.evaluations}


def worker_road(fmu, repeats):
    """Bump vs class-C road: the plant's call sequence on one kept FMU2Slave (Integer
    parameters too, which the optimizer's plant does not set)."""
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(fmu)
    unzip = fmpy.extract(fmu, tempfile.mkdtemp(prefix="halfcar_bench_road_"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    s.instantiate()
    design_vr = [vr[n] for n in model.DESIGN_NAMES]
    read_vr = [vr[n] for n in ("a_p_absmax", "a_v_absmax", "a_p_max", "tire_defl_f_absmax",
                               "tire_defl_r_absmax", "a_p_w_rms", "DLC_f", "DLC_r")
               if n in vr]
    road_vr = [vr["road"], vr.get("road_class", -1)]

    def evaluate(x, road, T=3.0, measures=True):
        s.reset()
        s.setupExperiment(startTime=0.0, stopTime=T)
        s.enterInitializationMode()
        s.setReal(design_vr, x)
        if road != 1:
            s.setInteger(road_vr, [road, 3])
        if not measures:
            s.setInteger([vr["ride_measures"]], [0])
        s.exitInitializationMode()
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=T)
        return s.getReal(read_vr)
    xs = designs(50)
    out = {}
    plant = Plant(fmu)
    plant.evaluate(xs[0])
    roads = (1, 2) if "road_class" in vr else (1,)
    for road in roads:
        t = time.perf_counter()
        evaluate(xs[0], road)  # first call: JIT load; for road 2 also the profile generation
        out[f"first{road}"] = 1e3 * (time.perf_counter() - t)
    # With BENCH_KERNELS=1 the floor and the compiled kernel (no FMI) are timed in the same
    # loop, so that their ratios to the evaluations hold under a load that comes and goes.
    kernels = {}
    if os.environ.get("BENCH_KERNELS") == "1":
        kernels = _kernel_cases(xs)
        out["kernel_notes"] = kernels.pop("notes")
    # The roads interleaved in blocks (a load that comes and goes hits both alike): 3 s
    # evaluations, then 30 s ones (per 3 s: per simulated second).
    for T, suffix, n in ((3.0, "", repeats), (30.0, "_30", max(20, repeats // 10))):
        cases = {str(road): (lambda i, road=road: evaluate(xs[i % len(xs)], road, T))
                 for road in roads}
        if T == 3.0:
            cases.update(kernels)
            # the optimizer's own evaluation of the paper's study (what it reads: the peaks)
            cases["plant"] = lambda i: plant.evaluate(xs[i % len(xs)])
            if "ride_measures" in vr:  # the switch: the paper's peaks only
                cases["off"] = lambda i: evaluate(xs[i % len(xs)], 1, T, measures=False)
        times = {k: [] for k in cases}
        block = 10  # calls of one case in a row: each runs warm, as in a campaign's loop
        for i0 in range(0, n, block):
            for k, fn in cases.items():
                for i in range(i0, min(n, i0 + block)):
                    t = time.perf_counter()
                    fn(i)
                    times[k].append(time.perf_counter() - t)
        for k in cases:
            scale = 3.0 / T if k in ("1", "2", "off") else 1.0
            out[f"ms{k}{suffix}"] = 1e3 * statistics.median(times[k]) * scale
    kernel = sys.modules["halfcar_core.kernel"]
    out["info"] = kernel.INFO
    return out


WORKERS = {"plant": worker_plant, "first_eval": worker_first_eval, "rss": worker_rss,
           "campaign": worker_campaign, "road": worker_road}


def run_worker(name, fmu, repeats, **env):
    full_env = {**os.environ, **env, "BENCH_T0": repr(time.time())}
    out = subprocess.run([sys.executable, __file__, "--worker", name, "--fmu", str(fmu),
                          "--repeats", str(repeats)], capture_output=True, text=True,
                         env=full_env, timeout=3600)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"worker {name} failed (rc {out.returncode}):\n{out.stderr[-3000:]}")
    result = json.loads(lines[-1])
    result["rc"] = out.returncode
    return result


# -- rows --------------------------------------------------------------------------------------

def measure_naive(fmu, repeats):
    """(a) fmpy.simulate_fmu per design, default output interval."""
    from fmpy import simulate_fmu
    xs = designs(repeats)
    start = dict(zip(model.DESIGN_NAMES, xs[0]))
    simulate_fmu(str(fmu), start_values=start)  # warm the kernel cache / imports
    ms = _median_ms(lambda x: simulate_fmu(str(fmu), start_values=dict(zip(model.DESIGN_NAMES, x))),
                    xs, repeats)
    return {"row": "naive fmpy.simulate_fmu (per simulation)", "ms": ms}


def measure_plant(fmu, repeats, numba=True):
    """(b) one evaluation through the kept-instantiated FMU, in a fresh process."""
    env = {} if numba else {"HALFCAR_NUMBA": "0"}
    r = run_worker("plant", fmu, repeats, **env)
    label = "numba" if r["compiled"] else "pure Python"
    return {"row": f"plant per evaluation, {label}", "ms": r["ms"], "note": r["info"]}


def _kernel_case(road_code, ride_measures=1):
    """``run(x)``: the compiled integrate over 3 s at 1 ms from rest, as one FMU evaluation runs
    it (the road read from its samples at the stage times, made once: fmu_src.cosim.Simulation.step);
    ``road_code`` 1 is the paper's bump, 2 a class-C ISO 8608 road at 22.2 m/s."""
    from fmu_src import iso8608, kernel
    kernel.load()
    p0 = model.parameter_tuple({})
    if road_code == 1:
        tab, r = model.NO_TABLE, model.bump_road(p0)
    else:
        tab = iso8608.table(3, 1)
        r = (0.0, 22.2, p0[model.P.L_f] + p0[model.P.L_r], 1 / iso8608.DX, float(iso8608.GRID))
    samples = model.sample_table(3000)
    kernel.road_samples(samples, road_code, r, tab, 0.0, 1e-3, 0, 3000)

    def run(x):
        p = model.parameter_tuple({**dict(zip(model.DESIGN_NAMES, x)),
                                   "ride_measures": ride_measures})
        m, _ = kernel.start(p, road_code, r, tab, 0.0, model.ZERO_STATE)
        return kernel.integrate(model.ZERO_STATE, m, p, samples, 1e-3, 3000)
    return run, kernel.INFO


def _kernel_cases(xs):
    """``{name: fn(i)}``: the floor (:func:`_floor_kernel`, and with FMA contraction) and the
    compiled integrate on the bump and on the class-C road, called directly (no FMI) as an
    evaluation runs it, for design ``xs[i]``; ``notes``: what they say."""
    bump, info = _kernel_case(1)
    road, _ = _kernel_case(2)
    rk4, rk4_fma = _floor_kernel(), _floor_kernel(fastmath={"contract"})
    floor_inputs = [_floor_inputs(dict(zip(model.DESIGN_NAMES, x))) for x in xs]
    q0, ut0 = _floor_inputs(model.UNOPTIMIZED)
    peaks = rk4(q0, ut0, 1e-3, 3000)
    bump_off, _ = _kernel_case(1, ride_measures=0)
    cases = {"floor": lambda i: rk4(*floor_inputs[i % len(xs)], 1e-3, 3000),
             "fma": lambda i: rk4_fma(*floor_inputs[i % len(xs)], 1e-3, 3000),
             "kbump": lambda i: bump(xs[i % len(xs)]), "kroad": lambda i: road(xs[i % len(xs)]),
             "koff": lambda i: bump_off(xs[i % len(xs)])}
    for fn in cases.values():
        fn(0)
    cases["notes"] = {"peaks": [peaks[0], peaks[2]], "info": info}
    return cases


def measure_road(fmu, repeats, compare=None):
    """Bump and class-C road evaluations in a fresh process, the floor and the compiled kernel
    timed in the same loop; ``compare``: other builds' bump evaluations, each in a process
    run alternately with this build's (three times each, medians; once with --quick)."""
    rows = []
    r = run_worker("road", fmu, repeats, BENCH_KERNELS="1")
    notes = r["kernel_notes"]
    rows.append({"row": "compiled floor: scalar RK4, road at the half steps (paper peaks only)",
                 "ms": r["msfloor"],
                 "note": f"un-optimized design: max a_p {notes['peaks'][0]:.6f} (MODEL.md 6.3968), "
                         f"max|a_v| {notes['peaks'][1]:.6f} (7.3695); compiled like the kernel "
                         f"(no fast math); with FMA contraction, which the FMU does not use (its "
                         f"results equal the pure-Python path's bit for bit), {r['msfma']:.3f} ms"})
    rows.append({"row": "compiled kernel direct (no FMI)", "ms": r["mskbump"], "note": notes["info"]})
    rows.append({"row": "compiled kernel direct on the class-C road (no FMI)", "ms": r["mskroad"]})
    rows.append({"row": "evaluation on the bump, 3 s", "ms": r["ms1"]})
    rows.append({"row": "evaluation on an ISO 8608 class-C road, 3 s", "ms": r["ms2"],
                 "note": f"first evaluation {r['first2']:.0f} ms (bump's first: "
                         f"{r['first1']:.0f} ms): the road's one-time generation"})
    rows.append({"row": "evaluation on the bump, 30 s, per 3 s", "ms": r["ms1_30"]})
    rows.append({"row": "evaluation on the class-C road, 30 s, per 3 s", "ms": r["ms2_30"]})
    rows.append({"row": "random road / bump per simulated second, 3 s evaluations (target <= 1.2)",
                 "value": f"{r['ms2'] / r['ms1']:.2f} x"})
    rows.append({"row": "random road / bump per simulated second, 30 s evaluations",
                 "value": f"{r['ms2_30'] / r['ms1_30']:.2f} x"})
    rows.append({"row": "random road / bump, compiled kernel (no FMI)",
                 "value": f"{r['mskroad'] / r['mskbump']:.2f} x"})
    rows.append({"row": "compiled kernel (all measures) / floor (paper peaks only)",
                 "value": f"{r['mskbump'] / r['msfloor']:.2f} x"})
    rows.append({"row": "evaluation on the bump, all measures read (FMI, 3 s) / floor",
                 "value": f"{r['ms1'] / r['msfloor']:.2f} x",
                 "note": f"FMI and the slave's Python: {r['ms1'] - r['mskbump']:.3f} ms per "
                         f"evaluation beside the kernel's {r['mskbump']:.3f} ms"})
    rows.append({"row": "paper evaluation, the optimizer's plant (FMI, 3 s)", "ms": r["msplant"]})
    rows.append({"row": "paper evaluation, the optimizer's plant / floor (target <= 1.5)",
                 "value": f"{r['msplant'] / r['msfloor']:.2f} x"})
    rows.append({"row": "compiled kernel, ride_measures = 0 (paper peaks only)", "ms": r["mskoff"]})
    rows.append({"row": "evaluation on the bump, 3 s, ride_measures = 0", "ms": r["msoff"]})
    rows.append({"row": "all new measures: evaluation on / off (target <= 1.3)",
                 "value": f"{r['ms1'] / r['msoff']:.2f} x"})
    rows.append({"row": "all new measures: compiled kernel on / off",
                 "value": f"{r['mskbump'] / r['mskoff']:.2f} x"})
    rows.append({"row": "evaluation with ride_measures = 0 / floor",
                 "value": f"{r['msoff'] / r['msfloor']:.2f} x"})
    rounds = 1 if repeats < 1000 else 3
    for k, path in enumerate(compare or []):
        this, other = [], []
        for _ in range(rounds):
            this.append(run_worker("road", fmu, repeats)["ms1"])
            other.append(run_worker("road", path, repeats)["ms1"])
        a, b = statistics.median(this), statistics.median(other)
        rows.append({"row": f"bump evaluation, this build / compare build {k + 1}",
                     "value": f"{a / b:.2f} x",
                     "note": f"{a:.3f} ms vs {b:.3f} ms ({path}), medians of {rounds} "
                             f"alternating processes"})
    return rows


def _floor_kernel(fastmath=None):
    """The floor the issue quotes: a minimal compiled scalar RK4 of the model's equations
    (MODEL.md, written out here, sharing no code with the core), the road tabulated at the
    half steps in an array, reciprocal masses, and only the five peaks of paper eq. 12.
    ``fastmath``: numba's flags, by default those the FMU's kernel is compiled with."""
    import numba
    from fmu_src import kernel
    flags = kernel.FASTMATH if fastmath is None else fastmath

    @numba.njit(inline="always")
    def f(y, q, uf, duf, ur, dur):
        (i_wf, i_wr, i_v, i_p, i_I, k_wf, k_wr, c_wf, c_wr, L_f, L_r, L_p,
         k_sf, k_sr, k_p, k_pn, c_sf, c_sr, c_p) = q
        x_p, x_wf, x_wr, x_v, th, v_p, v_wf, v_wr, v_v, v_th = y
        d = x_v - x_p - L_p * th
        Fp = k_p * d + k_pn * d * d * d + c_p * (v_v - v_p - L_p * v_th)
        Ff = k_sf * (x_wf - x_v + L_f * th) + c_sf * (v_wf - v_v + L_f * v_th)
        Fr = k_sr * (x_wr - x_v - L_r * th) + c_sr * (v_wr - v_v - L_r * v_th)
        return (v_p, v_wf, v_wr, v_v, v_th, Fp * i_p,
                (k_wf * (uf - x_wf) + c_wf * (duf - v_wf) - Ff) * i_wf,
                (k_wr * (ur - x_wr) + c_wr * (dur - v_wr) - Fr) * i_wr,
                (-Fp + Ff + Fr) * i_v, (-Ff * L_f + Fp * L_p + Fr * L_r) * i_I)

    @numba.njit(inline="always")
    def ax(y, h, k):
        return (y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3],
                y[4] + h * k[4], y[5] + h * k[5], y[6] + h * k[6], y[7] + h * k[7],
                y[8] + h * k[8], y[9] + h * k[9])

    @numba.njit(fastmath=flags)
    def rk4(q, ut, h, n):
        y = (0.0,) * 10
        h2, h6 = 0.5 * h, h / 6.0
        a_max, a_abs, v_abs, tf, tr = -np.inf, 0.0, 0.0, 0.0, 0.0
        k1 = f(y, q, ut[0, 0], ut[0, 1], ut[0, 2], ut[0, 3])
        for i in range(n):
            m0, m1, m2, m3 = ut[2 * i + 1, 0], ut[2 * i + 1, 1], ut[2 * i + 1, 2], ut[2 * i + 1, 3]
            e0, e1, e2, e3 = ut[2 * i + 2, 0], ut[2 * i + 2, 1], ut[2 * i + 2, 2], ut[2 * i + 2, 3]
            k2 = f(ax(y, h2, k1), q, m0, m1, m2, m3)
            k3 = f(ax(y, h2, k2), q, m0, m1, m2, m3)
            k4 = f(ax(y, h, k3), q, e0, e1, e2, e3)
            y = (y[0] + h6 * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
                 y[1] + h6 * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
                 y[2] + h6 * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
                 y[3] + h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
                 y[4] + h6 * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
                 y[5] + h6 * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
                 y[6] + h6 * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
                 y[7] + h6 * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
                 y[8] + h6 * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8]),
                 y[9] + h6 * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9]))
            k1 = f(y, q, e0, e1, e2, e3)
            a_max = max(a_max, k1[5])
            a_abs = max(a_abs, abs(k1[5]))
            v_abs = max(v_abs, abs(k1[8]))
            tf = max(tf, abs(y[1] - e0))
            tr = max(tr, abs(y[2] - e2))
        return a_max, a_abs, v_abs, tf, tr
    return rk4


def _floor_inputs(design, n=3000, h=1e-3):
    """The floor's parameters and the paper's bump (MODEL.md, eqs. 7-8) at t = 0, h/2, h, ..."""
    P = {**model.TABLE1, **design}
    q = tuple(1.0 / P[k] for k in ("m_wf", "m_wr", "m_v", "m_p", "I_v")) + tuple(
        float(P[k]) for k in ("k_wf", "k_wr", "c_wf", "c_wr", "L_f", "L_r", "L_p", "k_sf",
                              "k_sr", "k_p", "k_pn", "c_sf", "c_sr", "c_p"))
    V, height, wavelength = 22.2, 0.05, 11.1
    om, T, xi = 2 * np.pi * V / wavelength, wavelength / V, (P["L_f"] + P["L_r"]) / V
    t = np.arange(2 * n + 1) * (h / 2)
    ut = np.zeros((2 * n + 1, 4))
    for col, tt in ((0, t), (2, t - xi)):
        on = (tt >= 0) & (tt <= T)
        ut[on, col] = height * np.sin(om * tt[on])
        ut[on, col + 1] = height * om * np.cos(om * tt[on])
    return q, ut


def measure_first_eval(fmu):
    """Fresh process to first metrics: empty kernel cache (cold), then filled (warm)."""
    with tempfile.TemporaryDirectory(prefix="halfcar_bench_cache_") as cache:
        cold = run_worker("first_eval", fmu, 1, HALFCAR_CACHE_DIR=cache)
        warm = [run_worker("first_eval", fmu, 1, HALFCAR_CACHE_DIR=cache)["s"] for _ in range(3)]
    pure = run_worker("first_eval", fmu, 1, HALFCAR_NUMBA="0")
    return [{"row": "first evaluation in a fresh process, cold JIT", "ms": 1e3 * cold["s"]},
            {"row": "first evaluation in a fresh process, warm cache (median of 3)",
             "ms": 1e3 * statistics.median(warm)},
            {"row": "first evaluation in a fresh process, pure Python", "ms": 1e3 * pure["s"]}]


def measure_rss(fmu, n):
    r = run_worker("rss", fmu, n)
    rss = {int(k): v for k, v in r["rss"].items()}
    growth = 100.0 * (rss[n] / rss[1000] - 1.0)
    return {"row": f"RSS after 1k / {n // 1000}k plant evaluations (numba)",
            "value": f"{rss[1000]:.1f} MB / {rss[n]:.1f} MB ({growth:+.2f} %)"}


def measure_campaigns(fmu, repeats_numba, repeats_pure):
    """Paper campaign wall time at 1 and 2 workers, numba and pure Python (fresh processes)."""
    rows, loops = [], {}
    for numba, repeats in ((True, repeats_numba), (False, repeats_pure)):
        env = {} if numba else {"HALFCAR_NUMBA": "0"}
        path = "numba" if numba else "pure Python"
        for workers in (1, 2):
            runs = [run_worker("campaign", fmu, workers, **env) for _ in range(repeats)]
            camp = statistics.median(r["campaign_s"] for r in runs)
            loop = statistics.median(r["loop_s"] for r in runs)
            total = statistics.median(r["total_s"] for r in runs)
            loops[(numba, workers)] = loop
            rows.append({"row": f"paper campaign, {path}, {workers} worker(s): start + 1530 evals",
                         "ms": 1e3 * camp,
                         "note": f"evaluation loop {loop:.2f} s, with report and plots {total:.2f} s, "
                                 f"best F {runs[0]['best']:.5f}"})
    for numba in (True, False):
        eff = loops[(numba, 1)] / (2 * loops[(numba, 2)])
        rows.append({"row": f"parallel efficiency 1 -> 2 workers ({'numba' if numba else 'pure Python'}, "
                            f"evaluation loop)", "value": f"{100 * eff:.0f} %"})
    return rows


def _print(rows, notes=True):
    print(f"{'measurement':<78} {'median':>14}")
    for r in rows:
        value = r.get("value") or (f"{r['ms'] / 1e3:.2f} s" if r["ms"] >= 1e3 else f"{r['ms']:.3f} ms")
        print(f"{r['row']:<78} {value:>14}")
    if notes:
        for r in rows:
            if r.get("note"):
                print(f"  [{r['row']}] {r['note']}")
def measure_checkpoint(fmu, iterations):
    """Commit cost per iteration and checkpoint size of the run store at growing run lengths."""
    from optimizer import campaign, paper_config, store
    out = {}
    real = store.RunStore.commit
    for n in iterations:
        spent = []

        def timed(self, *args, **kw):
            t = time.perf_counter()
            real(self, *args, **kw)
            spent.append(time.perf_counter() - t)
        store.RunStore.commit = timed
        try:
            with tempfile.TemporaryDirectory(prefix="halfcar_bench_ck_") as tmp:
                cfg = paper_config().with_overrides(fmu=str(fmu), swarm_size=10, iterations=n,
                                                    workers=1, out=tmp)
                t = time.perf_counter()
                r = campaign.run(cfg, progress=False)
                wall = time.perf_counter() - t
                size = (r.run_dir / "checkpoint.json").stat().st_size
        finally:
            store.RunStore.commit = real
        tenth = max(1, len(spent) // 10)  # first and last tenth of the same run (same noise)
        out[n] = (1e3 * statistics.median(spent[:tenth]), 1e3 * statistics.median(spent[-tenth:]),
                  size / 1e3, wall, r.wall_time)
    labels = " / ".join(f"{n // 1000}k" if n >= 1000 else str(n) for n in iterations)
    return [{"row": f"checkpoint commit, first / last tenth of {labels} iterations (10 particles)",
             "value": " , ".join(f"{v[0]:.1f} / {v[1]:.1f} ms" for v in out.values())},
            {"row": f"checkpoint size, {labels} iterations",
             "value": " / ".join(f"{v[2]:.1f} kB" for v in out.values())},
            {"row": f"campaign wall time (evaluation loop), {labels} iterations",
             "value": " / ".join(f"{v[3]:.0f} s ({v[4]:.0f} s)" for v in out.values())}]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--worker", choices=sorted(WORKERS))
    parser.add_argument("--fmu")
    parser.add_argument("--repeats", type=int, default=0)
    parser.add_argument("--compare-fmu", action="append",
                        help="another build's FMU (repeatable): its bump evaluation too")
    parser.add_argument("--only-road", action="store_true",
                        help="only the bump/road rows (and the kernel rows)")
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(WORKERS[args.worker](args.fmu, args.repeats)))
        sys.stdout.flush()
        os._exit(0)  # the result is printed; skip interpreter teardown

    q = args.quick
    from fmu_src.build import build
    with tempfile.TemporaryDirectory(prefix="halfcar_bench_") as tmp:
        fmu = build(tmp)
        n = 200 if q else 1000
        road_rows = measure_road(fmu, n, args.compare_fmu)
        if args.only_road:
            _print(road_rows)
            return {r["row"]: r for r in road_rows}
        rows = [measure_naive(fmu, 3 if q else 7),
                measure_plant(fmu, 200 if q else 1000, numba=True),
                measure_plant(fmu, 20 if q else 100, numba=False),
                road_rows[1], road_rows[0]] + road_rows[2:]
        rows += measure_first_eval(fmu)
        rows.append(measure_rss(fmu, 10_000))
        rows += measure_checkpoint(fmu, (250, 1000) if q else (1000, 4000))
        rows += measure_campaigns(fmu, 1 if q else 3, 1 if q else 2)
    by = {r["row"]: r for r in rows}
    naive = rows[0]["ms"]
    fast, pure, floor = rows[1]["ms"], rows[2]["ms"], rows[3]["ms"]
    _print(rows, notes=False)
    print()
    print(f"naive / plant(numba)        {naive / fast:10.1f} x")
    print(f"plant(pure) / plant(numba)  {pure / fast:10.1f} x")
    print(f"plant(numba) / kernel       {fast / floor:10.2f} x  (FMI overhead "
          f"{fast - floor:.3f} ms per evaluation)")
    print(f"plant(numba) / floor        {fast / rows[4]['ms']:10.2f} x  (different processes: "
          f"the interleaved ratio is the road rows')")
    print(f"targets: plant numba <= 1 ms: {fast <= 1.0}; plant pure <= 25 ms: {pure <= 25.0}")
    for r in rows:
        if r.get("note"):
            print(f"  [{r['row']}] {r['note']}")
    return by


if __name__ == "__main__":
    main()
