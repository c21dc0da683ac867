"""The checks of ``python -m fmu_src validate``, by concern.

:mod:`.harness` loads an FMU through fmpy (one FMI harness for the checks and the tests);
:mod:`.tools` runs the FMU in other tools (fmpy's and fmutool's validators, libcosim, the
native C host, fresh host processes); :mod:`.halfcar` checks this model's numbers and
interfaces against the model core and its reference numbers; :mod:`.capabilities`
exercises every capability flag the FMU advertises. A check is a function of the
validation context returning a one-line detail; it raises :class:`Skip` or :class:`Fail`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"


@dataclass
class Result:
    """Outcome of one check."""
    check: str
    status: str
    detail: str
    seconds: float = 0.0

    def line(self) -> str:
        return f"{self.status} {self.check}: {self.detail} [{self.seconds:.1f} s]"


class Skip(Exception):
    """The check cannot run here (tool missing, not applicable); the message says why."""


class Fail(Exception):
    """The check ran and found a problem."""


def require(condition: bool, message: str):
    if not condition:
        raise Fail(message)


def run_check(name: str, fn: Callable, ctx) -> Result:
    t0 = time.perf_counter()
    try:
        detail, status = fn(ctx), PASS
    except Skip as why:
        detail, status = str(why), SKIP
    except Fail as why:
        detail, status = str(why), FAIL
    except Exception as error:  # a crashing tool is a failed check, with its message
        detail, status = f"{type(error).__name__}: {error}", FAIL
    return Result(name, status, detail, time.perf_counter() - t0)
