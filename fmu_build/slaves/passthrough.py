"""A trivial slave for the benchmark floor: one Real input ``u``, one Real output ``y = u``, no
physics and none of the framework's checks: what any pythonfmu FMU costs per call."""
from __future__ import annotations

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PassthroughSlave(Fmi2Slave):
    description = "Benchmark floor: y = u"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.y = self.u
        return True
