"""``python -m optimizer``: run the paper's campaign or any study (shipped or a config of
your own: PSO, Pareto, sensitivity, sweep, over scenarios), resume a run, or simulate.

    python -m optimizer                       # the paper campaign (embedded default config)
    python -m optimizer studies               # the shipped studies (robust, pareto, ...)
    python -m optimizer run NAME              # a shipped study by name
    python -m optimizer run FILE.toml         # a study from a config file
    python -m optimizer resume RUN_DIR        # continue an interrupted run
    python -m optimizer report RUN_DIR        # report.md, the PNGs, report.html again
    python -m optimizer simulate [FILE.toml|NAME] [name=value ...] [scenario=S]   # one design
    python -m optimizer simulate [FILE.toml|NAME] --ssv best.ssv   # an SSP parameter set
    python -m optimizer config [NAME] > my.toml   # a shipped config, to edit into your own

Flags override the config: --seed, --swarm-size, --iterations, --workers, --out,
--executor, --scheduler, --tls-ca-file, --tls-cert, --tls-key, --time-limit, --fmu. --swarm-size and --iterations scale the
budget of any study kind: PSO particles and iterations, Pareto population and
generations, Sobol base samples N, sweep points. A resume takes only --workers, --executor,
--scheduler, --tls-*, --fmu (the run's FMU: a resume runs no FMU the run folder names
unless given --trust-fmu) and --trust-fmu; simulate only --fmu, --time-limit and --ssv; config,
studies and report none. --quiet is accepted everywhere.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from typing import ClassVar

try:  # numpy, fmpy, ... load here: a Ctrl-C meanwhile ends with one line, not a traceback
    from . import campaign, config, default_fmu, kinds
    from .errors import (CampaignFailed, CampaignInterrupted, ConfigError, ExecutorLost,
                         PlantError, RunFolderError, RunFolderFull)
    from .plant import NUMERIC_TYPES
    from .report import mixed_units, reduction
    from .units import labelled
except KeyboardInterrupt:
    print("\ninterrupted during start-up", file=sys.stderr)
    sys.exit(130)


def _absolute(path: str) -> str:
    """A path flag as an absolute path: the run records it, and a resume may run elsewhere."""
    import os
    return os.path.abspath(path) if path else path


def _workers_flag(p) -> None:
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")


def _cluster_flags(p) -> None:
    """Where evaluations run, besides the workers: a study's and a resume's."""
    p.add_argument("--executor", choices=list(config.EXECUTORS))
    p.add_argument("--scheduler", help="dask.distributed scheduler address, tcp://HOST:PORT "
                                       "or tls://HOST:PORT")
    p.add_argument("--tls-ca-file", type=_absolute,
                   help="TLS with Dask: the CA certificate (PEM) that signed the cluster's")
    p.add_argument("--tls-cert", type=_absolute, help="TLS with Dask: this client's certificate")
    p.add_argument("--tls-key", type=_absolute,
                   help="TLS with Dask: this client's private key (if not in --tls-cert)")


def _fmu_flag(p) -> None:
    p.add_argument("--fmu", help="FMU to optimize (default: the project's HalfCarSeat.fmu, "
                                 "built once into ~/.cache/halfcar-fmu/fmu-<hash>/)")


def _time_limit_flag(p) -> None:
    p.add_argument("--time-limit", type=float,
                   help="seconds per evaluation (default: derived from the first evaluations)")


class _Flags:
    """What a command's :meth:`~Command.add_arguments` declares: each flag's names and
    argparse settings, in order."""

    def __init__(self):
        self.flags: list[tuple[tuple[str, ...], dict]] = []

    def add_argument(self, *names: str, **settings) -> None:
        self.flags.append((names, settings))

    @property
    def dests(self) -> list[str]:
        return [names[0].lstrip("-").replace("-", "_") for names, _ in self.flags]


class Command:
    """One subcommand, as optuna's CLI has them: :meth:`add_arguments` declares the flags it
    takes besides ``--quiet`` (any other is refused in one line, not ignored), and
    :meth:`take_action` runs it and returns the exit code."""
    name: ClassVar[str]
    #: A Ctrl-C before it has a run folder is "interrupted during start-up".
    starts_up: ClassVar[bool] = False
    #: For a flag only this command takes: what the others do instead (in their refusal).
    elsewhere: ClassVar[dict[str, str]] = {}

    def add_arguments(self, parser) -> None:
        """The command's flags (``parser.add_argument``)."""

    def take_action(self, args: argparse.Namespace) -> int:
        raise NotImplementedError

    def flags(self) -> list[str]:
        """The flags' destinations (``swarm_size``), in order."""
        declared = _Flags()
        self.add_arguments(declared)
        return declared.dests

    def refuse(self, flag: str) -> str:
        """The one line refusing ``flag`` (``swarm_size``), which the command does not take."""
        option = "--" + flag.replace("_", "-")
        takers = [c for c in COMMANDS.values() if flag in c().flags()]
        if len(takers) == 1:
            hint = takers[0].elsewhere.get(flag)
            return (f"{option} does not apply to {self.name} (only to {takers[0].name}"
                    f"{'; ' + hint if hint else ''})")
        return self.refuse_shared(option)

    def refuse_shared(self, option: str) -> str:
        """The one line refusing ``option``, a flag other commands take."""
        takes = ", ".join("--" + f.replace("_", "-") for f in self.flags()) or "no flags"
        return f"{option} does not apply to {self.name} (it takes {takes})"


