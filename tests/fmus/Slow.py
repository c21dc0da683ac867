"""A test FMU (pythonfmu): ``y = (x - 0.3)**2``, slow on a cold process and above a threshold
(the time limits of tests/optimizer/test_trust.py)."""
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

# Per process, the first doStep with each value of ``road`` pays ``cold`` seconds, as numba
# compiling the kernel or the FMU reading a long road file does.
SEEN = set()


class Slow(Fmi2Slave):
    description = "y = (x - 0.3)^2; slow on a cold process and above a threshold (test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x, self.cold, self.slow, self.threshold, self.y = 0.5, 0.0, 0.0, 0.8, 0.0
        self.road = 0.0
        for name in ("x", "cold", "slow", "threshold", "road"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        if self.road not in SEEN:
            SEEN.add(self.road)
            time.sleep(self.cold)
        if self.x > self.threshold:
            time.sleep(self.slow)
        self.y = (self.x - 0.3) ** 2
        return True
