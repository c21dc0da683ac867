"""Bounded nonlinear least squares as ask/tell: scipy's trust-region reflective solver
(``least_squares(method="trf")``) from several space-filling starts, with residuals and a
finite-difference Jacobian whose columns are asked as one batch of designs.

``least_squares`` calls its residual and Jacobian functions itself. Here it runs in a
thread of its own whose functions hand each request to :meth:`LeastSquares.ask` and wait
for :meth:`LeastSquares.tell`: a residual vector is a batch of one design, a Jacobian the
batch of its ``n`` forward-difference designs (so an executor evaluates the columns
together, on every worker); the first batch is every start's first design. The two
threads never run at once, and the solver is
deterministic: told the same residuals, it asks the same designs, so replaying the told
residuals of a run folder continues the solver bit for bit.

The solver works in the unit box (``x = lower + u (upper - lower)``), which makes a spring
rate of 1e4 N/m and a damping of 1e3 N s/m equally scaled; the starts are a Latin
hypercube of the box (``scipy.stats.qmc``, seeded). Nothing here knows about FMUs.
"""
from __future__ import annotations

import math
import queue
import threading
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LeastSquaresSettings:
    """The solver's settings: ``starts`` from a Latin hypercube, each run for at most
    ``iterations`` residual evaluations (scipy's ``max_nfev``), ending at scipy's
    ``ftol``/``xtol``/``gtol``; ``fd_step``, the forward-difference step in the unit box
    (backwards where it would leave the box)."""
    starts: int = 4
    iterations: int = 40
    ftol: float = 1e-12
    xtol: float = 1e-12
    gtol: float = 1e-12
    fd_step: float = 1e-7

    def __post_init__(self):
        for name in ("starts", "iterations"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"calibrate.{name} = {v!r} must be an integer >= 1")
        for name in ("ftol", "xtol", "gtol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and 0 <= v < 1):
                raise ValueError(f"calibrate.{name} = {v!r} must be a number in [0, 1)")
        v = self.fd_step
        if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                and math.isfinite(v) and 0 < v <= 0.01):
            raise ValueError(f"calibrate.fd_step = {v!r} must be in (0, 0.01] (of the box)")


@dataclass
class Start:
    """One start's run: where it began (``u0``, unit box) and, unless it ``failed``, where
    it ended (``u``), with its sum of squared residuals, residuals and Jacobian there (in
    the unit box), and scipy's counts and message."""
    index: int
    u0: np.ndarray
    u: np.ndarray | None = None
    ssr: float = math.inf
    residuals: np.ndarray | None = None
    jacobian: np.ndarray | None = None
    nfev: int = 0
    njev: int = 0
    status: int = 0
    message: str = ""
    failed: bool = False

    def to_dict(self, lower: np.ndarray, span: np.ndarray) -> dict:
        x = None if self.u is None else [float(v) for v in lower + self.u * span]
        return {"start": [float(v) for v in lower + self.u0 * span], "estimate": x,
                "ssr": self.ssr, "residual_evaluations": self.nfev,
                "jacobians": self.njev, "status": self.status, "message": self.message,
                "failed": self.failed}


class _StartFailed(Exception):
    """A design this start needs failed (its first residuals, or a Jacobian column)."""


