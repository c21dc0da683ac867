"""A test FMU (pythonfmu): ``y = (x - 0.3)**2``, misbehaving for ``x > threshold`` as its
fixed parameter ``mode`` says (tests/optimizer/test_faults.py lists the modes)."""
import ctypes
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Faulty(Fmi2Slave):
    description = "y = (x - 0.3)^2, misbehaving for x > threshold as mode says (test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x, self.mode, self.threshold, self.y = 0.5, 0.0, 0.8, 0.0
        for name in ("x", "mode", "threshold"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def _fault(self, where):
        mode = int(self.mode)
        if mode == 0 or self.x <= self.threshold:
            return True
        if mode == 1 and where == "step":
            ctypes.string_at(0)
        if mode == 2 and where == "step":
            os._exit(3)
        if (mode == 3 and where == "step") or (mode == 4 and where == "init"):
            # A test waits for this file, not for CPU time, to know a worker hangs.
            marker = os.environ.get("FAULTY_HANG_DIR")
            if marker:
                open(os.path.join(marker, f"hang-{os.getpid()}"), "w").close()
            while True:
                pass
        if mode == 6 and where == "step":
            time.sleep(0.05)
        return not (mode == 5 and where == "step")

    def exit_initialization_mode(self):
        self._fault("init")

    def do_step(self, t, h):
        self.y = (self.x - 0.3) ** 2
        return self._fault("step")
