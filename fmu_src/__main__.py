"""``python -m fmu_src``: build the FMU (``--out DIR``); ``variables`` prints its variable table."""
from __future__ import annotations

import argparse
import sys


def _variables_table() -> str:
    from .variables import VARIABLES, allowed_range
    lines = ["| name | kind | unit | start | range | description |", "|---|---|---|---|---|---|"]
    for v in VARIABLES:
        start = "" if v.start is None else f"{v.start:g}"
        rng = allowed_range(v) if v.kind == "parameter" else ""
        lines.append(f"| `{v.name}` | {v.kind} | {v.unit} | {start} | {rng} | {v.description} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu_src", description=__doc__)
    parser.add_argument("command", nargs="?", default="build", choices=["build", "variables"])
    parser.add_argument("--out", default="build", help="output folder for the FMU (default: build)")
    args = parser.parse_args(argv)
    if args.command == "variables":
        print(_variables_table())
        return 0
    from .build import build
    path = build(args.out)
    print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