class Paper(Command):
    """The paper's study (the embedded default config)."""
    name = "paper"
    starts_up = True

    def add_arguments(self, p) -> None:
        p.add_argument("--seed", type=int)
        p.add_argument("--swarm-size", type=int)
        p.add_argument("--iterations", type=int)
        _workers_flag(p)
        p.add_argument("--out", help="parent folder of the run folder (default: runs)")
        _cluster_flags(p)
        _time_limit_flag(p)
        _fmu_flag(p)

    def config(self, args: argparse.Namespace) -> config.CampaignConfig:
        return config.paper()

    def take_action(self, args: argparse.Namespace) -> int:
        cfg = self.config(args).with_overrides(**{f: getattr(args, f) for f in self.flags()})
        result = campaign.run(cfg, progress=not args.quiet)
        return _print(_summary(result, config.from_dict(result.config)))


class Run(Paper):
    """A study from a config file, or a shipped study by name."""
    name = "run"

    def config(self, args: argparse.Namespace) -> config.CampaignConfig:
        if len(args.args) != 1:
            raise ConfigError("run takes exactly one config file or shipped study: "
                              "python -m optimizer run FILE.toml | NAME")
        return _config(args.args[0])


class Resume(Command):
    """Continue an interrupted run from its run folder."""
    name = "resume"
    starts_up = True

    def add_arguments(self, p) -> None:
        _workers_flag(p)
        _cluster_flags(p)
        _fmu_flag(p)
        p.add_argument("--trust-fmu", action="store_true",
                       help="resume: load the FMU the run folder names (its code runs)")

    def refuse_shared(self, option: str) -> str:
        return (f"resume: {option} cannot apply (a run continues as it started); a resume "
                f"takes --workers, --executor, --scheduler, --tls-*, --fmu, --trust-fmu, "
                f"--quiet")

    def take_action(self, args: argparse.Namespace) -> int:
        if len(args.args) != 1:
            raise ConfigError("resume takes exactly one run folder")
        result = campaign.resume(args.args[0], progress=not args.quiet,
                                 **{f: getattr(args, f) for f in self.flags()})
        return _print(_summary(result, config.from_dict(result.config)))


