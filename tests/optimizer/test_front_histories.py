"""A Pareto front's time histories: sampled on every worker of a pool (a failing design has
none, the others are unaffected), thinned to each output's envelope of recorded samples."""
from __future__ import annotations

import dataclasses

import numpy as np

from optimizer import campaign, config
from optimizer.executor import WorkerPool
from optimizer.histories import envelope, thinned
from optimizer.plant import FmuPlant

OUTPUTS = ["a_p_w", "susp_defl_f"]


def test_signals_of_many_designs_on_two_workers_are_one_plants_in_order(fmu_path):
    cfg = config.named("pareto")
    spec, _ = campaign.check(cfg, fmu_path)
    base = dict(cfg.baseline)
    designs = [base, {**base, "k_sf": -1.0}, {**base, "c_p": 300.0}, base]  # k_sf < 0: refused
    pool = WorkerPool(spec, 2)
    try:
        got = pool.signals_each([(d, OUTPUTS, 0) for d in designs])
    finally:
        pool.close()
    assert got[1] is None
    with FmuPlant(spec) as alone:
        for d, s in zip(designs, got):
            if s is None:
                continue
            expected = alone.signals(d, OUTPUTS)
            assert set(s) == {"time", *OUTPUTS}
            assert all(np.array_equal(s[k], expected[k]) for k in expected)
    assert not np.array_equal(got[0]["a_p_w"], got[2]["a_p_w"])


def test_coarser_sampling_reads_the_full_records_samples(fmu_path):
    """Sampling every 16th output interval (a front design's) gives the samples of the full
    record at those times: each is a communication point of the same fixed-step integration,
    not an interpolation. Equal to rounding only (1e-12 of the signal's peak; measured 2e-14):
    the steps' start times are 16 ms sums in one, 1 ms sums in the other. The last sample is
    within the stop time, also where the step does not divide it."""
    cfg = config.named("pareto")
    spec, _ = campaign.check(cfg, fmu_path)
    design = dict(cfg.baseline)
    with FmuPlant(spec) as plant:
        full = plant.signals(design, OUTPUTS)
        coarse = plant.signals(design, OUTPUTS, every=16)
        odd = plant.signals(design, OUTPUTS, every=7)  # 10 s is no multiple of 7 ms
    n = len(full["time"]) - 1  # output intervals in the record
    assert len(coarse["time"]) == n // 16 + 1
    assert coarse["time"][-1] <= cfg.fmu.stop_time
    assert np.allclose(coarse["time"], full["time"][::16][:len(coarse["time"])], rtol=0,
                       atol=1e-12)
    assert odd["time"][-1] <= cfg.fmu.stop_time < odd["time"][-1] + 0.007
    assert len(odd["time"]) == n // 7 + 1
    with FmuPlant(dataclasses.replace(spec, output_interval=1.5e-3)) as plant:
        t = plant.signals(design, OUTPUTS)["time"]  # 10 s over 1.5 ms: 6666.7 intervals
    assert len(t) == 6667 and t[-1] <= cfg.fmu.stop_time
    for name in OUTPUTS:
        expected = full[name][::16][:len(coarse["time"])]
        assert np.max(np.abs(coarse[name] - expected)) <= 1e-12 * np.max(np.abs(expected))
        assert not np.array_equal(coarse[name], full[name][:len(coarse["time"])])


def test_thinned_keeps_each_outputs_peaks_at_its_recorded_samples():
    rng = np.random.default_rng(3)
    n = 10001
    t = np.arange(n) * 1e-3
    signals = {"time": t, "a": rng.standard_normal(n).cumsum(),
               "b": np.sin(40 * t) + 0.1 * rng.standard_normal(n)}
    out = thinned(signals, 300)
    keep = np.searchsorted(t, out["time"])
    assert np.array_equal(t[keep], out["time"]) and np.all(np.diff(keep) > 0)
    assert len(keep) <= 2 * 300
    for name in ("a", "b"):
        assert np.array_equal(out[name], signals[name][keep])  # every value as recorded
        assert out[name].max() == signals[name].max() and out[name].min() == signals[name].min()
        # each output's own envelope is among the samples kept
        et, _ = envelope(t, signals[name], 300)
        assert set(et) <= set(out["time"])
    short = {"time": t[:50], "a": signals["a"][:50]}
    assert all(np.array_equal(thinned(short, 300)[k], short[k]) for k in short)
