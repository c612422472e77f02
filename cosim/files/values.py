"""Option values in text: ``NAME=VALUE`` items and integers, parsed by one rule everywhere.

:func:`parse_pairs` turns repeated ``NAME=VALUE`` items (``--set``, ``--scale``, ``--error-scale``,
``--fmu``, ``--vary``) into a dict, each refusal one ``ValueError`` line naming the option and the item
(cut to :data:`SHOWN` characters: a 60 KB value is not echoed whole).
"""
from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from typing import TypeVar

#: The text of an integer (FMI Integer and Enumeration values, a CSV cell of an Integer column).
INTEGER = re.compile(r"[+-]?[0-9]+")
#: Most characters of an item shown in a message.
SHOWN = 120

T = TypeVar("T")


def shown(value: object, limit: int = SHOWN) -> str:
    """``repr`` of ``value`` for a message, cut to ``limit`` characters with the length said (a 60 KB
    value is not echoed whole): a text as ``'abc...'... (N characters)``, anything else by its ``repr``."""
    if isinstance(value, str):
        return repr(value) if len(value) <= limit else f"{value[:limit]!r}... ({len(value)} characters)"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def split_pair(item: str, option: str, expected: str) -> tuple[str, str]:
    """``NAME`` and ``VALUE`` of ``item`` (at its first ``=``); ``ValueError`` ``"{option} {item}:
    {expected}"`` without ``=`` or with an empty name."""
    name, sep, text = item.partition("=")
    if not sep or not name:
        raise ValueError(f"{option} {shown(item)}: {expected}")
    return name, text


def parse_pairs(items: Iterable[str], option: str, expected: str, value: Callable[[str, str], T],
                key: Callable[[str], str] = str, twice: str = "{name} is given twice") -> dict[str, T]:
    """``{key(NAME): value(key(NAME), VALUE)}`` of the ``NAME=VALUE`` ``items`` of ``option``, in their
    order. ``key`` resolves or checks a name, ``value`` converts a value; a ``ValueError`` of either, a
    missing ``=`` or name (:func:`split_pair`) and a name given twice (the ``twice`` message,
    ``{name}`` replaced) are one ``ValueError`` line ``"{option} {item}: ..."``."""
    out: dict[str, T] = {}
    for item in items:
        name, text = split_pair(item, option, expected)
        try:
            name = key(name)
            if name in out:
                raise ValueError(twice.format(name=name))
            out[name] = value(name, text)
        except ValueError as exc:
            raise ValueError(f"{option} {shown(item)}: {exc}") from None
    return out
