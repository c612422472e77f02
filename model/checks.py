"""Value checks shared by every layer (parameters, FMU variables, serialized states, the master, the
SSP writer and the command line): one place for the rule and for the wording of its error.

Each check returns the value (as a float where it is a number) or raises ``ValueError`` with one line
naming the variable, the value and the limit, e.g. ``theta0 = -1.0 is out of range (must be > 0)``.
Standard library only (bundled into the FMUs).
"""
from __future__ import annotations

import math
from collections.abc import Mapping


def number(name: str, value: object) -> float:
    """A real number (``int`` or ``float``, not ``bool``), returned as ``float``; may be non-finite."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} = {value!r} is not a number")
    try:
        return float(value)
    except OverflowError:  # an int beyond the float range
        raise ValueError(f"{name} = {value!r} is out of range (must be a finite number)") from None


def finite(name: str, value: object) -> float:
    """A finite real number."""
    x = number(name, value)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r} is not finite (must be a finite number)")
    return x


def nonnegative(name: str, value: object) -> float:
    """A finite real number ``>= 0``."""
    return _bounded(name, value, strict=False)


def positive(name: str, value: object) -> float:
    """A finite real number ``> 0``."""
    return _bounded(name, value, strict=True)


def _bounded(name: str, value: object, strict: bool) -> float:
    limit = "> 0" if strict else ">= 0"
    x = number(name, value)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r} is not finite (must be a finite number {limit})")
    if x < 0.0 or (strict and x == 0.0):
        raise ValueError(f"{name} = {value!r} is out of range (must be {limit})")
    return x


def at_most(name: str, value: object, limit: float, unit: str = "") -> float:
    """A finite real number ``<= limit`` (a bound of the model's validity, named in the error; ``+inf``,
    a derived quantity that overflowed, is out of range too)."""
    return _limited(name, value, limit, unit, lower=False)


def at_least(name: str, value: object, limit: float, unit: str = "") -> float:
    """A finite real number ``>= limit`` (a bound of the model's validity, named in the error)."""
    return _limited(name, value, limit, unit, lower=True)


def _limited(name: str, value: object, limit: float, unit: str, lower: bool) -> float:
    x = number(name, value)
    if x < limit if lower else x > limit:
        relation = ">=" if lower else "<="
        suffix = f" {unit}" if unit else ""
        raise ValueError(f"{name} = {value!r} is out of range (must be {relation} {limit:g}{suffix})")
    if not math.isfinite(x):  # NaN, or the infinity on the side of the limit
        raise ValueError(f"{name} = {value!r} is not finite (must be a finite number)")
    return x


def one_of(name: str, value: object, allowed: Mapping[int, str]) -> int:
    """An integer code among ``allowed`` (code: meaning)."""
    if isinstance(value, bool) or not isinstance(value, int) or value not in allowed:
        choices = ", ".join(f"{k} {v}" for k, v in allowed.items())
        raise ValueError(f"{name} = {value!r} is out of range (must be one of: {choices})")
    return value


def integer(name: str, value: object) -> int:
    """An integer: an ``int`` (not ``bool``) or a float with an integral value, returned as ``int``."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} = {value!r} is not an integer")
    return value


INT32_MIN, INT32_MAX = -2**31, 2**31 - 1  # fmi2Integer is a C int


def int32(name: str, value: object) -> int:
    """An integer (as :func:`integer`) in the range of ``fmi2Integer`` (a C ``int``, 32-bit signed):
    beyond it ctypes silently wraps the value (``2**32`` arrives as 0)."""
    n = integer(name, value)
    if not INT32_MIN <= n <= INT32_MAX:
        raise ValueError(f"{name} = {value!r} is out of range (must be an integer from {INT32_MIN} to {INT32_MAX}, "
                         f"the range of fmi2Integer)")
    return n


def boolean(name: str, value: object) -> bool:
    """A Boolean: ``True``/``False``, the numbers 1/0, or the text ``true``/``false``/``1``/``0`` (any
    case, as a command line or a parameter file gives it)."""
    if isinstance(value, str):
        text = value.lower()
        if text in ("true", "1", "false", "0"):
            return text in ("true", "1")
    elif value in (0, 1):  # True == 1 and False == 0
        return bool(value)
    raise ValueError(f"{name} = {value!r} is not a Boolean (must be true/false or 1/0)")
