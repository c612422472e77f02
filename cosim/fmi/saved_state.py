"""The serialized master state (:meth:`.fixed.FixedStepping.serialize`): its JSON form, and reading it back
as untrusted input.

``{"step": k, "time": t_k, "h": h, "outputs": {instance: [output values]}, "states": {instance: base64
of fmi2SerializeFMUstate}}``. :func:`decode` bounds the input before parsing (at most
:data:`MAX_BYTES`, JSON nesting at most :data:`MAX_DEPTH`, numbers at most :data:`MAX_NUMBER_CHARS`
characters), so that a crafted file cannot exhaust memory or the recursion limit (``b"[" * 100000``
raises ``RecursionError`` in ``json.loads``) nor make ``int()`` convert thousands of digits, and checks
every field's type and range; each refusal is one ``ValueError`` line naming the field, the value and
the limit. Whether the state fits a session (its components, step, time) is the session's check.
"""
from __future__ import annotations

import base64
import binascii
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from ...model import checks

MAX_BYTES = 16 * 2**20  # 16 MiB: our two FMUs' state is about 2 KB; room for FMUs with large states
MAX_DEPTH = 3  # {"outputs": {"plant": [...]}}
MAX_NUMBER_CHARS = 32  # repr of a float is at most 24 characters, a step count at most 16 digits
KEYS = ("step", "time", "h", "outputs", "states")

_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)  # a JSON string (unrolled: linear time)
_NOT_BRACKET = re.compile(rb"[^\[\]{}]+")
_DELTA = np.zeros(256, np.int8)
_DELTA[list(b"[{")], _DELTA[list(b"]}")] = 1, -1


@dataclass(frozen=True)
class SavedState:
    step: int
    time: float  # [s]
    h: float  # [s]
    outputs: dict[str, list[float]]
    blobs: dict[str, bytes]  # fmi2SerializeFMUstate bytes per instance


def encode(state: SavedState) -> bytes:
    return json.dumps({"step": state.step, "time": state.time, "h": state.h, "outputs": state.outputs,
                       "states": {name: base64.b64encode(blob).decode("ascii")
                                  for name, blob in state.blobs.items()}}).encode("utf-8")


def decode(data: bytes) -> SavedState:
    """``data`` checked and parsed; ``ValueError`` (one line) if it is not a well-formed state."""
    if not isinstance(data, (bytes, bytearray)):
        raise ValueError(f"the state is a {type(data).__name__} (must be bytes)")
    if len(data) > MAX_BYTES:
        raise ValueError(f"the state has {len(data)} bytes (must be at most {MAX_BYTES})")
    depth = _depth(bytes(data))
    if depth > MAX_DEPTH:
        raise ValueError(f"the state's JSON nesting depth = {depth} is out of range (must be at most {MAX_DEPTH})")
    try:
        saved = json.loads(data.decode("utf-8"), parse_int=_number(int), parse_float=_number(float),
                           parse_constant=_no_constant, object_pairs_hook=_unique_keys)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"the state is not JSON text ({exc})") from None
    if not isinstance(saved, dict) or sorted(saved) != sorted(KEYS):
        keys = sorted(saved) if isinstance(saved, dict) else type(saved).__name__
        raise ValueError(f"the state's fields are {keys} (must be {sorted(KEYS)})")
    step = saved["step"]
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise ValueError(f"step = {step!r} is out of range (must be an integer >= 0)")
    return SavedState(step, checks.finite("time", saved["time"]), checks.positive("h", saved["h"]),
                      _outputs(saved["outputs"]), _blobs(saved["states"]))


def _depth(data: bytes) -> int:
    """The bracket nesting depth of JSON text outside its strings (without parsing it)."""
    brackets = np.frombuffer(_NOT_BRACKET.sub(b"", _STRING.sub(b"", data)), np.uint8)
    return int(np.cumsum(_DELTA[brackets], dtype=np.int32).max(initial=0))


def _number(kind: type) -> Callable[[str], object]:
    """A JSON number token as ``kind``, refused above :data:`MAX_NUMBER_CHARS` before converting it."""
    def parse(token: str) -> object:
        if len(token) > MAX_NUMBER_CHARS:
            raise ValueError(f"the state has a number of {len(token)} characters "
                             f"(must be at most {MAX_NUMBER_CHARS})")
        return kind(token)
    return parse


def _no_constant(token: str) -> NoReturn:
    raise ValueError(f"the state has the constant {token} (must be finite numbers)")


def _unique_keys(pairs: list[tuple[str, object]]) -> dict[str, object]:
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        raise ValueError(f"the state has a repeated field among {keys}")
    return dict(pairs)


def _outputs(value: object) -> dict[str, list[float]]:
    if not isinstance(value, dict) or not all(isinstance(v, list) for v in value.values()):
        raise ValueError(f"outputs = {_short(value)} is not an object of lists of numbers")
    return {name: [checks.finite(f"outputs[{name!r}][{j}]", x) for j, x in enumerate(values)]
            for name, values in value.items()}


def _blobs(value: object) -> dict[str, bytes]:
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise ValueError(f"states = {_short(value)} is not an object of base64 texts")
    try:
        return {name: base64.b64decode(text, validate=True) for name, text in value.items()}
    except binascii.Error as exc:
        raise ValueError(f"states: a value is not base64 ({exc})") from None


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."

