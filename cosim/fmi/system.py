"""The checked system of the master: components joined by named connections, start values, an input
table, what is recorded and how algebraic loops are handled, every argument checked before any FMU is
instantiated (the steps: :mod:`.fixed`, :mod:`.controlled`; what it all means: :mod:`.master`)."""
from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import Enum

from fmpy.model_description import ScalarVariable

from .dependencies import exchange_passes, find_loop
from .errors import ConfigError, FmuError
from .fmu import FmuFile
from .inputs import InputTable
from .values import declared_type, start_value

#: Largest ``loop_iterations``.
MAX_LOOP_ITERATIONS = 1000


class Algorithm(str, Enum):
    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"


@dataclass(frozen=True)
class Component:
    """An FMU instance of the system: its name and its (shared) loaded FMU file.

    Parameters
    ----------
    name : str
        The instance name, the ``instance`` of every ``instance.variable`` of the system; unique in it.
    fmu : FmuFile
        The FMU file it instantiates; components of one FMU share the file (one extraction).
    """

    name: str
    fmu: FmuFile


def split_name(path: str) -> tuple[str, str]:
    """``"instance.variable"`` as ``(instance, variable)``; ``ConfigError`` for anything else."""
    if not isinstance(path, str):
        raise ConfigError(f"{path!r:.80} is not a name of the form instance.variable")
    instance, sep, variable = path.partition(".")
    if not sep or not instance or not variable:
        raise ConfigError(f"{path!r} is not of the form instance.variable")
    return instance, variable


