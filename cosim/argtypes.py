"""Argument types of the command line: each turns one option value into a number or refuses it
with a message that names the value and the limit (argparse prints it as one line, exit status 2)."""
from __future__ import annotations

import argparse
import math


def _number(text: str, kind=float):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {'a number' if kind is float else 'an integer'}") from None


def positive(text: str) -> float:
    """A finite number > 0."""
    value = _number(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


def nonzero(text: str) -> float:
    """A finite number other than 0."""
    value = _number(text)
    if not math.isfinite(value) or value == 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite, non-zero number")
    return value


def count(text: str) -> int:
    """An integer >= 1."""
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be an integer >= 1")
    return value
