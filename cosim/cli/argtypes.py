"""Argument types of the command line: each turns one option value into a number or refuses it
with a message that names the value and the limit (argparse prints it as one line, exit status 2).
The rules are those of ``model.checks``; the wording names the text the user typed. Refusals found
after parsing (a scenario, an output path) are :class:`UsageError`, through :func:`refused`."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

from ...model import checks
from ..files.values import parse_pairs

#: [nm] The smallest amplitude of a move: 1 pm, a hundredth of an atom's diameter (the adaptation gains,
#: ``model.system.adaptation_gains``, grow as 1/amplitude^2 and overflow below it).
MIN_AMPLITUDE_NM = 1e-3


class UsageError(Exception):
    """A bad option value: reported as one line, exit status 2."""


@contextmanager
def refused(what: str = ""):
    """Turn the ``ValueError`` of a check applied to the user's values (a scenario, a range, a file
    read, an output path) into a :class:`UsageError`; only code that validates user input runs inside
    it, so that a ``ValueError`` anywhere else stays an internal error with its traceback (exit 1).
    A ``KeyError`` is never a refusal (an unknown preset is a ``ValueError``): one raised in
    ``Scenario(...)``, ``plant_params()`` or ``_overrides`` is a bug and keeps its traceback."""
    try:
        yield
    except ValueError as exc:
        raise UsageError(f"{what}{exc}") from None
    except OSError as exc:
        raise UsageError(f"{what}{exc.filename or ''}: {exc.strerror or exc}") from None


def _checked(text: str, check, requirement: str, kind=float):
    """``text`` as a ``kind`` that passes ``check``, or ``ArgumentTypeError`` saying it ``must be`` so."""
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'a number' if kind is float else 'an integer'}") from None
    try:
        check(text, value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must be {requirement}") from None
    return value


def _amplitude(name: str, value: float) -> float:
    if not abs(checks.finite(name, value)) >= MIN_AMPLITUDE_NM:
        raise ValueError(f"{name} = {value!r} is out of range (|value| must be >= {MIN_AMPLITUDE_NM:g})")
    return value


def positive(text: str) -> float:
    """A finite number > 0."""
    return _checked(text, checks.positive, "a finite number > 0")


def finite(text: str) -> float:
    """A finite number (either sign)."""
    return _checked(text, checks.finite, "a finite number")


def amplitude_nm(text: str) -> float:
    """A finite amplitude [nm] of at least :data:`MIN_AMPLITUDE_NM` in magnitude (either sign)."""
    return _checked(text, _amplitude, f"a finite number with |value| >= {MIN_AMPLITUDE_NM:g} nm "
                                      f"(smaller moves are below a picometre)")


def natural(text: str) -> int:
    """An integer >= 0."""
    return _checked(text, checks.nonnegative, "an integer >= 0", int)


def output_path(text: str) -> Path:
    """A path to write; not empty (``Path("")`` would be the current folder)."""
    if not text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a file or folder name")
    return Path(text)


def count(text: str) -> int:
    """An integer >= 1."""
    return _checked(text, checks.positive, "an integer >= 1", int)


def positive_pairs(items: list[str], option: str, valid: Callable[[str], bool], expected: str) -> dict[str, float]:
    """``NAME=VALUE`` items of ``option`` with ``valid(NAME)`` and a finite ``VALUE > 0``, each name once;
    :class:`UsageError` naming the item (``expected`` when its form or name is wrong)."""
    def key(name: str) -> str:
        if not valid(name):
            raise ValueError(expected)
        return name

    def value(name: str, text: str) -> float:
        try:
            return positive(text)
        except argparse.ArgumentTypeError as exc:
            raise ValueError(str(exc)) from None

    try:
        return parse_pairs(items, option, expected, value, key, "{name} is scaled twice")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
