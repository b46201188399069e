"""Mock FMU for master tests: ``y = u`` with direct feedthrough; fails when u < -1; blocks
in ``do_step`` once ``u >= hang_at`` (a parameter, negative: never)."""

import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Pass(Fmi2Slave):
    """Pass-through; ``do_step`` raises for ``u < -1`` to test error reporting."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _KEEP_ALIVE.extend(
            [self] * 100
        )  # pythonfmu 0.7 workaround, see components/common/fmi_slave.py
        self._log_queue_pins = [self.log_queue] * 1000
        self.u = 0.0
        self.hang_at = -1.0
        self.register_variable(
            Real(
                "hang_at",
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.tunable,
                start=-1.0,
            )
        )
        self.register_variable(
            Real(
                "u",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                start=0.0,
            )
        )
        self.register_variable(
            Real(
                "y",
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous,
                getter=lambda: self.u,
            )
        )

    def do_step(self, current_time, step_size):
        if self.u < -1.0:
            raise ValueError(f"mock failure: u = {self.u} < -1 at t = {current_time}")
        if 0.0 <= self.hang_at <= self.u:
            end = time.monotonic() + 3600.0  # a call that never returns, in Python code
            while time.monotonic() < end:  # (a signal or an async exception reaches it)
                time.sleep(0.05)
        return True


# pythonfmu 0.7.0's binary drops one reference to this namespace per fmi2Instantiate;
# pin it (see orchestration/build.py, ENTRY_TEMPLATE).
_PIN_NAMESPACE = [globals()] * 100_000
_KEEP_ALIVE: list = []