class Simulate(Command):
    """One design of any FMU (see :meth:`take_action`)."""
    name = "simulate"
    elsewhere = {"ssv": 'a study reads a design as [baseline] ssv = "FILE.ssv"'}

    def add_arguments(self, p) -> None:
        _fmu_flag(p)
        _time_limit_flag(p)
        p.add_argument("--ssv", help="simulate: the values of an SSP parameter set (.ssv: a "
                                     "run folder's best.ssv, or one from another tool), in its "
                                     "units")

    def take_action(self, args: argparse.Namespace) -> int:
        """One design of any FMU. ``name=value`` sets a design variable or any parameter of the
        FMU (Real, Integer, Enumeration or String: ``road=2 road_class=3 road_file=r.csv``);
        ``stop_time=60`` sets the run length. Prints the values set, the config's measures, every
        output's value at the end of the run, and F. A config with scenarios: every scenario,
        its measures side by side and F combined over them (``scenario=NAME``: that one alone,
        with every output); ``name=value`` then applies in every scenario."""
        # The config (a file or a shipped study) may stand anywhere among the assignments.
        named = [a for a in args.args if a.endswith(".toml") or "=" not in a]
        if len(named) > 1:
            raise ConfigError(f"simulate takes at most one config file or shipped study, got "
                              f"{named[0]!r} and {named[1]!r}")
        pairs = [a for a in args.args if a not in named]
        cfg = _config(named[0]) if named else config.paper()
        cfg = cfg.with_overrides(fmu=args.fmu, time_limit=args.time_limit)
        if not named and args.fmu:
            cfg = _own_fmu(cfg)
        chosen = [p for p in pairs if p.startswith("scenario=")]
        pairs = [p for p in pairs if not p.startswith("scenario=")]
        if chosen:
            name = chosen[-1].partition("=")[2]
            by_name = {sc.name: sc for sc in cfg.scenarios}
            if name not in by_name:
                raise ConfigError(f"simulate: scenario = {name!r} must be one of "
                                  f"{', '.join(by_name) or '(the config has no scenarios)'}")
            sc = by_name[name]
            if kinds.get(cfg.study.kind).own_objective:  # one scenario's outputs: no records
                cfg = dataclasses.replace(cfg, study=config.StudyConfig())
            cfg = dataclasses.replace(cfg, scenarios=(), fmu=dataclasses.replace(
                cfg.fmu, parameters={**cfg.fmu.parameters, **sc.parameters},
                stop_time=cfg.fmu.stop_time if sc.stop_time is None else sc.stop_time))
        fmu_path = default_fmu.resolve_fmu(cfg)
        from .objective import Measure
        from .plant import ModelInfo
        info = ModelInfo.read(fmu_path)
        design = {n: cfg.baseline.get(n, _start(info, n))
                  for n in cfg.design_names}
        fixed = dict(cfg.fmu.parameters)
        stop_time = cfg.fmu.stop_time
        if args.ssv:  # before the name=value pairs, which override it
            from .ssp import Model, read_parameters
            for p in read_parameters(args.ssv, Model.read(fmu_path)):
                if p.name in design:
                    design[p.name] = float(p.value)
                else:
                    try:  # settable, as a fixed value of the config would have to be
                        info.check_fixed(p.name, p.value,
                                         f'{args.ssv}: <Parameter name="{p.name}">')
                    except PlantError as e:
                        raise ConfigError(str(e)) from None
                    fixed[p.name] = p.value
        for pair in pairs:
            name, sep, text = pair.partition("=")
            if not sep or not name:
                raise ConfigError(f"simulate: {pair!r} must be name=value")
            if name == "stop_time":
                stop_time = _typed(name, text, "Real")
                if not (math.isfinite(stop_time) and stop_time > 0):
                    raise ConfigError(f"simulate: stop_time = {text} must be finite and > 0")
            elif name in design:
                design[name] = _typed(name, text, "Real")
            else:  # any other parameter of the FMU, in its own type (checked with the config)
                v = info.variables.get(name)
                fixed[name] = (_enumerated(name, text, v) if v is not None and v.type == "Enumeration"
                               else _typed(name, text, v.type if v is not None else "Real"))
        missing = [n for n, v in design.items() if v is None]
        if missing:
            raise ConfigError(f"simulate: give {missing[0]}=VALUE (no baseline or start value)")
        for n, v in design.items():  # up front, as fixed parameters are: not a failing FMU call
            try:
                info.check_value(n, v, f"simulate: {n}")
            except PlantError as e:
                raise ConfigError(str(e)) from None
        if cfg.scenarios:
            given = {k: v for k, v in fixed.items() if cfg.fmu.parameters.get(k, None) != v}
            cfg = dataclasses.replace(cfg, scenarios=tuple(
                dataclasses.replace(sc, parameters={**sc.parameters, **given}) for sc in cfg.scenarios),
                fmu=dataclasses.replace(cfg.fmu, parameters=fixed, stop_time=stop_time))
            scored = campaign.simulate(cfg, design, fmu_path=fmu_path)
            _refused(scored)
            return _print_scenarios(cfg, design, scored)
        # every Real output's value at the end, read after the run (the FMU holds it then)
        finals = tuple(Measure(n, "final", running_output=n) for n, v in info.variables.items()
                       if v.causality == "output" and v.type in NUMERIC_TYPES
                       and not getattr(v, "dimensions", None))
        cfg = dataclasses.replace(cfg, fmu=dataclasses.replace(cfg.fmu, parameters=fixed,
                                                               stop_time=stop_time))
        ev = campaign.simulate(cfg, design, finals, fmu_path)
        _refused(ev)
        for message in ev.warnings[0]:
            print(f"warning: {message}", file=sys.stderr)
        from .units import units
        unit = {**units(list(design) + list(fixed), tuple(cfg.measures) + finals, info.variables),
                "stop_time": "s"}
        for m in finals:  # an output's final value is printed under the output's own name
            unit.setdefault(m.output, unit.get(m.name, ""))
        line = lambda n, v: (f"{n:22s}{v:>14}" if isinstance(v, str)
                             else f"{n:22s}{v:14.6g}  {unit.get(n, '')}".rstrip())
        for n, v in {**design, **fixed, "stop_time": stop_time}.items():
            if isinstance(v, bool):
                v = "true" if v else "false"
            print(line(n, v))
        # A non-finite extra final is a value to show (an FMU may give NaN); only the config's
        # own measures failing fails the simulation.
        bad = [m.name for m in cfg.measures if not math.isfinite(ev.metrics.get(m.name, math.nan))]
        if not ev.ok and (ev.status != "nonfinite" or bad):
            reason = f"non-finite {', '.join(bad)}" if ev.status == "nonfinite" else ev.reason
            print(f"simulation failed ({ev.status}): {' '.join(reason.split())}")
            return 1
        final_names = {m.name for m in finals}
        for n, v in ev.metrics.items():
            if n not in final_names:
                print(line(n, v))
        for m in finals:
            if m.output not in ev.metrics:  # not printed above as a measure of the same name
                print(line(m.output, ev.metrics[m.name]))
        if cfg.objective.terms:
            print(line("F", cfg.objective(ev.metrics)))
        return 0




