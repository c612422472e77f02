"""A trivial slave for the benchmark floor: one Real input ``u``, one Real output ``y``, set to ``u``
by each step (``y(t_k+1) = u(t_k)``), no physics and none of the framework's checks: what any
pythonfmu FMU costs per call."""
from __future__ import annotations

from xml.etree.ElementTree import Element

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

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's modelDescription with ``dependencies=""`` on the output: ``y`` changes only in
        ``do_step``, not when ``u`` is set. pythonfmu writes no ``dependencies``, which FMI 2.0 reads as
        "depends on every input": two passthroughs wired in a ring counted as an algebraic loop."""
        root = super().to_xml({} if model_options is None else model_options)
        for unknown in root.find("ModelStructure").iter("Unknown"):
            unknown.set("dependencies", "")
        return root
