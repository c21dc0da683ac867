"""A test FMU (pythonfmu) that is not ours: ``m x'' + c x' + k x = 0``, ``x(0) = 1``, RK4 at
1 ms; its only outputs are ``x`` and an ``x_max`` that is no running maximum."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Oscillator(Fmi2Slave):
    description = "m x'' + c x' + k x = 0, x(0) = 1 (test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.k, self.c, self.x, self.v = 1.0, 1.0, 0.5, 1.0, 0.0
        for name, unit in (("m", "kg"), ("k", "N/m"), ("c", "N.s/m")):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        # Named like a running maximum, but it is not one: |x| at the end of the last
        # step. Nothing may read it as max(x) unless a config says so.
        self.x_max = 0.0
        self.register_variable(Real("x_max", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        n = max(1, round(h / 1e-3))
        dt = h / n
        f = lambda x, v: (v, -(self.c * v + self.k * x) / self.m)
        for _ in range(n):  # RK4
            a1 = f(self.x, self.v)
            a2 = f(self.x + dt / 2 * a1[0], self.v + dt / 2 * a1[1])
            a3 = f(self.x + dt / 2 * a2[0], self.v + dt / 2 * a2[1])
            a4 = f(self.x + dt * a3[0], self.v + dt * a3[1])
            self.x += dt / 6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
            self.v += dt / 6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
            self.x_max = abs(self.x)
        return True
