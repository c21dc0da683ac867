"""Calibration: the FMU parameters (``[design]``) that make its outputs fit measured
records, by weighted least squares (:mod:`optimizer.least_squares`), with the estimate's
intervals, correlations and verdicts (:mod:`optimizer.calibration`).

Each ``[[scenarios]]`` entry is one experiment with its record (``data = "x.csv"``);
``[calibrate] signals`` maps FMU outputs to the records' columns with each measurement's
``sigma``. Every design is simulated once per experiment with a communication point at
each measured time (the plant's ``Condition.times``), so the outputs are compared with the
measurement where it was taken: nothing is resampled.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .. import schema
from ..calibration import CalibrationProblem, Experiment, Fit, agreement, fit
from ..errors import ConfigError
from ..least_squares import LeastSquares, LeastSquaresSettings
from ..measured import Signal
from ..trial import Trial
from .base import Damaged, StudyKind, canonical, replay

_SOLVER = tuple(f.name for f in dataclasses.fields(LeastSquaresSettings))


@dataclass(frozen=True)
class CalibrateSettings(LeastSquaresSettings):
    """``[calibrate]``: the signals compared (at least one), and the solver's settings."""
    signals: tuple[Signal, ...] = ()

    def __post_init__(self):
        super().__post_init__()
        if not self.signals:
            raise ValueError("calibrate.signals must list at least one {output, column, sigma}")
        seen = set()
        for i, s in enumerate(self.signals):
            if s.output in seen:
                raise ValueError(f"calibrate.signals[{i}].output = {s.output!r} is compared "
                                 f"twice")
            seen.add(s.output)

    @property
    def solver(self) -> LeastSquaresSettings:
        return LeastSquaresSettings(**{k: getattr(self, k) for k in _SOLVER})


def _sigma(value, where, context) -> float:
    if schema.number(value, where) <= 0:
        raise ConfigError(f"{where} = {value!r} must be > 0")
    return float(value)


def _flag(value, where, context) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{where} = {value!r} must be true or false")
    return value


#: ``column`` when it is not given: the output's name.
_AS_OUTPUT = object()

#: A signal: ``{output, column, sigma, optional}``; ``sigma`` and ``optional`` are read
#: first, so that theirs is the error said where several keys are wrong.
schema.describe(
    Signal, output=schema.key(read=schema.variable, needs=("sigma", "optional")),
    column=schema.key(absent=_AS_OUTPUT, needs=("output",), read=lambda v, where, c: (
        c["output"] if v is _AS_OUTPUT else schema.variable(v, where))),
    sigma=schema.key(read=_sigma, hint="the measurement's standard deviation, in the "
                                       "output's unit"),
    optional=schema.key(read=_flag))

#: ``[calibrate]``: integers ``starts`` and ``iterations``, numbers ``ftol xtol gtol
#: fd_step`` (LeastSquaresSettings checks their ranges), then ``signals``.
schema.describe(
    CalibrateSettings, starts=schema.key(read=schema.integer),
    iterations=schema.key(read=schema.integer),
    **{name: schema.key(read=schema.finite) for name in ("ftol", "xtol", "gtol", "fd_step")},
    signals=schema.key(needs=_SOLVER,
                       read=schema.tables(Signal, "must be a list of {output, column, sigma}")))


