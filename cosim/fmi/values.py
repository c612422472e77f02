"""Values given by the user for FMU variables: start values by type, and the C strings of String
values, checked before any FMU sees them (``ConfigError``, one line naming the variable and the value)."""
from __future__ import annotations

from fmpy.model_description import ScalarVariable

from ...model import checks
from ..files.values import INTEGER, shown
from .errors import ConfigError

#: Strings set as start values or table inputs are C strings: at most this many UTF-8 bytes, no NUL.
MAX_STRING = 65536


def declared_type(var: ScalarVariable) -> str | None:
    """The name of ``var``'s declared type (an Enumeration's), ``None`` if it has none."""
    return var.declaredType.name if var.declaredType is not None else None


def c_string(name: str, value: object) -> bytes:
    """``value`` as the bytes of a C string for ``name``; ``ConfigError`` if it is not text, has a NUL or
    more than :data:`MAX_STRING` bytes."""
    if not isinstance(value, str):
        raise ConfigError(f"{name} = {value!r:.80} is not a valid String (must be text)", name)
    try:
        data = value.encode("utf-8")
    except UnicodeEncodeError as exc:  # a lone surrogate, e.g. from an undecodable command-line byte
        raise ConfigError(f"{name} = {value[:40]!r} is not a valid String (not UTF-8 text: {exc.reason} at "
                          f"character {exc.start})", name) from None
    if b"\0" in data or len(data) > MAX_STRING:
        raise ConfigError(f"{name} = {value[:40]!r}... is not a valid String (must be at most {MAX_STRING} UTF-8 "
                          f"bytes without a NUL character)", name)
    return data


def start_value(var: ScalarVariable, name: str, value: object) -> object:
    """``value`` as a start value of ``var`` (the checks of ``model.checks``; FMI 2.0 types: Real a
    finite number, Integer an int32, Enumeration an item's value or name, Boolean True/False, 1/0 or
    ``"true"``/``"false"``/``"1"``/``"0"``, String text); ``ConfigError`` naming the variable and the
    value if it cannot be."""
    try:
        if var.type == "Real":
            return checks.finite(name, value)  # as the input table: NaN or inf is a mistake, not a value
        if var.type == "Integer":
            return checks.int32(name, value)
        if var.type == "Boolean":
            if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
                return value.strip().lower() in ("true", "1")
            return checks.boolean(name, value)
        if var.type == "String":
            c_string(name, value)
            return value
        if var.type == "Enumeration":
            items = {item.name: int(item.value) for item in (var.declaredType.items if var.declaredType else [])}
            listed = f"(items: {', '.join(f'{k} = {v}' for k, v in items.items())})"
            if isinstance(value, str) and value in items:
                return items[value]
            if isinstance(value, str) and not INTEGER.fullmatch(value.strip()):
                raise ValueError(f"{name} = {value!r} is not an item of {declared_type(var)} {listed}")
            number = checks.int32(name, int(value) if isinstance(value, str) else value)
            if items and number not in items.values():
                raise ValueError(f"{name} = {value!r} is not an item of {declared_type(var)} {listed}")
            return number
    except ValueError as exc:
        raise ConfigError(str(exc), name) from None
    raise ConfigError(f"{name}: a {var.type} variable cannot be set", name)


def value_from_text(variable: ScalarVariable, text: str) -> float | int | str:
    """``text`` (a command line's) as a start value of ``variable``'s FMI type: Real a number, Integer
    an integer, Enumeration an integer (the item's value) or else the item's name, Boolean and String
    the text (:func:`start_value` then checks it against its type's limits). ``ValueError`` naming the
    text and the type."""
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
