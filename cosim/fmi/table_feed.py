"""The input table (:mod:`.inputs`) as a source of the ports' copies: its values precomputed on every
communication point of a run's grid, and per kind one ctypes buffer holding the current row (fmpy's
``input=`` rule applied once, so the loop copies a row per step instead of interpolating)."""
from __future__ import annotations

import ctypes
from collections.abc import Sequence

import numpy as np

from . import memory
from .errors import ConfigError
from .grid import Grid
from .inputs import InputTable
from .ports import KIND_OF, KINDS, STRING, Kind
from .values import c_string


class TableFeed:
    """``source``'s columns, which set the inputs ``targets`` (``(instance, variable)`` per column) of
    the FMI ``types`` (per column), on the points of ``grid``; ``held`` the Real columns held instead of
    interpolated (discrete variables: fmpy holds those). ``where[target]`` is the buffer and index the
    target's copy reads; :meth:`load` puts row ``k`` there. ``ConfigError`` (one line) if the values on
    the grid would need more memory than :mod:`.memory` allows or a value does not fit its type."""

    def __init__(self, source: InputTable, targets: Sequence[tuple[str, str]], types: Sequence[str],
                 held: list[str], interpolation: str, grid: Grid) -> None:
        problem = memory.refusal(grid.n + 1, 16 * len(source.columns) + 8,
                                 f"the input table's values on the {grid.n + 1} communication points",
                                 memory.available_memory())
        if problem:
            raise ConfigError(problem, "input")
        times = grid.start + np.arange(grid.n + 1) * grid.h  # grid.time(k): the same products
        times[-1] = grid.stop
        try:
            values = source.values_on(times, interpolation, held)
        except ValueError as exc:
            raise ConfigError(str(exc), "input") from None
        self.where: dict[tuple[str, str], tuple[ctypes.Array, int]] = {}  # type: ignore[type-arg]
        self._rows: list[tuple[ctypes.Array, np.ndarray, int]] = []  # type: ignore[type-arg]
        self._strings: list[tuple[ctypes.Array, list[list[bytes]]]] = []  # type: ignore[type-arg]
        for kind in KINDS:
            columns = [(c, target) for c, target, t in zip(source.columns, targets, types, strict=True)
                       if KIND_OF[t] is kind]
            if columns:
                self._add(kind, columns, values)

    def _add(self, kind: Kind, columns: list[tuple[str, tuple[str, str]]], values: dict[str, np.ndarray]) -> None:
        buffer = (kind.ctype * len(columns))()
        for j, (_, target) in enumerate(columns):
            self.where[target] = (buffer, j)
        if kind is STRING:
            self._strings.append((buffer, [[c_string(c, s) for s in values[c]] for c, _ in columns]))
        else:
            data = np.ascontiguousarray(np.column_stack([values[c] for c, _ in columns]), dtype=kind.dtype)
            self._rows.append((buffer, data, data.strides[0]))

    def load(self, k: int) -> None:
        """The values at communication point ``k`` into the buffers."""
        for buffer, data, stride in self._rows:
            ctypes.memmove(buffer, data.ctypes.data + k * stride, stride)
        for buffer, columns in self._strings:
            for j, column in enumerate(columns):
                buffer[j] = column[k]
