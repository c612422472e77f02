"""The variable table of our slaves: one :class:`Var` per FMI variable, and its value checks.

The checks are thin uses of ``model/checks.py`` (the one place for the rule and the wording of the
error: the variable, the value and the limit).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pythonfmu import Boolean, Integer, Real

from ...model import checks


@dataclass(frozen=True)
class Var:
    """One FMI variable.

    ``saved`` tells whether the FMU state holds the variable's value: by default parameters and inputs
    are saved, stored as the slave attribute of the same name, and outputs are not: they are computed
    by a property of that name from the slave's internal state (``STATE_KEYS``), which is saved. An
    output stored as a plain attribute must be declared ``saved=True`` (the slave class checks that the
    flag and the attribute agree). ``check(value)`` of a parameter raises ``ValueError`` naming the
    variable, the value and the limit. Inputs are Real and must be finite: the slave refuses a step
    while one is not.
    """

    name: str
    type: type  # Real, Integer or Boolean
    causality: str  # "parameter", "input", "output"
    variability: str  # "fixed", "tunable", "continuous", "discrete"
    start: Any
    description: str
    unit: str | None = None
    check: Callable[[Any], Any] | None = None
    depends_on: tuple[str, ...] = ()  # inputs an output depends on directly (ModelStructure)
    saved: bool | None = None  # held by the FMU state; None: parameters and inputs yes, outputs no

    def __post_init__(self) -> None:
        if self.saved is None:
            object.__setattr__(self, "saved", self.causality != "output")


# FMI type: (Python types, conversion)
_ACCEPTED: dict[type, tuple[type | tuple[type, ...], Callable[[Any], Any]]] = {
    Real: ((int, float), float), Integer: (int, int), Boolean: (bool, bool)}


def convert(var: Var, value: Any) -> Any:
    """The value as the variable's Python type; ``ValueError`` for a value of the wrong kind (a ``bool``
    is not a number here)."""
    types, to_python = _ACCEPTED[var.type]
    if isinstance(value, types) and (var.type is Boolean or not isinstance(value, bool)):
        return to_python(value)
    raise ValueError(f"{var.name} = {value!r} is not a {var.type.__name__}")


def finite(name: str) -> Callable[[float], float]:
    """A check that the value is a finite number."""
    return lambda value: checks.finite(name, value)


def nonnegative(name: str) -> Callable[[float], float]:
    """A check that the value is a finite number >= 0."""
    return lambda value: checks.nonnegative(name, value)


def positive(name: str) -> Callable[[float], float]:
    """A check that the value is a finite number > 0."""
    return lambda value: checks.positive(name, value)


def one_of(name: str, allowed: Mapping[int, str]) -> Callable[[int], int]:
    """A check that an Integer parameter is one of ``allowed`` (code: meaning)."""
    return lambda value: checks.one_of(name, value, allowed)