class System:
    """Co-simulation of ``components`` joined by ``connections`` (``"a.y" -> "b.u"``) in steps ``step`` [s].

    ``start_values`` set parameters and inputs by ``instance.variable`` (:func:`.values.start_value`);
    ``inputs`` feeds inputs from a time table, ``interpolation`` ``"linear"`` or ``"hold"`` (its Real
    columns; the others always hold); ``record`` names the variables recorded (any variable; each
    connected output read after every step anyway), a row every ``record_every`` steps;
    ``loop_iterations`` and ``loop_tolerance`` (relative to ``max(1, |value|)``) the fixed-point
    iteration of algebraic loops (Gauss-Seidel); an Integer output may feed a Real input only with
    ``integer_to_real``. Every argument is checked here, before any FMU is instantiated:
    :class:`~.errors.ConfigError` (one line) names the value, the limit and the argument."""

    components: list[Component]
    by_name: dict[str, Component]
    step: float
    record_every: int
    algorithm: Algorithm
    connections: list[tuple[tuple[str, str], tuple[str, str]]]
    start_values: dict[tuple[str, str], object]
    inputs: InputTable | None
    interpolation: str
    table_targets: list[tuple[str, str]]
    record: list[tuple[str, str]]
    loop_iterations: int
    loop_tolerance: float
    #: passes of the initial exchange that make every output consistent (:mod:`.master`)
    passes: int

    def __init__(self, components: Iterable[Component], connections: Iterable[tuple[str, str]],
                 step: float, algorithm: Algorithm | str = Algorithm.GAUSS_SEIDEL,
                 start_values: Mapping[str, object] | None = None,
                 record: Iterable[str] = (), record_every: int = 1, inputs: InputTable | None = None,
                 interpolation: str = "linear", loop_iterations: int = 0, loop_tolerance: float = 1e-10,
                 integer_to_real: bool = False) -> None:
        self.components = list(components)
        self.by_name = {c.name: c for c in self.components}
        if len(self.by_name) != len(self.components):
            raise ConfigError("component names must be unique", "fmus")
        if isinstance(step, bool) or not (isinstance(step, numbers.Real) and math.isfinite(step) and step > 0.0):
            raise ConfigError(f"communication step = {step!r} is out of range (must be a finite number > 0)", "step")
        if isinstance(record_every, bool) or not (isinstance(record_every, int) and record_every >= 1):
            raise ConfigError(f"record_every = {record_every!r} is out of range (must be an integer >= 1)",
                              "record_every")
        self.step, self.record_every = float(step), record_every
        try:
            self.algorithm = Algorithm(algorithm)
        except ValueError:
            raise ConfigError(f"algorithm = {algorithm!r} is unknown (known: gauss-seidel, jacobi)",
                              "algorithm") from None
        self.connections = [(self._variable(src, "output"), self._variable(dst, "input"))
                            for src, dst in connections]
        targets = [dst for _, dst in self.connections]
        for (si, sv), (di, dv) in self.connections:
            self._check_types(si, sv, di, dv, integer_to_real)
        self.start_values: dict[tuple[str, str], object] = {}
        for path, value in (start_values or {}).items():
            instance, variable = self._variable(path, None)
            self.start_values[instance, variable] = start_value(self.variable(instance, variable), path, value)
        self.inputs, self.interpolation = inputs, interpolation
        if interpolation not in ("linear", "hold"):
            raise ConfigError(f"interpolation = {interpolation!r} is unknown (known: linear, hold)", "interpolation")
        self.table_targets = [self._variable(c, "input") for c in (inputs.columns if inputs is not None else ())]
        if len(set(targets)) != len(targets):
            twice = next(f"{i}.{v}" for i, v in targets if targets.count((i, v)) > 1)
            raise ConfigError(f"the input {twice} is connected more than once", "connections")
        both = next((f"{i}.{v}" for i, v in self.table_targets if (i, v) in targets), None)
        if both:
            raise ConfigError(f"the input {both} is fed both by a connection and by the input table", "input")
        self.record = [self._variable(r, "any") for r in record]
        if len(set(self.record)) != len(self.record):
            twice = next(f"{i}.{v}" for i, v in self.record if self.record.count((i, v)) > 1)
            raise ConfigError(f"{twice} is recorded twice", "record")
        self.loop_iterations, self.loop_tolerance = self._check_loops(loop_iterations, loop_tolerance)

    @property
    def gauss_seidel(self) -> bool:
        return self.algorithm is Algorithm.GAUSS_SEIDEL

    def variable(self, instance: str, variable: str) -> ScalarVariable:
        """The model variable ``variable`` of the component ``instance`` (``FmuError`` if it has none)."""
        return self.by_name[instance].fmu.variable(variable)

    def type_of(self, instance: str, variable: str) -> str:
        """The FMI type (``"Real"``, ``"Integer"``, ...) of ``instance.variable``."""
        return str(self.variable(instance, variable).type)

    def _variable(self, path: str, causality: str | None) -> tuple[str, str]:
        """``(instance, variable)`` of ``path``, checked: an ``output``, an ``input``, any variable, or
        (``None``) one that can be set (a parameter or an input)."""
        instance, variable = split_name(path)
        if instance not in self.by_name:
            raise ConfigError(f"{path!r}: no component {instance!r} (known: {', '.join(self.by_name)})")
        try:
            var = self.variable(instance, variable)
        except FmuError as exc:  # a name the FMU does not have is the argument's fault
            raise ConfigError(str(exc)) from None
        if causality in ("output", "input") and var.causality != causality:
            raise ConfigError(f"{path!r} is not an {causality} (causality {var.causality!r})")
        if causality is None and var.causality not in ("parameter", "input"):
            raise ConfigError(f"{path!r} cannot be set: causality {var.causality!r} (parameters and inputs can)",
                              "start_values")
        return instance, variable

    def _check_types(self, si: str, sv: str, di: str, dv: str, integer_to_real: bool) -> None:
        """The two ends of a connection have the same type (Enumerations the same declared type); an
        Integer feeds a Real only with ``integer_to_real``."""
        src, dst = self.variable(si, sv), self.variable(di, dv)
        where = f"connection {si}.{sv} -> {di}.{dv}"
        if src.type == dst.type:
            if src.type == "Enumeration" and declared_type(src) != declared_type(dst):
                raise ConfigError(f"{where}: Enumeration types differ ({declared_type(src)} -> {declared_type(dst)})",
                                  "connections")
            return
        if (src.type, dst.type) == ("Integer", "Real"):
            if integer_to_real:
                return
            raise ConfigError(f"{where}: Integer -> Real needs an explicit conversion (integer_to_real)",
                              "integer_to_real")
        raise ConfigError(f"{where}: the types differ ({src.type} -> {dst.type})", "connections")

    def _check_loops(self, iterations: int, tolerance: float) -> tuple[int, float]:
        """Refuse an algebraic loop with Gauss-Seidel unless it is iterated; check the iteration options."""
        if isinstance(iterations, bool) or not isinstance(iterations, int) \
                or not 0 <= iterations <= MAX_LOOP_ITERATIONS:
            raise ConfigError(f"loop_iterations = {iterations!r} is out of range (must be an integer from 0 to "
                              f"{MAX_LOOP_ITERATIONS})", "loop_iterations")
        if isinstance(tolerance, bool) or not (isinstance(tolerance, (int, float)) and 0.0 < tolerance < 1.0):
            raise ConfigError(f"loop_tolerance = {tolerance!r} is out of range (must be a number in (0, 1))",
                              "loop_tolerance")
        if iterations and self.algorithm is Algorithm.JACOBI:
            raise ConfigError("loop_iterations is for gauss-seidel: with jacobi every value lags one step, "
                              "so a loop needs no iteration", "loop_iterations")
        fmus = {c.name: c.fmu for c in self.components}
        named = [(f"{si}.{sv}", f"{di}.{dv}") for (si, sv), (di, dv) in self.connections]
        loop = find_loop(fmus, named)
        # passes of the initial exchange that make every output consistent (a loop: one per FMU, then
        # the iteration)
        self.passes = len(self.components) if loop else exchange_passes(fmus, named)
        if iterations and not loop:
            raise ConfigError(f"loop_iterations = {iterations}: the system has no algebraic loop of direct "
                              "feedthrough, so there is nothing to iterate (iterating every fed-back value would "
                              "make the coupling implicit and change the results): leave it out", "loop_iterations")
        if loop and self.algorithm is Algorithm.GAUSS_SEIDEL and not iterations:
            raise ConfigError(f"algebraic loop of direct feedthrough: {' -> '.join(loop)}: give loop_iterations "
                              f"to iterate it, or use jacobi", "loop_iterations")
        if iterations:
            unable = [c.name for c in self.components if not c.fmu.model_description.coSimulation.canGetAndSetFMUstate]
            if unable:
                raise ConfigError(f"loop_iterations needs fmi2GetFMUstate/fmi2SetFMUstate, which {unable[0]} does "
                                  f"not support (canGetAndSetFMUstate)", "loop_iterations")
        return iterations, float(tolerance)
