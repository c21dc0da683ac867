"""``python -m fmu_src``: build the FMUs (``--out DIR``); ``variables`` prints the variable table.

``build`` (the default) writes ``HalfCarSeat.fmu`` (FMI 2.0 CS, pythonfmu) and
``HalfCarSeat_fmi3.fmu`` (FMI 3.0 ME + CS, pythonfmu3); ``validate PATH.fmu`` checks an
FMU across tools (see :mod:`fmu_src.validate`).
"""
from __future__ import annotations

import argparse
import os
import sys


def _variables_table() -> str:
    from .variables import VARIABLES, allowed_range
    lines = ["| name | kind | unit | start | range | description |", "|---|---|---|---|---|---|"]
    for v in VARIABLES:
        start = "" if v.start is None or v.string else f"{v.start:g}"
        rng = (allowed_range(v) if v.kind == "parameter" and v.enumeration is None and not v.string
               else "")
        if v.enumeration is not None:
            rng = ", ".join(f"{i.value} = {i.name}" for i in v.enumeration.items)
        text = v.description.replace("|", "\\|")  # a literal pipe inside a Markdown cell
        unit = (f"enumeration {v.enumeration.name}" if v.enumeration is not None
                else "(String)" if v.string else v.unit)
        lines.append(f"| `{v.name}` | {v.kind} | {unit} | {start} | {rng} | {text} |")
    return "\n".join(lines)


def _print(text: str) -> int:
    """Print ``text``; a reader that stops early (``| head``) ends the output quietly."""
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        # Python would report the failed flush of stdout again at exit: point it elsewhere.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["validate"]:
        from .validate import exit_now, main as validate_main
        exit_now(validate_main(argv[1:]))
    parser = argparse.ArgumentParser(prog="python -m fmu_src", description=__doc__)
    parser.add_argument("command", nargs="?", default="build", choices=["build", "variables", "validate"])
    parser.add_argument("--out", default="build", help="output folder for the FMU (default: build)")
    args = parser.parse_args(argv)
    if args.command == "variables":
        return _print(_variables_table())
    from .build import build, build_fmi3
    path = build(args.out)
    print(f"built {path}")
    path3 = build_fmi3(args.out)
    print(f"built {path3}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