class Config(Command):
    """A shipped config's TOML, to edit into your own."""
    name = "config"

    def take_action(self, args: argparse.Namespace) -> int:
        if len(args.args) > 1:
            raise ConfigError("config takes at most one shipped study name")
        return _print(config.shipped_text(args.args[0]) if args.args else config.paper_text(),
                      end="")


class Studies(Command):
    """The shipped studies, each with the first sentence of its comment."""
    name = "studies"

    def take_action(self, args: argparse.Namespace) -> int:
        import textwrap
        lines = ["Shipped studies (python -m optimizer run NAME; python -m optimizer config NAME "
                 "prints one):", ""]
        for name, text in config.shipped().items():
            kind = config.named(name).study.kind
            lines.append(f"  {name} ({kind})")
            lines += textwrap.wrap(text, 88, initial_indent="      ", subsequent_indent="      ")
        return _print("\n".join(lines))


class Report(Command):
    """report.md, the PNGs and report.html of a finished run folder, again (no FMU runs)."""
    name = "report"

    def take_action(self, args: argparse.Namespace) -> int:
        if len(args.args) != 1:
            raise ConfigError("report takes exactly one run folder")
        from .rebuild import report
        result = report(args.args[0])
        return _print(f"report.md, report.html and the figures written in {result.run_dir}")


