"""``python -m optimizer``: run the paper's campaign, a user's config, resume a run, or simulate.

    python -m optimizer                       # the paper campaign (embedded default config)
    python -m optimizer run FILE.toml         # a campaign from a config file
    python -m optimizer resume RUN_DIR        # continue an interrupted run
    python -m optimizer simulate [name=...]   # one run: any FMU parameter (un-optimized design)
    python -m optimizer config > my.toml      # the paper's config, to edit into your own

Flags override the config: --seed, --swarm-size, --iterations, --workers, --out,
--executor, --scheduler, --fmu.
"""
from __future__ import annotations

import argparse
import sys

from . import campaign, config
from .config import ConfigError
from .plant import PlantError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m optimizer", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", nargs="?", default="paper",
                   choices=["paper", "run", "resume", "simulate", "config"])
    p.add_argument("args", nargs="*", help="config file (run), run folder (resume), "
                                           "name=value pairs (simulate)")
    p.add_argument("--seed", type=int)
    p.add_argument("--swarm-size", type=int)
    p.add_argument("--iterations", type=int)
    p.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    p.add_argument("--out", help="parent folder of the run folder (default: runs)")
    p.add_argument("--executor", choices=list(config.EXECUTORS))
    p.add_argument("--scheduler", help="dask.distributed scheduler address, tcp://HOST:PORT")
    p.add_argument("--fmu", help="FMU to optimize (default: the project's HalfCarSeat.fmu)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _load(cmd: str, args: argparse.Namespace) -> config.CampaignConfig:
    if cmd == "run":
        if len(args.args) != 1:
            raise ConfigError("run takes exactly one config file: python -m optimizer run FILE.toml")
        cfg = config.load(args.args[0])
    else:
        cfg = config.paper()
    return cfg.with_overrides(seed=args.seed, swarm_size=args.swarm_size,
                              iterations=args.iterations, workers=args.workers, out=args.out,
                              executor=args.executor, scheduler=args.scheduler, fmu=args.fmu)


def _summary(result: campaign.CampaignResult) -> str:
    """The baseline, references and optimum side by side, with the optimum's reduction."""
    from .report import label
    cols = [("un-optimized", result.baseline),
            *[(label(k), v) for k, v in result.references.items()], ("optimized", result.best)]
    cols = [(n, d) for n, d in cols if d is not None]
    names = list(result.design_names) + list(dict.fromkeys(
        n for _, d in cols for n in d.metrics)) + ["F"]
    width = max(len(n) for n in names) + 2
    head = "".ljust(width) + "".join(n.rjust(15) for n, _ in cols)
    lines = [head + ("   reduction" if result.baseline else "")]
    for n in names:
        vals = [d.objective if n == "F" else d.design.get(n, d.metrics.get(n)) for _, d in cols]
        line = n.ljust(width) + "".join(f"{v:15.6g}" if v is not None else " " * 15 for v in vals)
        base, best = vals[0], vals[-1]
        if result.baseline and n not in result.design_names and base and best is not None:
            line += f"{100 * (base - best) / abs(base):11.1f} %"
        lines.append(line)
    lines.append(f"\n{result.evaluations} evaluations ({result.failed_count} failed) in "
                 f"{result.wall_time:.1f} s; results in {result.run_dir}")
    return "\n".join(lines)


def _simulate(args: argparse.Namespace) -> int:
    """One run of the FMU: the baseline design, overridden by ``name=value`` for any FMU
    parameter (Real, Integer or String, e.g. ``road=2 road_class=3 V=20 road_file=r.csv``;
    ``stop_time=60`` sets the run length). Prints the parameters set and every output's
    final value, then F of the config's objective."""
    cfg = config.paper().with_overrides(fmu=args.fmu)
    fmu_path = campaign.resolve_fmu(cfg)
    spec, _ = campaign.check(cfg, fmu_path)
    from fmpy import read_model_description, simulate_fmu
    md_vars = {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}
    values: dict[str, object] = dict(cfg.baseline)
    stop_time = spec.stop_time
    for pair in args.args:
        name, sep, text = pair.partition("=")
        v = md_vars.get(name)
        if name == "stop_time" and sep:
            stop_time = _simulate_value(name, text, "Real")
            continue
        if not sep or v is None or v.causality not in ("parameter", "input"):
            raise ConfigError(f"simulate: {pair!r} must be name=value with name a parameter of "
                              f"the FMU (or stop_time)")
        values[name] = _simulate_value(name, text, v.type)
    messages: list[tuple[int, str]] = []

    def logger(*call):  # FMI 2.0: (env, instance, status, category, message); 3.0: (env, ...)
        status, message = int(call[-3]), call[-1]
        if status >= 1:
            messages.append((status, message.decode("utf-8", "replace") if message else ""))
    outputs = [n for n, v in md_vars.items() if v.causality == "output"]
    try:
        res = simulate_fmu(str(fmu_path), start_values=values, stop_time=stop_time,
                           output_interval=stop_time, output=outputs, debug_logging=True,
                           logger=logger)
    except Exception as e:  # fmpy raises FMICallException or bare Exceptions
        reason = " | ".join(m for _, m in messages if m) or str(e)
        print(f"simulation failed: {reason}")
        return 1
    finally:
        for status, message in messages:
            if status == 1:
                print(f"warning: {message}", file=sys.stderr)
    for n, v in values.items():
        print(f"{n:22s}{v:>14}" if isinstance(v, str) else f"{n:22s}{v:14.6g}")
    print(f"{'stop_time':22s}{stop_time:14.6g}")
    final = {n: float(res[n][-1]) for n in outputs}
    for n, v in final.items():
        print(f"{n:22s}{v:14.6g}")
    print(f"{'F':22s}{cfg.objective(final):14.6g}")
    return 0


def _simulate_value(name: str, text: str, kind: str):
    """``text`` as the FMU variable type ``kind`` (fmpy's type name)."""
    try:
        if kind in ("Integer", "Int32", "Int64", "Enumeration"):
            return int(text)
        if kind == "Boolean":
            return text.lower() in ("1", "true")
        if kind == "String":
            return text
        return float(text)
    except ValueError:
        raise ConfigError(f"simulate: {name} = {text!r} is not a valid {kind}") from None


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_intermixed_args(argv)
    if args.command == "config":
        print(config.paper_text(), end="")
        return 0
    try:
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "resume":
            if len(args.args) != 1:
                raise ConfigError("resume takes exactly one run folder")
            result = campaign.resume(args.args[0], progress=not args.quiet, workers=args.workers)
        else:
            result = campaign.run(_load(args.command, args), progress=not args.quiet)
    except (ConfigError, PlantError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except campaign.CampaignInterrupted as e:
        print(f"\n{e}", file=sys.stderr)
        return 130
    print(_summary(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
