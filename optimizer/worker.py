"""The child process that runs evaluations: one FMU plant, kept between tasks.

Evaluations never run in the study's own process, so an FMU that crashes (a segfault,
``_exit``) or hangs takes down only its worker; :mod:`optimizer.executor` scores that design,
replaces the worker and goes on. A worker dies with its parent (``PR_SET_PDEATHSIG``), ignores
Ctrl-C (the parent's to handle) and ends with ``os._exit`` after freeing its FMU instance, so
that no exit-time code of an FMU binary runs.

Messages (parent -> worker): the :class:`PlantSpec` first, then ``("evaluate", [(index,
design, condition), ...])``, ``("signals", index, design, outputs, condition, every)`` or
``("stop",)``. Worker -> parent:
``("ready", pid)`` or ``("init_error", message)``, then ``("results", [(index, Evaluation,
seconds), ...])`` once per chunk and ``("signals", index, series or None, reason)``. The count
of evaluations started is kept in a shared 8-byte file instead of a message per evaluation:
after a crash or a timeout it tells the parent which design was running.
"""
from __future__ import annotations

import mmap
import os
import signal
import struct
import sys
import time

from .plant import Evaluation, FmuPlant, PlantSpec


def _die_with(parent: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), so that a study
    killed with SIGKILL leaves no worker behind (one may be spinning in a hung FMU). The
    signal comes when the parent *thread* that started the worker ends: a pool is used by
    the thread that made it (the study's, or one Dask executor thread)."""
    if sys.platform.startswith("linux"):
        import ctypes
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before prctl
        os._exit(1)


def serve(conn, spec: PlantSpec, parent: int, progress: str) -> None:
    """The worker's main loop. ``progress``: the file whose first 8 bytes count the
    evaluations this worker has started (read by the parent after a crash or a timeout)."""
    _die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        plant = FmuPlant(spec)
    except Exception as e:  # a PlantError names the FMU and the problem
        conn.send(("init_error", " ".join(str(e).split())))
        os._exit(0)
    with open(progress, "r+b") as f:
        counter = mmap.mmap(f.fileno(), 8)
    started = 0
    conn.send(("ready", os.getpid()))
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):  # the parent is gone
                break
            if msg[0] == "evaluate":
                done = []
                for index, design, condition in msg[1]:
                    started += 1
                    struct.pack_into("q", counter, 0, started)
                    t = time.perf_counter()
                    done.append((index, plant.evaluate(design, condition),
                                 time.perf_counter() - t))
                conn.send(("results", done))  # one message per chunk
            elif msg[0] == "signals":
                _, index, design, outputs, condition, every = msg
                try:
                    conn.send(("signals", index,
                               plant.signals(design, outputs, condition, every), ""))
                except Exception as e:  # a failing design simply has no curves
                    plant._reinstantiate()
                    conn.send(("signals", index, None, f"{type(e).__name__}: {e}"))
            else:
                break
    finally:
        plant.close()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def main(argv: list[str]) -> None:
    """``[FD, PARENT_PID, PROGRESS_FILE]``: serve on the inherited socket ``FD``
    (the first message is the :class:`PlantSpec`)."""
    from multiprocessing.connection import Connection
    conn = Connection(int(argv[0]))
    try:
        spec = conn.recv()
    except (EOFError, OSError):  # the parent was gone (interrupted) before it sent the spec
        os._exit(0)
    serve(conn, spec, int(argv[1]), argv[2])


def failed(spec: PlantSpec, design, status: str, reason: str) -> Evaluation:
    """The recorded outcome of a design whose worker died or ran out of time."""
    return Evaluation(dict(zip(spec.design_names, map(float, design))), {}, status, reason)