#: Every command by name; the first runs when none is given.
COMMANDS: dict[str, type[Command]] = {c.name: c for c in (
    Paper, Run, Resume, Simulate, Config, Studies, Report)}


def _parser() -> argparse.ArgumentParser:
    """One parser with every command's flags: a flag may stand anywhere among the arguments;
    :func:`main` refuses those the command does not take."""
    p = argparse.ArgumentParser(prog="python -m optimizer", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", nargs="?", default=next(iter(COMMANDS)), choices=list(COMMANDS))
    p.add_argument("args", nargs="*", help="config file or shipped study (run), run folder "
                                           "(resume), [config file] name=value pairs (simulate)")
    seen: set[str] = set()
    for command in COMMANDS.values():
        declared = _Flags()
        command().add_arguments(declared)
        for names, settings in declared.flags:
            if names[0] not in seen:
                seen.add(names[0])
                p.add_argument(*names, **settings)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _config(name: str) -> config.CampaignConfig:
    """A config file, or a shipped study by name."""
    from pathlib import Path
    if name.endswith(".toml") or Path(name).exists():
        return config.load(name)
    return config.named(name)


def _summary(result: campaign.CampaignResult, cfg: config.CampaignConfig) -> str:
    """The baseline, references and the study's design of note (the optimum, the knee) side
    by side, with the reduction; for a study with scenarios, the values its objective reads."""
    report, problem = cfg.report, cfg.problem()
    cols = result.compared(report)
    if problem.scenarios:  # the combined values; each scenario's are in report.md
        values = [problem.combined(d.metrics) for _, d in cols]
        shown = list(problem.combined_labels)
    else:
        values = [d.metrics for _, d in cols]
        shown = list(dict.fromkeys(n for m in values for n in m))
    names = list(result.design_names) + shown + ["F"]
    shown_as = {n: labelled(n, result.units) for n in names}
    width = max(len(n) for n in shown_as.values()) + 2
    # each column as wide as its label and two spaces: a long label never runs into the next
    widths = [max(15, len(label) + 2) for label, _ in cols]
    head = "".ljust(width) + "".join(label.rjust(w) for (label, _), w in zip(cols, widths))
    # a study without a design of note (sensitivity, sweep) and no baseline: no table
    reductions = bool(result.baseline and len(cols) > 1)
    lines = [head + ("   reduction" if reductions else "")] * bool(cols)
    # F of terms in different units (m/s², a DLC, metres): each term's reduction has its
    # line, a reduction of their sum means nothing
    mixed = mixed_units(problem, result.units)
    for n in names if cols else ():
        vals = [d.objective if n == "F" else d.design.get(n, m.get(n))
                for (_, d), m in zip(cols, values)]
        line = shown_as[n].ljust(width) + "".join(f"{v:{w}.6g}" if v is not None else " " * w
                                                  for v, w in zip(vals, widths))
        base, best = vals[0], vals[-1]
        if (reductions and n not in result.design_names and not (n == "F" and mixed)
                and base is not None and best is not None):
            r = reduction(best, base)
            line += f"{r:11.1f} %" if r is not None else "          -"
        lines.append(line)
    if reductions and mixed and cols:
        lines.append("(no reduction for F: it adds terms of different units)")
    lines += _feasibility(result, cols, problem)
    lines += result.study.summary_lines(result)
    sims = (f" x {len(problem.scenarios)} scenarios = {result.simulations} simulations"
            if problem.scenarios else "")
    lines.append(f"\n{result.evaluations} evaluations{sims} ({result.failed_count} failed) in "
                 f"{result.wall_time:.1f} s; results in {result.run_dir}")
    for label, d in cols:  # a failed final simulation is a failure too, not an F of inf
        if d.status != "ok":
            lines.append(f"{label} failed when simulated again ({d.status}): "
                         f"{' '.join(d.reason.split())}")
    return "\n".join(lines)


def _feasibility(result: campaign.CampaignResult, cols, problem) -> list[str]:
    """Whether each compared design meets every constraint, and what it violates by how much;
    for a study with no design that does, that it has none."""
    constraints = problem.objective.constraints
    if not constraints:
        return []
    sc = bool(problem.scenarios)
    lines = ["", "constraints: " + ", ".join(c.text(sc) for c in constraints)]
    width = max([len(label) for label, _ in cols] + [0]) + 2
    for label, d in cols:
        lines.append(f"  {label.ljust(width)}{_violated(d.violations)}")
    return lines + result.study.feasibility_lines(result)


def _violated(violations: list[dict] | None) -> str:
    """``feasible``, or ``INFEASIBLE: DLC_r[max] = 0.3505 > 0.35 (by 0.0005); ...``."""
    if not violations:
        return "feasible (every constraint holds)"
    broken = "; ".join(f"{v['measure']} = {v['value']:.6g} "
                       f"{'>' if v['relation'] == '<=' else '<'} {v['limit']:g} "
                       f"(by {v['by']:.3g})" for v in violations)
    return f"INFEASIBLE: {broken}"


def _own_fmu(cfg: config.CampaignConfig) -> config.CampaignConfig:
    """``cfg`` (the paper's) for ``--fmu`` without a config: unchanged for an FMU with the
    paper's design variables and measures; for another FMU, nothing of the paper's: no
    design variables, no objective, the FMU's DefaultExperiment stop time (else [fmu]'s
    default), so that simulate runs the FMU's own defaults."""
    from .objective import Objective
    from .plant import ModelInfo
    info = ModelInfo.read(default_fmu.resolve_fmu(cfg))
    wanted = set(cfg.design_names) | {m.output for m in cfg.measures}
    if wanted <= set(info.variables):
        return cfg
    from fmpy import read_model_description
    de = read_model_description(str(default_fmu.resolve_fmu(cfg))).defaultExperiment
    stop = float(de.stopTime) if de is not None and de.stopTime is not None else \
        config.FmuConfig().stop_time
    return dataclasses.replace(
        cfg, name="simulate", design=(), objective=Objective((), ()), baseline={},
        references={}, report=config.ReportConfig(), scenarios=(),
        fmu=dataclasses.replace(cfg.fmu, parameters={}, stop_time=stop))


def _start(info, name: str) -> float | None:
    v = info.variables.get(name)
    return float(v.start) if v is not None and v.start is not None else None




def _refused(trial) -> None:
    """Raise :class:`ConfigError` if the FMU refused a value it was given (the plant names
    the FMI call): the FMU knows rules its modelDescription cannot state (a mass must be
    > 0, not >= 0)."""
    r = trial.refusal
    if r is not None:
        where = f" (scenario {r.scenario})" if r.scenario else ""
        raise ConfigError(f"simulate: the FMU refuses a value{where}: "
                          f"{' '.join(r.message.split()) or trial.reason}")


def _print_scenarios(cfg: config.CampaignConfig, design: dict, scored) -> int:
    """One design in every scenario of ``cfg``: a row per scenario, F over all of them."""
    from .objective import scenario_key
    problem = cfg.problem()
    for n, v in design.items():
        print(f"{n:22s}{v:14.6g}")
    names = list(dict.fromkeys(k[1] for k in problem.metric_keys))  # each measure once
    width = max(len(n) for n in names) + 2
    print("\n" + "scenario".ljust(14) + "".join(n.rjust(width) for n in names))
    for sc in cfg.scenarios:
        cells = []
        for n in names:
            v = scored.metrics.get(scenario_key(sc.name, n))
            cells.append(("-" if v is None else f"{v:.6g}").rjust(width))
        print(sc.name.ljust(14) + "".join(cells))
    print()
    for label, v in problem.combined(scored.metrics).items():
        print(f"{label:30s}{v:14.6g}")
    print(f"{'F':30s}{scored.objective:14.6g}")
    if not scored.ok:
        print(f"simulation failed ({scored.status}): {' '.join(scored.reason.split())}")
        return 1
    return 0


def _enumerated(name: str, text: str, variable) -> int:
    """An Enumeration value given by its item's name or its number (``road=iso8608`` or
    ``road=2``)."""
    items = {i.name: int(i.value) for i in getattr(variable.declaredType, "items", None) or ()}
    if text in items:
        return items[text]
    try:
        return int(text)
    except ValueError:
        allowed = ", ".join(f"{k} ({n})" for k, n in items.items()) or "integers"
        raise ConfigError(f"simulate: {name} = {text!r} must be one of {allowed}") from None


def _typed(name: str, text: str, kind: str):
    """``text`` as a value of the FMU type ``kind`` (fmpy's type name)."""
    try:
        if kind in ("Integer", "Enumeration") or kind.startswith(("Int", "UInt")):
            return int(text)
        if kind == "Boolean":
            return {"true": True, "false": False, "1": True, "0": False}[text.lower()]
        if kind in ("String", "Binary"):  # Binary: hexadecimal digits, checked with the config
            return text
        return float(text)
    except (ValueError, KeyError):
        raise ConfigError(f"simulate: {name} = {text!r} is not a valid {kind}") from None


def _one_line_warnings() -> None:
    """A campaign's warnings (:class:`campaign.CampaignWarning`) as ``warning: ...`` lines."""
    import warnings
    warnings.simplefilter("always", campaign.CampaignWarning)  # every run says its own
    shown = warnings.showwarning
    if getattr(shown, "one_line", False):
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, campaign.CampaignWarning):
            print(f"warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)
    show.one_line = True
    warnings.showwarning = show




def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_intermixed_args(argv)
    command = COMMANDS[args.command]()
    _one_line_warnings()
    try:
        takes = set(command.flags())
        for flag in (f for c in COMMANDS.values() for f in c().flags()):
            if flag not in takes and getattr(args, flag) not in (None, False):
                raise ConfigError(command.refuse(flag))
        return command.take_action(args)
    except (ConfigError, PlantError, RunFolderError, CampaignFailed) as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    except ExecutorLost as e:
        print(f"error: {e}; the committed batches stay resumable", file=sys.stderr)
        return e.exit_code
    except CampaignInterrupted as e:
        print(f"\n{e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:  # a study's start-up (no run folder yet), or a simulate
        print(f"\ninterrupted{' during start-up' if command.starts_up else ''}", file=sys.stderr)
        return 130
    except RunFolderFull as e:
        print(f"error: {e.strerror}", file=sys.stderr)
        return e.exit_code
    except OSError as e:  # a full disk, a folder that cannot be written
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or e}; results already committed stay resumable",
              file=sys.stderr)
        return 1


def _print(text: str, end: str = "\n") -> int:
    """Print ``text``; a reader that stops early (``| head``) ends the output quietly."""
    import os
    try:
        print(text, end=end)
        sys.stdout.flush()
    except BrokenPipeError:
        # Python would report the failed flush of stdout again at exit: point it elsewhere.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


if __name__ == "__main__":
    sys.exit(main())
