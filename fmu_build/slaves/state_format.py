"""The byte format of our FMU states (fmi2SerializeFMUstate): JSON, bounded before it is parsed.

A serialized state is untrusted input (a file, a socket, another program). Parsing it unchecked
let ``RecursionError`` (``b"[" * 100000``) and ``ValueError`` (an integer of 5,000 digits: CPython's
``int_max_str_digits``) out of ``_fmu_state_from_bytes``, which pythonfmu's binary calls on the class
where no reference can be balanced (see ``pythonfmu_fixes``): the second such call crashed the host
(segmentation fault, measured). :func:`decode` therefore bounds the size, the nesting depth and the
length of every number before and while parsing, and never raises: an unreadable state becomes a
marker (``{"_invalid": reason}``) that the slave refuses with the reason in the log.

The bounds are generous margins over real states: a plant state is 272 bytes and a controller state
712 (408 and 885 with every tunable pending as a 17-digit float; measured), nested 3 deep
(``{"controller_state": [integral, [w0..w3]]}``), and a number is at most 24 characters
(``-2.2250738585072014e-308``).
"""
from __future__ import annotations

import json
import re
from typing import Any

MAX_BYTES = 64 * 1024
MAX_DEPTH = 8
MAX_NUMBER_CHARS = 32
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')  # a JSON string literal (no backtracking: the two branches are disjoint)
_NOT_BRACKET = re.compile(r"[^\[\]{}]")


def encode(state: dict[str, Any]) -> bytes:
    """``state`` as JSON. A non-finite value (an input the host set to NaN or inf, which the next
    ``doStep`` refuses) is written as JSON's ``NaN``/``Infinity`` so that such a state can be saved
    too; restoring it applies the same checks as ``fmi2Set*``."""
    return json.dumps(state).encode("utf-8")


def decode(data: bytes) -> dict[str, Any]:
    """The state in ``data``, or ``{"_invalid": reason}``; never raises."""
    try:
        return _decode(data)
    except Exception as exc:  # untrusted input: whatever goes wrong is a refusal, never an exception
        return {"_invalid": f"not a valid serialized state ({type(exc).__name__}: {exc})"}


def _decode(data: bytes) -> dict[str, Any]:
    if len(data) > MAX_BYTES:
        raise ValueError(f"{len(data)} bytes, more than the limit of {MAX_BYTES} bytes")
    text = bytes(data).decode("utf-8")
    depth = _depth(text)
    if depth > MAX_DEPTH:
        raise ValueError(f"nested {depth} deep, more than the limit of {MAX_DEPTH}")
    state = json.loads(text, parse_int=_number(int), parse_float=_number(float))
    if not isinstance(state, dict):
        raise ValueError(f"a JSON {type(state).__name__}, not an object")
    return state


def _depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` outside string literals (an unbalanced text is refused
    by the parser afterwards)."""
    depth = deepest = 0
    for bracket in _NOT_BRACKET.sub("", _STRING.sub("", text)):
        depth += 1 if bracket in "[{" else -1
        deepest = max(deepest, depth)
    return deepest


def _number(convert):
    """A ``json.loads`` hook converting a number literal, refused if longer than the limit."""
    def parse(literal: str):
        if len(literal) > MAX_NUMBER_CHARS:
            raise ValueError(f"a number of {len(literal)} characters, more than the limit of {MAX_NUMBER_CHARS}")
        return convert(literal)
    return parse
