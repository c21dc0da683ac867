"""``python -m optimizer``: run the paper's campaign, a user's config, resume a run, or simulate.

    python -m optimizer                       # the paper campaign (embedded default config)
    python -m optimizer run FILE.toml         # a campaign from a config file
    python -m optimizer resume RUN_DIR        # continue an interrupted run
    python -m optimizer simulate [k_sf=...]   # one design's metrics (un-optimized by default)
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
    cfg = config.paper().with_overrides(fmu=args.fmu)
    design = dict(cfg.baseline)
    for pair in args.args:
        name, sep, value = pair.partition("=")
        if not sep or name not in design:
            raise ConfigError(f"simulate: {pair!r} must be name=value with name one of "
                              f"{', '.join(design)}")
        try:
            design[name] = float(value)
        except ValueError:
            raise ConfigError(f"simulate: {name} = {value!r} is not a number") from None
    fmu_path = campaign.resolve_fmu(cfg)
    spec, _ = campaign.check(cfg, fmu_path)
    from .plant import FmuPlant
    with FmuPlant(spec) as plant:
        ev = plant.evaluate(design)
        for status, message in plant.messages:
            if status == 1:
                print(f"warning: {message}", file=sys.stderr)
    for n, v in design.items():
        print(f"{n:22s}{v:14.6g}")
    if not ev.ok:
        print(f"simulation failed ({ev.status}): {ev.reason}")
        return 1
    for n, v in ev.metrics.items():
        print(f"{n:22s}{v:14.6g}")
    print(f"{'F':22s}{cfg.objective(ev.metrics):14.6g}")
    return 0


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
