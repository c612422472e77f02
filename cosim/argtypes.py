"""Argument types of the command line: each turns one option value into a number or refuses it
with a message that names the value and the limit (argparse prints it as one line, exit status 2).
The rules are those of ``model.checks``; the wording names the text the user typed."""
from __future__ import annotations

import argparse

from ..model import checks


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


def _nonzero(name: str, value: float) -> float:
    if checks.finite(name, value) == 0.0:
        raise ValueError(f"{name} = {value!r} is out of range (must be non-zero)")
    return value


def positive(text: str) -> float:
    """A finite number > 0."""
    return _checked(text, checks.positive, "a finite number > 0")


def nonzero(text: str) -> float:
    """A finite number other than 0."""
    return _checked(text, _nonzero, "a finite, non-zero number")


def count(text: str) -> int:
    """An integer >= 1."""
    return _checked(text, checks.positive, "an integer >= 1", int)