class CalibrateStudy(StudyKind):
    """Multi-start bounded least squares of the weighted residuals over every experiment
    and signal; the result is the estimate and its statistics."""
    name = "calibrate"
    settings_type = CalibrateSettings
    budget = {"swarm_size": "starts", "iterations": "iterations"}
    needs = ("scipy",)
    #: A calibration hands over its estimate (estimate.ssv, estimate.ssp).
    handover_stem = "estimate"
    step_name, member_name = "batch", "design"
    history_columns = ("batch", "evaluations", "start", "ssr", "best", "failed")
    progress_keys = ("best",)
    own_objective = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.solver = LeastSquares(self.lower, self.upper, self.problem.size,
                                   self.settings.solver, self.seed)
        self.best_ssr = math.inf
        #: The result (:meth:`conclude`).
        self.fit: Fit | None = None
        self.estimate: Trial | None = None
        self.agreement: list[dict] = []

    # -- settings and the problem ------------------------------------------------------

    @classmethod
    def check(cls, settings, objective) -> None:
        if objective.terms or objective.constraints:
            raise ConfigError("objective: a calibrate study minimizes its weighted residuals; "
                              "it takes no [objective]")

    @classmethod
    def problem(cls, cfg) -> CalibrationProblem:
        """The experiments' records, read and checked against the config (one-line
        ConfigErrors naming the field)."""
        from .. import measured
        if not cfg.scenarios:
            raise ConfigError("scenarios: a calibrate study needs at least one [[scenarios]] "
                              "entry (an experiment, with data = \"record.csv\")")
        if cfg.report.measures:
            raise ConfigError("report.measures: a calibrate study reads its signals at the "
                              "measured times and computes no measures")
        signals = cfg.settings.signals
        experiments = []
        for s in cfg.scenarios:
            where = f"scenarios.{s.name}.data"
            if not s.data:
                raise ConfigError(f"{where} is missing (the experiment's measured record, "
                                  f"a CSV file)")
            record = measured.read(s.data, where)
            stop = cfg.stop_time_of(s.name)
            if record.time[-1] > stop:
                raise ConfigError(f"{where} = {s.data!r}: its last time {record.time[-1]:g} s "
                                  f"is after the experiment's stop time {stop:g} s")
            values = []
            for i, sig in enumerate(signals):
                column = record.columns.get(sig.column)
                if column is None and not sig.optional:
                    raise ConfigError(
                        f"calibrate.signals[{i}].column = {sig.column!r} is not a column of "
                        f"{where} = {s.data!r} (its columns: {', '.join(record.columns)}; "
                        f"optional = true allows its absence)")
                values.append(column)
            if all(v is None for v in values):
                raise ConfigError(f"{where} = {s.data!r} has none of the signals' columns")
            experiments.append(Experiment(s.name, record.time, tuple(values), record.sha256))
        return CalibrationProblem(cfg.objective, (), cfg.scenarios, signals, tuple(experiments))

    @classmethod
    def plant_spec(cls, cfg, spec):
        """Each experiment simulated with a communication point at every measured time,
        its signals' outputs read there."""
        problem = cls.problem(cfg)
        conditions = tuple(dataclasses.replace(c, times=tuple(map(float, ex.times)))
                           for c, ex in zip(spec.conditions, problem.experiments))
        return dataclasses.replace(spec, conditions=conditions,
                                   series=tuple(s.output for s in problem.signals))

    # -- the algorithm -----------------------------------------------------------------

    @property
    def done(self) -> bool:
        return self.solver.done

    @property
    def step(self) -> int:
        return self.solver.batches

    @property
    def total(self) -> int:
        """At most: every start's residual evaluations, each with its Jacobian."""
        return self.settings.starts * 2 * self.settings.iterations

    @property
    def batch_size(self) -> int:
        return self.solver.batch_size

    def ask(self) -> np.ndarray:
        self._start = len(self.solver.runs)
        return self.solver.ask()

    def tell(self, scored: list[Trial], evaluations: int) -> dict:
        ssr = [s.objective for s in scored if s.ok]
        self.best_ssr = min([self.best_ssr, *ssr])
        self.solver.tell([np.array(s.residuals) if s.ok else None for s in scored])
        return {"batch": self.solver.batches - 1, "evaluations": evaluations,
                "start": self._start, "ssr": min(ssr, default=math.inf),
                "best": self.best_ssr, "failed": int(sum(not s.ok for s in scored))}

    def state(self) -> dict | None:
        return {"batches": self.solver.batches, "best": self.best_ssr,
                "data": {e.name: e.sha256 for e in self.problem.experiments}}

    def restore(self, records: Iterable[dict], history: Sequence[dict] | None = None) -> None:
        """Replay the solver from its seed with the recorded residuals; the records must
        be the experiments' the run started with (by sha256)."""
        stored = self._stored or {}
        for name, digest in (stored.get("data") or {}).items():
            now = {e.name: e.sha256 for e in self.problem.experiments}.get(name)
            if now != digest:
                raise Damaged(f"scenarios.{name}.data changed since the run started (sha256 "
                              f"{str(now)[:12]} != {str(digest)[:12]})")
        replay(self, records, self.problem, self.names, history)
        if canonical(self.state()) != canonical(stored or self.state()):
            raise Damaged("the solver's state is not what its records give")

    def noted(self) -> list[list[float]]:
        best = self.solver.best()
        return [] if best is None else [list(self.lower + best.u * (self.upper - self.lower))]

    def conclude(self, result, noted: list) -> None:
        best = self.solver.best()
        if best is None:
            return
        result.best = self.estimate = noted[0]
        span = self.upper - self.lower
        x = self.lower + best.u * span
        self.fit = fit(self.names, x, best.jacobian / span, best.residuals, self.lower,
                       self.upper)
        self.agreement = self._agreement(result)

    def _agreement(self, result) -> list[dict]:
        """NRMSE and R^2 per experiment and signal, of the estimate and the baseline."""
        p = self.problem
        shown = [("estimate", self.estimate)]
        if result.baseline is not None and result.baseline.ok:
            shown.append(("baseline", result.baseline))
        sims = {label: p.simulated(t) for label, t in shown}
        rows = []
        for e, j, _ in p.blocks:
            ex, sig = p.experiments[e], p.signals[j]
            row = {"experiment": ex.name, "output": sig.output, "column": sig.column,
                   "samples": len(ex.times)}
            for label, sim in sims.items():
                a = agreement(ex.name, sig.output, ex.measured[j], sim[e][j])
                row[f"nrmse_{label}"], row[f"r2_{label}"] = a.nrmse, a.r2
            rows.append(row)
        return rows

    # -- the result --------------------------------------------------------------------

    def own(self, result, report, mine: str = "") -> list:
        return [] if self.estimate is None else [(f"estimate{mine}", self.estimate)]

    def result_fields(self) -> dict:
        span = self.upper - self.lower
        out = {"starts": [s.to_dict(self.lower, span) for s in self.solver.runs],
               "agreement": self.agreement}
        if self.fit is not None:
            out.update(self.fit.to_dict())
        return {"calibration": out}

    def describe(self) -> str:
        s = self.settings
        return (f"calibration: bounded least squares (scipy trf), {s.starts} starts "
                f"(Latin hypercube), at most {s.iterations} residual evaluations each, "
                f"{self.problem.size} residuals in {len(self.problem.experiments)} experiments")

    def write_tables(self, result, run_dir: Path) -> None:
        """calibration.csv (per parameter: baseline, estimate, interval, verdict) and
        agreement.csv (per experiment and signal: NRMSE and R^2)."""
        from ..atomic import write_csv
        if self.fit is None:
            return
        f, base = self.fit, result.baseline
        write_csv(run_dir / "calibration.csv",
                  ["parameter", "baseline", "estimate", "stderr", "low", "high", "verdict"],
                  ([n, base.design[n] if base else "", f.estimate[i], f.stderr[i], f.low[i],
                    f.high[i], f.verdict(i)] for i, n in enumerate(f.names)))
        if self.agreement:
            cols = list(self.agreement[0])
            write_csv(run_dir / "agreement.csv", cols, ([r[c] for c in cols]
                                                        for r in self.agreement))

    def figure_name(self, experiment: str) -> str:
        return f"fit_{experiment}.png"

    def plot(self, result, cfg, trials, run_dir: Path) -> None:
        """fit_<experiment>.png: measured and simulated signals (estimate, baseline) and
        the estimate's residuals, with units."""
        from .. import plots
        if self.estimate is None:
            return
        p = self.problem
        shown = [("estimate", self.estimate)]
        if result.baseline is not None and result.baseline.ok:
            shown.append((cfg.report.baseline_label, result.baseline))
        sims = {label: p.simulated(t) for label, t in shown}
        for e, ex in enumerate(p.experiments):
            signals = [(sig.output, result.units.get(sig.output, ""), ex.measured[j],
                        {label: sim[e][j] for label, sim in sims.items()})
                       for j, sig in enumerate(p.signals) if ex.measured[j] is not None]
            plots.plot_fit(ex.times, signals, run_dir / self.figure_name(ex.name),
                           f"{cfg.name}: experiment {ex.name}")

    def report_section(self, result, cfg, trials) -> list[str]:
        from ..report import fmt
        from ..units import suffix
        f = self.fit
        lines = ["## Calibration", ""]
        if f is None:
            return lines + ["Every start failed: no estimate.", ""]
        refs = list(result.references.items())
        head = (["parameter", cfg.report.baseline_label] if result.baseline else ["parameter"])
        head += [cfg.report.label(k) for k, _ in refs]
        head += ["estimate", f"{f.confidence * 100:g} % interval", "verdict"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for i, n in enumerate(f.names):
            cells = [f"`{n}`{suffix(n, result.units)}"]
            if result.baseline:
                cells.append(fmt(result.baseline.design[n]))
            cells += [fmt(t.design[n]) for _, t in refs]
            cells += [fmt(f.estimate[i]), f"[{fmt(f.low[i])}, {fmt(f.high[i])}]", f.verdict(i)]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", f"Intervals: estimate ± t({f.dof}) x standard error, covariance "
                  f"s^2 (J^T J)^-1 from the finite-difference Jacobian at the estimate, "
                  f"s^2 = SSR / (m - n) = {f.ssr:.6g} / {f.dof} = {f.s2:.6g} (about 1 when the "
                  f"sigmas are the measurements'). A parameter is not identifiable from these "
                  f"data when its interval leaves the bounds or it correlates above 0.95 with "
                  f"another.", "", "Correlation matrix:", "",
                  "| | " + " | ".join(f"`{n}`" for n in f.names) + " |",
                  "|" + "---|" * (len(f.names) + 1)]
        for i, n in enumerate(f.names):
            lines.append(f"| `{n}` | " + " | ".join(f"{v:.3f}" for v in f.correlation[i]) + " |")
        lines += ["", "Agreement at the measured times (NRMSE: r.m.s. error / measured range; "
                  "R^2: 1 - SS_res / SS_tot):", ""]
        base = result.baseline is not None and result.baseline.ok
        head = ["experiment", "signal", "samples", "NRMSE", "R^2"]
        head += [f"NRMSE ({cfg.report.baseline_label})", f"R^2 ({cfg.report.baseline_label})"] \
            if base else []
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in self.agreement:
            cells = [f"`{r['experiment']}`", f"`{r['output']}`", str(r["samples"]),
                     f"{r['nrmse_estimate']:.4g}", f"{r['r2_estimate']:.6f}"]
            if base:
                cells += [f"{r['nrmse_baseline']:.4g}", f"{r['r2_baseline']:.6f}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "Starts (Latin hypercube of the box):", "",
                  "| start | SSR | residual evaluations | Jacobians | scipy |",
                  "|---|---|---|---|---|"]
        for s in self.solver.runs:
            lines.append(f"| {s.index} | {fmt(s.ssr)} | {s.nfev} | {s.njev} | "
                         f"{'failed: ' + s.message if s.failed else s.message} |")
        lines.append("")
        for ex in self.problem.experiments:
            name = self.figure_name(ex.name)
            lines += [f"![experiment {ex.name}]({name})", ""]
        return lines

    page_heading = "Calibration"

    def page_section(self, page, result, cfg, trials) -> None:
        """The estimate's table and agreement, and per experiment the measured and
        simulated signals at the measured times (report.html)."""
        import plotly.graph_objects as go
        from plotly.subplots import make_subplots
        from ..units import labelled
        page.heading(self.page_heading)
        f = self.fit
        if f is None:
            page.text("Every start failed: no estimate.")
            return
        refs = list(result.references.items())
        base = result.baseline
        page.table("calibration",
                   ["parameter", *([cfg.report.baseline_label] if base else []),
                    *[cfg.report.label(k) for k, _ in refs], "estimate",
                    f"{f.confidence * 100:g} % low", f"{f.confidence * 100:g} % high",
                    "verdict"],
                   [[labelled(n, result.units), *([base.design[n]] if base else []),
                     *[t.design[n] for _, t in refs], f.estimate[i], f.low[i], f.high[i],
                     f.verdict(i)] for i, n in enumerate(f.names)],
                   caption=f"s^2 = SSR / (m - n) = {f.ssr:.6g} / {f.dof} = {f.s2:.6g}")
        if self.agreement:
            cols = list(self.agreement[0])
            page.table("agreement", cols, [[r[c] for c in cols] for r in self.agreement],
                       caption="NRMSE: r.m.s. error / measured range; R^2: 1 - SS_res / "
                               "SS_tot")
        p = self.problem
        shown = [("estimate", self.estimate)]
        if base is not None and base.ok:
            shown.append((cfg.report.baseline_label, base))
        sims = {label: p.simulated(t) for label, t in shown}
        for e, ex in enumerate(p.experiments):
            js = [j for j, m in enumerate(ex.measured) if m is not None]
            fig = make_subplots(rows=len(js), cols=1, shared_xaxes=True,
                                subplot_titles=[p.signals[j].output for j in js])
            for row, j in enumerate(js, start=1):
                t = list(map(float, ex.times))
                fig.add_trace(go.Scatter(x=t, y=list(ex.measured[j]), mode="markers",
                                         marker=dict(size=3, color="black"), name="measured",
                                         showlegend=row == 1, legendgroup="measured"),
                              row=row, col=1)
                for label, sim in sims.items():
                    fig.add_trace(go.Scatter(x=t, y=list(sim[e][j]), mode="lines", name=label,
                                             showlegend=row == 1, legendgroup=label),
                                  row=row, col=1)
                fig.update_yaxes(title_text=labelled(p.signals[j].output, result.units),
                                 row=row, col=1)
            fig.update_xaxes(title_text="time (s)", row=len(js), col=1)
            fig.update_layout(title=f"experiment {ex.name}", height=280 * len(js) + 80)
            page.figure(f"fit-{ex.name}", fig)

    def summary_lines(self, result) -> list[str]:
        f = self.fit
        if f is None:
            return ["\nno estimate: every start failed"]
        lines = [f"\nestimate ({f.confidence * 100:g} % intervals), SSR {f.ssr:.6g}, "
                 f"s^2 {f.s2:.4g}:"]
        for i, n in enumerate(f.names):
            lines.append(f"  {n} = {f.estimate[i]:.6g} [{f.low[i]:.6g}, {f.high[i]:.6g}] "
                         f"{f.verdict(i)}")
        return lines
