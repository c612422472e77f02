"""A co-simulation system as data, the arguments of :func:`.simulate.simulate_system`, and the one rule
by which a system is extended: what an SSP archive reads (:meth:`.ssp_reader.SspSystem.system`) and
what a caller adds on top of it (``ballscrew simulate``'s options) meet here.

Start values given as text (a command line) become the variable's FMI type by :func:`start_value`.
"""
from __future__ import annotations


from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from fmpy.model_description import ScalarVariable

from ..files.values import INTEGER, shown
from .fmu import FmuFile



@dataclass(frozen=True)
class System:
    """Components ``fmus`` (instance -> FMU file or path; their order is the Gauss-Seidel order),
    ``connections`` (``("a.y", "b.u")``), ``start_values`` by ``instance.variable``, and the start and
    stop time [s] (``None``: from the FMUs' ``DefaultExperiment``, :func:`.simulate.experiment`)."""

    fmus: dict[str, str | Path | FmuFile] = field(default_factory=dict)
    connections: tuple[tuple[str, str], ...] = ()
    start_values: dict[str, object] = field(default_factory=dict)
    start_time: float | None = None
    stop_time: float | None = None

    def extended(self, fmus: Mapping[str, str | Path | FmuFile] | None = None,
                 connections: Iterable[tuple[str, str]] = (), start_values: Mapping[str, object] | None = None,
                 start_time: float | None = None, stop_time: float | None = None) -> System:
        """This system with more: ``fmus`` of an instance already here replace its FMU in place, new
        ones follow; a connection to an input already connected replaces that connection, others
        follow; ``start_values`` override; a start or stop time given replaces the system's.
        ``ValueError`` (one line) for an input that two of ``connections`` feed."""
        joined = {dst: (src, dst) for src, dst in self.connections}
        given: set[str] = set()
        for src, dst in connections:
            if dst in given:
                raise ValueError(f"{src} {dst}: {dst} is connected twice")
            given.add(dst)
            joined[dst] = (src, dst)
        return replace(self, fmus={**self.fmus, **(fmus or {})}, connections=tuple(joined.values()),
                       start_values={**self.start_values, **(start_values or {})},
                       start_time=self.start_time if start_time is None else start_time,
                       stop_time=self.stop_time if stop_time is None else stop_time)

    def arguments(self, **overrides: Any) -> dict[str, Any]:
        """The keyword arguments of :func:`.simulate.simulate_system` (and ``run_system``) for this
        system, with ``overrides`` (e.g. ``step=1e-4``) added; an override of ``None`` is not given."""
        args: dict[str, Any] = {"fmus": dict(self.fmus), "connections": list(self.connections),
                                   "start_values": dict(self.start_values), "start_time": self.start_time,
                                   "stop_time": self.stop_time}
        args.update({key: value for key, value in overrides.items() if value is not None})
        return args


def start_value(variable: ScalarVariable, text: str) -> float | int | str:
    """``text`` as a start value of ``variable``'s FMI type: Real a number, Integer an integer,
    Enumeration an integer (the item's value) or else the item's name, Boolean and String the text
    (the master checks every value against its type's limits: int32, true/false/1/0, the items).
    ``ValueError`` naming the text and the type."""
    if variable.type == "Real":
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{shown(text)} is not a number ({variable.name} is Real)") from None
    if variable.type == "Integer" or variable.type == "Enumeration" and INTEGER.fullmatch(text.strip()):
        if not INTEGER.fullmatch(text.strip()):
            raise ValueError(f"{shown(text)} is not an integer ({variable.name} is Integer)")
        return int(text)
    return text
