"""Particle Swarm Optimization, the paper's variant (Yildiz 2019, section 3; MODEL.md).

    v <- w v + c1 r1 (pbest - x) + c2 r2 (gbest - x);   x <- x + v
    w  = w_max - (w_max - w_min) k / k_max

Generational and ask/tell: :meth:`ParticleSwarm.ask` returns a whole swarm of positions,
the caller evaluates them (in any order, on any number of workers) and hands the
objective values to :meth:`ParticleSwarm.tell`; :attr:`ParticleSwarm.best` is the best
point so far. All randomness comes from one
``numpy.random.Generator`` consumed only inside ``ask``, so the same seed gives the same
run whatever evaluates the swarm. The swarm knows nothing about FMUs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


CONSTRAINT_HANDLING = ("penalty", "feasibility")


@dataclass(frozen=True)
class PSOSettings:
    """Coefficients of the paper's PSO. ``iterations`` is k_max (updates after the initial swarm).

    The paper gives no velocity range: each velocity component is clamped to
    ``velocity_fraction`` times its variable's range. A position leaving the box is put
    back on the bound it crossed and that velocity component is zeroed.
    """
    swarm_size: int = 30
    iterations: int = 50
    w_max: float = 0.9
    w_min: float = 0.4
    c1: float = 1.3
    c2: float = 2.8
    velocity_fraction: float = 0.2
    #: How constraints rank designs: ``penalty`` (the paper's: F with its squared penalty,
    #: so a design may exceed a limit where that lowers F) or ``feasibility`` (Deb's rules:
    #: a feasible design beats an infeasible one, two feasible ones compare F, two
    #: infeasible ones their total violation sum(max(0, g))).
    constraint_handling: str = "penalty"

    def __post_init__(self):
        if self.constraint_handling not in CONSTRAINT_HANDLING:
            raise ValueError(f"pso.constraint_handling = {self.constraint_handling!r} must be "
                             f"one of {', '.join(CONSTRAINT_HANDLING)}")
        checks = [
            ("swarm_size", self.swarm_size >= 1 and int(self.swarm_size) == self.swarm_size,
             "an integer >= 1"),
            ("iterations", self.iterations >= 0 and int(self.iterations) == self.iterations,
             "an integer >= 0"),
            ("w_max", 0 <= self.w_max <= 2, "in [0, 2]"),
            ("w_min", 0 <= self.w_min <= self.w_max, "in [0, w_max]"),
            ("c1", self.c1 >= 0, ">= 0"),
            ("c2", self.c2 >= 0, ">= 0"),
            ("velocity_fraction", 0 < self.velocity_fraction <= 1, "in (0, 1]"),
        ]
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"pso.{name} = {getattr(self, name)!r} must be {allowed}")

    def inertia(self, k: int) -> float:
        """Inertia weight of update ``k`` (1..k_max): falls linearly from w_max to w_min."""
        k_max = max(self.iterations, 1)
        return self.w_max - (self.w_max - self.w_min) * k / k_max


@dataclass
class SwarmState:
    """Everything a swarm needs to continue: positions, velocities, bests, and the RNG."""
    k: int                      # updates done so far (0 = initial swarm)
    x: np.ndarray
    v: np.ndarray
    pbest_x: np.ndarray
    pbest_f: np.ndarray
    gbest_x: np.ndarray
    gbest_f: float
    rng_state: dict
    evaluated: bool = False     # whether ``x`` has been told its objective values
    #: The bests' total constraint violations (the ``feasibility`` rule only; else None).
    pbest_c: np.ndarray | None = None
    gbest_c: float = np.inf

    def to_json(self) -> dict:
        """Plain-JSON form (floats keep all digits: JSON numbers are repr'd doubles)."""
        d = {"k": self.k, "x": self.x.tolist(), "v": self.v.tolist(),
             "pbest_x": self.pbest_x.tolist(), "pbest_f": _floats(self.pbest_f),
             "gbest_x": self.gbest_x.tolist(), "gbest_f": _float(self.gbest_f),
             "rng_state": self.rng_state, "evaluated": self.evaluated}
        if self.pbest_c is not None:
            d.update(pbest_c=_floats(self.pbest_c), gbest_c=_float(self.gbest_c))
        return d

    @classmethod
    def from_json(cls, d: dict) -> "SwarmState":
        arr = lambda key: np.array(d[key], dtype=float)
        return cls(k=d["k"], x=arr("x"), v=arr("v"), pbest_x=arr("pbest_x"),
                   pbest_f=np.array([_unfloat(f) for f in d["pbest_f"]]),
                   gbest_x=arr("gbest_x"), gbest_f=_unfloat(d["gbest_f"]),
                   rng_state=d["rng_state"], evaluated=d["evaluated"],
                   pbest_c=(np.array([_unfloat(f) for f in d["pbest_c"]])
                            if "pbest_c" in d else None),
                   gbest_c=_unfloat(d.get("gbest_c", "inf")))


def _float(f: float):
    return f if np.isfinite(f) else str(f)


def _floats(a: np.ndarray) -> list:
    return [_float(float(f)) for f in a]


def _unfloat(f) -> float:
    return float(f)


@dataclass
class ParticleSwarm:
    """The paper's PSO over the box ``[lower, upper]``; ask for positions, tell their values."""
    lower: np.ndarray
    upper: np.ndarray
    settings: PSOSettings = field(default_factory=PSOSettings)
    seed: int | None = 0
    state: SwarmState | None = None

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        if self.lower.shape != self.upper.shape or self.lower.ndim != 1:
            raise ValueError("lower and upper must be 1-D arrays of the same length")
        if np.any(self.lower >= self.upper):
            j = int(np.argmax(self.lower >= self.upper))
            raise ValueError(f"bounds of variable {j}: lower {self.lower[j]:g} must be < upper "
                             f"{self.upper[j]:g}")
        self._rng = np.random.default_rng(self.seed)
        if self.state is not None:
            self._rng.bit_generator.state = self.state.rng_state

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """The best position found so far and its objective value, ``(x, f)`` (copies).

        Valid after the first :meth:`tell`; ``f`` is ``inf`` while every evaluation failed
        (``x`` is then the first particle's position)::

            swarm = ParticleSwarm(lower, upper, PSOSettings(swarm_size=10, iterations=20))
            while not swarm.done:
                x = swarm.ask()
                swarm.tell([objective(p) for p in x])
            x_best, f_best = swarm.best
        """
        s = self.state
        if s is None or (s.k == 0 and not s.evaluated):
            raise RuntimeError("no best point before the first tell()")
        return s.gbest_x.copy(), float(s.gbest_f)

    @property
    def done(self) -> bool:
        """True once the last update's swarm has been evaluated."""
        s = self.state
        return s is not None and s.evaluated and s.k >= self.settings.iterations

    def ask(self) -> np.ndarray:
        """Positions to evaluate next: the initial swarm, then one update per call."""
        s = self.state
        n, d = self.settings.swarm_size, self.lower.size
        if s is None:
            x = self._rng.uniform(self.lower, self.upper, size=(n, d))
            self.state = SwarmState(k=0, x=x, v=np.zeros((n, d)), pbest_x=x.copy(),
                                    pbest_f=np.full(n, np.inf), gbest_x=x[0].copy(),
                                    gbest_f=np.inf, rng_state=self._rng.bit_generator.state,
                                    pbest_c=(np.full(n, np.inf) if self._by_feasibility
                                             else None))
            return x.copy()
        if not s.evaluated:  # asked again before telling (e.g. after a resume): same swarm
            return s.x.copy()
        if self.done:
            raise RuntimeError("the swarm has done all its iterations")
        k = s.k + 1
        cfg = self.settings
        r1 = self._rng.random((n, d))
        r2 = self._rng.random((n, d))
        v = (cfg.inertia(k) * s.v + cfg.c1 * r1 * (s.pbest_x - s.x)
             + cfg.c2 * r2 * (s.gbest_x - s.x))
        v_max = cfg.velocity_fraction * (self.upper - self.lower)
        v = np.clip(v, -v_max, v_max)
        x = s.x + v
        outside = (x < self.lower) | (x > self.upper)
        x = np.clip(x, self.lower, self.upper)
        v[outside] = 0.0
        s.k, s.x, s.v, s.evaluated = k, x, v, False
        s.rng_state = self._rng.bit_generator.state
        return x.copy()

    @property
    def _by_feasibility(self) -> bool:
        return self.settings.constraint_handling == "feasibility"

    def tell(self, f: np.ndarray, violation: np.ndarray | None = None) -> None:
        """Objective values of the positions from the last :meth:`ask` (``inf`` for a failure);
        with the ``feasibility`` rule also each position's total constraint violation
        ``sum(max(0, g))`` (0: feasible; ``inf`` for a failure)."""
        s = self.state
        f = np.asarray(f, dtype=float)
        if s is None or s.evaluated:
            raise RuntimeError("tell() must follow ask()")
        if f.shape != (self.settings.swarm_size,):
            raise ValueError(f"expected {self.settings.swarm_size} objective values, got {f.shape}")
        f = np.where(np.isnan(f), np.inf, f)
        if self._by_feasibility:
            if violation is None:
                raise ValueError("the feasibility rule needs each position's violation")
            c = np.asarray(violation, dtype=float)
            if c.shape != f.shape:
                raise ValueError(f"expected {f.size} violations, got {c.shape}")
            c = np.where(np.isnan(c) | ~np.isfinite(f), np.inf, c)
            self._tell_by_feasibility(f, c)
            s.evaluated = True
            return
        better = f < s.pbest_f
        s.pbest_x[better] = s.x[better]
        s.pbest_f[better] = f[better]
        i = int(np.argmin(s.pbest_f))
        if s.pbest_f[i] < s.gbest_f:
            s.gbest_f = float(s.pbest_f[i])
            s.gbest_x = s.pbest_x[i].copy()
        s.evaluated = True

    def _tell_by_feasibility(self, f: np.ndarray, c: np.ndarray) -> None:
        """Deb's rules: (violation, F) compared in that order, so that feasible designs
        (violation 0) compare F, and any feasible one beats any infeasible one."""
        s = self.state
        better = (c < s.pbest_c) | ((c == s.pbest_c) & (f < s.pbest_f))
        s.pbest_x[better] = s.x[better]
        s.pbest_f[better] = f[better]
        s.pbest_c[better] = c[better]
        i = int(np.lexsort((s.pbest_f, s.pbest_c))[0])  # the least violation, then lowest F
        if (s.pbest_c[i], s.pbest_f[i]) < (s.gbest_c, s.gbest_f):
            s.gbest_f, s.gbest_c = float(s.pbest_f[i]), float(s.pbest_c[i])
            s.gbest_x = s.pbest_x[i].copy()
