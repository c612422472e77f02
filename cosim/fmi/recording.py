"""The recorded rows of a run: the one observer of the steps that every mode records with.

A row is a copy of the ports' recorded buffers (:class:`.ports.Buffer`) and its time, stored at the
index :attr:`Recorder.rows` (:meth:`Recorder.record`) or there as a *pending* row that the next
:meth:`Recorder.keep` keeps (the controlled mode's half step, kept once the step is accepted). The
arrays are preallocated for the rows a run is known to take (the fixed mode, whose memory is checked
before the run) and doubled when full (the controlled mode: :class:`RowsFull` when doubling would
exceed the memory :mod:`.memory` allows); :meth:`Recorder.table` assembles the structured array.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import memory
from .ports import STRING, Buffer


class RowsFull(Exception):
    """The recorded rows would need more than the memory :mod:`.memory` allows (one line)."""


#: ``(column name, dtype, index of its buffer, index in the buffer)`` of a recorded variable
Field = tuple[str, str, int, int]


class Recorder:
    """Rows of the buffers ``buffers`` (numbers: rows of numpy arrays, each copied as bytes from the
    ctypes buffer; strings: tuples of text), ``capacity`` of them at first; ``fields`` the columns of the table;
    ``what`` names the run and ``remedy`` ends the refusal to grow (what the caller may change)."""

    def __init__(self, buffers: Sequence[Buffer], capacity: int, fields: Sequence[Field], what: str = "the run",
                 remedy: str = memory.REMEDY) -> None:
        self.buffers, self.fields, self.what, self.remedy = list(buffers), list(fields), what, remedy
        self.rows = 0
        self.times = np.zeros(capacity)
        self._numbers = [j for j, b in enumerate(self.buffers) if b.kind is not STRING]
        self._columns: list[np.ndarray] = [np.zeros((capacity, b.n), dtype=b.kind.dtype) for b in self.buffers
                                           if b.kind is not STRING]
        self._texts: list[tuple[Buffer, list[tuple[str, ...]]]] = [(b, []) for b in self.buffers if b.kind is STRING]
        self._plan()

    @property
    def capacity(self) -> int:
        return len(self.times)

    def _plan(self) -> None:
        """Each numeric buffer's rows and the buffer, both as flat bytes, and the bytes of a row: a row
        is one slice assignment between two memoryviews (0.1 us with timeit, against 0.4 us for numpy's
        row assignment from a view of the buffer and 0.6 us for ``ctypes.memmove``)."""
        self._copies = [(c.data.cast("B"), memoryview(self.buffers[j].values).cast("B"),
                         c.shape[1] * c.itemsize) for c, j in zip(self._columns, self._numbers, strict=True)]

    def record(self, t: float) -> None:
        """The buffers as the row at ``t`` [s] at index :attr:`rows`, kept (the arrays doubled if full)."""
        row = self.rows
        if row == len(self.times):
            self._grow(t)
        self.times[row] = t
        self.store(row)
        self.rows = row + 1

    def store(self, row: int) -> None:
        """The buffers into the row ``row`` (below :attr:`capacity`; its time is the caller's: the fixed
        mode writes :attr:`times` and counts :attr:`rows` itself over its preallocated rows)."""
        for rows, values, width in self._copies:
            rows[row * width:(row + 1) * width] = values
        for buffer, texts in self._texts:
            del texts[row:]
            texts.append(tuple("" if v is None else v.decode("utf-8", errors="replace") for v in buffer.values))

    def pending(self, t: float) -> None:
        """The buffers as the row at ``t`` [s] at index :attr:`rows`, not yet kept."""
        self.record(t)
        self.rows -= 1

    def keep(self) -> None:
        """Keep the pending row."""
        self.rows += 1

    def _grow(self, t: float) -> None:
        row = len(self.times)
        row_bytes = 8 + sum(c.shape[1] * c.itemsize for c in self._columns)
        problem = memory.refusal(2 * row, row_bytes * 3 // 2, f"{self.what} at t = {t:.9g} s",
                                 memory.available_memory(), remedy=self.remedy)  # 3/2: the old arrays while copied
        if problem:
            raise RowsFull(problem)
        self.times = np.resize(self.times, 2 * row)
        self._columns = [np.resize(c, (2 * row, c.shape[1])) for c in self._columns]
        self._plan()

    def table(self) -> np.ndarray:
        """The kept rows as a structured array: ``time`` and the fields."""
        rows = self.rows
        data = np.zeros(rows, dtype=[("time", "f8")] + [(name, dtype) for name, dtype, _, _ in self.fields])
        data["time"] = self.times[:rows]
        numbers = {j: c for j, c in zip(self._numbers, self._columns, strict=False)}
        texts = {id(b): t for b, t in self._texts}
        for name, _, j, index in self.fields:
            if j in numbers:
                data[name] = numbers[j][:rows, index]
            else:
                column = np.empty(rows, dtype=object)
                column[:] = [r[index] for r in texts[id(self.buffers[j])][:rows]]
                data[name] = column
        return data