class LeastSquares:
    """Multi-start bounded least squares over ``[lower, upper]`` with ``m`` residuals, as
    ask/tell: :meth:`ask` gives designs (rows, in the box's units), :meth:`tell` takes
    their residual vectors (``None`` for a design whose evaluation failed)."""

    def __init__(self, lower, upper, m: int, settings: LeastSquaresSettings, seed: int):
        from scipy.stats import qmc
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.span = self.upper - self.lower
        self.m, self.settings = int(m), settings
        n = len(self.lower)
        self.starts = qmc.LatinHypercube(d=n, rng=seed).random(settings.starts)
        self.runs: list[Start] = []
        self.batches = 0
        self._request: np.ndarray | None = None
        self._thread: threading.Thread | None = None
        self._to_solver: queue.SimpleQueue = queue.SimpleQueue()
        self._to_host: queue.SimpleQueue = queue.SimpleQueue()

    # -- the host's side ---------------------------------------------------------------

    def _begin(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._solve, name="least_squares",
                                            daemon=True)
            self._thread.start()
            self._wait()

    def _wait(self) -> None:
        what, payload = self._to_host.get()
        if what == "error":
            raise payload
        self._request = payload if what == "batch" else None

    @property
    def done(self) -> bool:
        self._begin()
        return self._request is None

    @property
    def batch_size(self) -> int:
        """The largest batch: a Jacobian's ``n`` columns, or the starts."""
        return max(len(self.lower), len(self.starts))

    def ask(self) -> np.ndarray:
        """The next batch of designs (rows)."""
        self._begin()
        if self._request is None:
            raise RuntimeError("the solver has finished")
        return self.lower + self._request * self.span

    def tell(self, residuals: list[np.ndarray | None]) -> None:
        """The residual vectors of the batch :meth:`ask` gave (``None``: failed)."""
        if self._request is None or len(residuals) != len(self._request):
            raise ValueError("tell() takes one residual vector per design asked")
        self.batches += 1
        self._to_solver.put([None if r is None else np.asarray(r, float) for r in residuals])
        self._wait()

    def best(self) -> Start | None:
        """The start that ended with the least sum of squares (the first of equals)."""
        ok = [s for s in self.runs if not s.failed]
        return min(ok, key=lambda s: s.ssr) if ok else None

    # -- the solver's thread -----------------------------------------------------------

    def _solve(self) -> None:
        try:
            # Every start's first design in one batch: the first batch uses the workers, and
            # it fails as a whole only if every start does.
            first = self._evaluate(list(self.starts))
            for i, (u0, r0) in enumerate(zip(self.starts, first)):
                self.runs.append(self._run(i, u0, r0))
            self._to_host.put(("end", None))
        except BaseException as e:  # handed to the host, which raises it
            self._to_host.put(("error", e))

    def _evaluate(self, U: list[np.ndarray]) -> list[np.ndarray | None]:
        self._to_host.put(("batch", np.array(U, dtype=float)))
        return self._to_solver.get()

    def _run(self, index: int, u0: np.ndarray, r0: np.ndarray | None) -> Start:
        """One start from ``u0``, whose residuals ``r0`` are known already."""
        from scipy.optimize import least_squares
        s = self.settings
        told: dict[bytes, np.ndarray] = {}
        known = {u0.tobytes(): r0}

        def fun(u: np.ndarray) -> np.ndarray:
            key = u.tobytes()
            [r] = [known.pop(key)] if key in known else self._evaluate([u.copy()])
            if r is None or len(r) != self.m:
                r = np.full(self.m, np.nan)  # trf shrinks its trust region from here
            told[u.tobytes()] = r
            return r

        def jac(u: np.ndarray) -> np.ndarray:
            f0 = told.get(u.tobytes())
            if f0 is None or not np.all(np.isfinite(f0)):
                raise _StartFailed("a Jacobian asked where no residuals are known")
            U = []
            for j in range(len(u)):
                v = u.copy()
                v[j] = u[j] + s.fd_step if u[j] + s.fd_step <= 1.0 else u[j] - s.fd_step
                U.append(v)
            R = self._evaluate(U)
            J = np.empty((self.m, len(u)))
            for j, (v, r) in enumerate(zip(U, R)):
                if r is None or len(r) != self.m or not np.all(np.isfinite(r)):
                    raise _StartFailed(f"the finite-difference design of column {j} failed")
                J[:, j] = (r - f0) / (v[j] - u[j])
            return J

        try:
            res = least_squares(fun, u0, jac=jac, bounds=(0.0, 1.0), method="trf",
                                x_scale=1.0, ftol=s.ftol or None, xtol=s.xtol or None,
                                gtol=s.gtol or None, max_nfev=s.iterations)
        except _StartFailed as e:
            return Start(index, u0, message=str(e), failed=True)
        except ValueError as e:  # "Residuals are not finite in the initial point"
            if "not finite" not in str(e):
                raise
            return Start(index, u0, message="its first design failed", failed=True)
        r = np.asarray(res.fun, float)
        return Start(index, u0, np.asarray(res.x, float), float(np.dot(r, r)), r,
                     np.asarray(res.jac, float), int(res.nfev), int(res.njev or 0),
                     int(res.status), str(res.message))
