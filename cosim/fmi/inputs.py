"""Time-table inputs, like fmpy's ``input=``: a table of ``time`` and ``instance.variable`` columns,
checked once, evaluated on the communication points of a whole run at once.

* :meth:`InputTable.read` takes a numpy structured array (first field ``time``) or a CSV file (header
  ``time,inst.var,...``, read by :mod:`.csv_text`; a final ``#`` comment line is ignored) and the FMI
  type of every variable a column may set (``{"plant.torque": "Real", ...}``). It refuses, in one line
  naming the value and the limit: more than :data:`MAX_BYTES` bytes or :data:`MAX_ROWS` rows, no row;
  times not finite, decreasing, three rows at one time, two different times within fmpy's relative
  tolerance :data:`REL_TOL` (fmpy would take them for one instant), or two neighbouring times further
  apart than the largest double (fmpy's weights would be ``x/inf``: a wrong value, no error); more
  columns than ``1 + len(types)`` (counted from a CSV header before the rows are read); a column
  name that is not ``instance.variable``, appears twice or is not a variable of ``types``; a value
  that does not fit its type (Real: finite; Integer and Enumeration: integral within int32; Boolean:
  true/false/1/0; String: text without NUL, since an FMI string ends at NUL).
* :meth:`InputTable.values_on` gives, for every column, the values applied at each of the times
  (``dict`` column -> array of Real ``f8``, Integer/Enumeration ``i4``, Boolean ``?``, String ``O``), with
  exactly fmpy's rule (``fmpy.simulation.Input.interpolate(time, t, table, discrete, after_event=True)``,
  tested bit for bit): before the first row the first row, after the last row the last row; Real
  columns linear between rows (``interpolation="linear"``) except those in ``held``, every other column
  and Real with ``"hold"`` the last row at or before the time; at a time with two rows (an event) the
  second row, the value after the event (fmpy holds the first row at the first time, also when it is an
  event: so does this). "At" means within :data:`REL_TOL` relative (fmpy's ``math.isclose``), so a
  communication point ``k*h`` that misses a table time by rounding still meets it.
"""
from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..files import csv_text

TYPES = ("Real", "Integer", "Boolean", "Enumeration", "String")
INTERPOLATIONS = ("linear", "hold")
#: Largest input table: bytes of a CSV file, and rows.
MAX_BYTES = 64 << 20
MAX_ROWS = 1_000_000
#: Relative tolerance of "the same time" (fmpy's ``math.isclose`` default).
REL_TOL = 1e-9
_DTYPES = {"Real": "f8", "Integer": "i4", "Enumeration": "i4", "Boolean": "?", "String": "O"}
_INT32 = (-2 ** 31, 2 ** 31 - 1)


@dataclass(frozen=True)
class InputTable:
    """A checked input table: ``time`` [s] (non-decreasing ``f8``), the column names ``columns`` (in
    the table's order), their FMI ``types`` and ``data`` (column -> values of the type's dtype)."""

    time: np.ndarray
    columns: tuple[str, ...]
    types: Mapping[str, str]
    data: Mapping[str, np.ndarray]

    @classmethod
    def read(cls, source: np.ndarray | str | Path, types: Mapping[str, str],
             max_bytes: int = MAX_BYTES, max_rows: int = MAX_ROWS) -> InputTable:
        """The table of ``source`` (structured array or CSV path) checked against ``types`` (variable
        ``instance.variable`` -> FMI type); ``ValueError`` (one line) for anything the module refuses."""
        for name, kind in types.items():
            if kind not in TYPES:
                raise ValueError(f"input variable {name!r}: type {kind!r} is not one of {', '.join(TYPES)}")
        if isinstance(source, np.ndarray):
            what = "input table"
            names, raw = _array_columns(source, what, max_rows)
        else:
            what = f"input table {str(source)!r}"
            cells = csv_text.read(Path(source), max_bytes, max_rows, what, max_columns=1 + len(types))
            names, raw = cells.names, cells.columns
        if not names or names[0] != "time":
            raise ValueError(f"{what}: the first column must be 'time' (got {names[:1]})")
        rows = len(raw[0])
        if rows == 0:
            raise ValueError(f"{what}: no row (at least one is needed)")
        time = _values(raw[0], "Real", f"{what}, column 'time'")
        _check_times(time, what)
        columns = tuple(names[1:])
        seen: set[str] = set()
        for name in columns:
            _check_name(name, seen, types, what)
        data = {name: _values(values, types[name], f"{what}, column {name!r}")
                for name, values in zip(columns, raw[1:], strict=False)}
        return cls(time, columns, {name: types[name] for name in columns}, data)

    def values_on(self, times: np.ndarray, interpolation: str = "linear",
                  held: Collection[str] = ()) -> dict[str, np.ndarray]:
        """Each column's values applied at ``times`` [s] (module docstring: fmpy's rule, after an event);
        Real columns named in ``held`` (e.g. inputs of discrete variability) are held like the others.
        ``ValueError`` for another ``interpolation``, times not finite or not 1-D, or an interpolated
        Real that overflows (two neighbouring values near the largest double)."""
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation {interpolation!r} is not one of {', '.join(INTERPOLATIONS)}")
        times = np.asarray(times, dtype=np.float64)
        if times.ndim != 1 or not np.all(np.isfinite(times)):
            raise ValueError(f"input times: expected a 1-D array of finite times (got shape {times.shape})")
        hold = _hold_rows(self.time, times)
        linear = [name for name in self.columns
                  if self.types[name] == "Real" and interpolation == "linear" and name not in held]
        out = {name: self.data[name][hold] for name in self.columns if name not in linear}
        if linear:
            rows, between, w0, w1 = _linear_rows(self.time, times)
            for name in linear:
                v = self.data[name]
                values = v[rows]
                values[between] = w0 * v[rows[between] - 1] + w1 * v[rows[between]]
                if not np.all(np.isfinite(values)):
                    k = int(np.flatnonzero(~np.isfinite(values))[0])
                    raise ValueError(f"input column {name!r}: the value interpolated at t = {times[k].item()!r} s "
                                     "overflows (neighbouring values beyond the largest double)")
                out[name] = values
        return {name: out[name] for name in self.columns}


def _close(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``math.isclose(a, b)`` elementwise with fmpy's tolerance (relative :data:`REL_TOL`, absolute 0),
    operation for operation as CPython computes it, so that the results agree bit for bit."""
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.abs(b - a)
        close: np.ndarray = (a == b) | (diff <= np.abs(REL_TOL * b)) | (diff <= np.abs(REL_TOL * a))
        return close


def _hold_rows(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The row held at each time: fmpy's discrete branch (``i0 = searchsorted(t, time)``; the first
    row if 0, the last if past the end, else ``i0 - 1`` moved on over the rows at ``time``). The loop
    runs once per row at one instant (at most four under the table's checks), each pass vectorized."""
    n = len(t)
    i0 = np.searchsorted(t, times)
    rows = np.clip(i0 - 1, 0, n - 1)
    moving = np.flatnonzero((i0 > 0) & (i0 < n))
    while moving.size:
        nxt = rows[moving] + 1
        ok = nxt < n
        moving, nxt = moving[ok], nxt[ok]
        step = (t[nxt] < times[moving]) | _close(times[moving], t[nxt])
        moving = moving[step]
        rows[moving] += 1
    return rows


def _linear_rows(t: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """fmpy's continuous branch: the row taken at each time (``rows``; for times between two rows, the
    upper one), the mask ``between`` of interpolated times and their weights ``w0 = (t1 - time) /
    (t1 - t0)``, ``w1 = 1 - w0`` of the rows ``rows - 1`` and ``rows`` (fmpy's formula, not ``np.interp``'s,
    so that the values agree bit for bit)."""
    n = len(t)
    i0 = np.searchsorted(t, times)
    rows = np.clip(i0, 0, n - 1)
    inside = (i0 > 0) & (i0 < n)
    event = np.zeros(len(times), dtype=bool)
    idx = np.flatnonzero(inside & (i0 < n - 1))
    event[idx] = _close(times[idx], t[i0[idx]]) & _close(t[i0[idx]], t[i0[idx] + 1])
    moving = np.flatnonzero(event)  # after the event: on over the rows at the event's time
    while moving.size:
        cur = rows[moving]
        ok = cur < n - 1
        moving, cur = moving[ok], cur[ok]
        moving = moving[_close(t[cur], t[cur + 1])]
        rows[moving] += 1
    between = inside & ~event
    if n < 2:
        between[:] = False
    t0, t1, at = t[rows[between] - 1], t[rows[between]], times[between]
    w0 = (t1 - at) / (t1 - t0)
    return rows, between, w0, 1 - w0


def _array_columns(source: np.ndarray, what: str, max_rows: int) -> tuple[list[str], list[np.ndarray]]:
    names = list(source.dtype.names or ())
    if source.ndim != 1 or not names:
        raise ValueError(f"{what}: expected a 1-D structured array (got dtype {source.dtype}, shape {source.shape})")
    if len(source) > max_rows:
        raise ValueError(f"{what}: {len(source)} rows, more than the limit of {max_rows}")
    for name in names:
        if source.dtype[name].shape:
            raise ValueError(f"{what}: field {name!r} has shape {source.dtype[name].shape} (one value per row)")
    return names, [source[name] for name in names]


def _check_name(name: str, seen: set[str], types: Mapping[str, str], what: str) -> None:
    instance, _, variable = name.partition(".")
    if not instance or not variable:
        raise ValueError(f"{what}: column {name!r} is not of the form instance.variable")
    if name in seen:
        raise ValueError(f"{what}: column {name!r} appears twice")
    seen.add(name)
    if name not in types:
        raise ValueError(f"{what}: column {name!r} is not a variable an input table can set")


def _check_times(time: np.ndarray, what: str) -> None:
    """Finite, non-decreasing, at most two rows at one time, neighbouring times at most the largest double
    apart, different times not within :data:`REL_TOL`."""
    if not np.all(np.isfinite(time)):
        k = int(np.flatnonzero(~np.isfinite(time))[0])
        raise ValueError(f"{what}: time[{k}] = {time[k].item()!r} is not finite")
    back = np.flatnonzero(time[1:] < time[:-1])
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(f"{what}: time[{k}] = {time[k].item()!r} is before time[{k - 1}] = {time[k - 1].item()!r} "
                         "(times must not decrease)")
    same = time[1:] == time[:-1]
    triple = np.flatnonzero(same[1:] & same[:-1])
    if triple.size:
        k = int(triple[0])
        raise ValueError(f"{what}: time {time[k].item()!r} has three rows (at most two: the values before and "
                         f"after an event), rows {k}-{k + 2}")
    with np.errstate(over="ignore"):
        wide = np.flatnonzero(np.isinf(time[1:] - time[:-1]))
    if wide.size:
        k = int(wide[0]) + 1
        raise ValueError(f"{what}: time[{k}] - time[{k - 1}] = {time[k].item()!r} - {time[k - 1].item()!r} is beyond "
                         f"the largest double {float(np.finfo(np.float64).max)!r} (the interpolation weights "
                         "between the two rows would overflow)")
    near = np.flatnonzero(~same & _close(time[1:], time[:-1]))
    if near.size:
        k = int(near[0]) + 1
        raise ValueError(f"{what}: time[{k}] = {time[k].item()!r} and time[{k - 1}] = {time[k - 1].item()!r} "
                         f"differ by less than {REL_TOL:g} relative, which fmpy takes for one instant: give an "
                         "event one time")


def _values(raw: np.ndarray | pa.Array, kind: str, what: str) -> np.ndarray:
    """The values of one column as the dtype of ``kind``, checked to fit it (module docstring); CSV
    cells (Arrow strings) are parsed first (Real, Integer, Enumeration: numbers; Boolean: true/false/1/0
    in any case; surrounding blanks ignored except in String cells)."""
    if isinstance(raw, pa.Array):
        raw = _parse_cells(raw, kind, what)
    if kind == "String":
        if raw.dtype.kind not in "OU":
            raise ValueError(f"{what}: String values must be text (got dtype {raw.dtype})")
        text = csv_text.strings(raw.astype(object), what)
        nul = np.flatnonzero(pc.match_substring(text, "\x00").to_numpy(zero_copy_only=False))
        if nul.size:
            raise ValueError(f"{what}: row {int(nul[0])} holds a NUL character (an FMI string ends there)")
        return raw.astype(object)
    if raw.dtype.kind not in ("biuf" if kind == "Boolean" else "iuf"):
        raise ValueError(f"{what}: {kind} values must be numbers (got dtype {raw.dtype})")
    if kind == "Boolean":
        bad = np.flatnonzero((raw != 0) & (raw != 1))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{what}: row {k}: {raw[k].item()!r} is not a Boolean (true/false or 1/0)")
        return raw.astype(bool)
    values = raw.astype(np.float64) if raw.dtype.kind == "f" else raw
    bad = np.flatnonzero(~np.isfinite(values)) if values.dtype.kind == "f" else np.zeros(0, int)
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{what}: row {k}: {values[k].item()!r} is not finite")
    if kind == "Real":
        return values.astype(np.float64)
    if values.dtype.kind == "f":
        bad = np.flatnonzero(values != np.round(values))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{what}: row {k}: {values[k].item()!r} is not an integer ({kind})")
    bad = np.flatnonzero((values < _INT32[0]) | (values > _INT32[1]))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{what}: row {k}: {values[k].item()!r} is outside the {kind} range "
                         f"[{_INT32[0]}, {_INT32[1]}] (int32)")
    return values.astype(np.int32)


def _parse_cells(cells: pa.Array, kind: str, what: str) -> np.ndarray:
    if kind == "String":
        return np.array(cells.to_pylist(), dtype=object)
    text = pc.utf8_trim_whitespace(cells)
    if kind == "Boolean":
        lower = pc.utf8_lower(text)
        known = pc.is_in(lower, pa.array(["true", "false", "1", "0"]))
        if not pc.all(known).as_py():
            k = int(np.flatnonzero(~known.to_numpy(zero_copy_only=False))[0])
            raise ValueError(f"{what}: row {k}: {cells[k].as_py()!r} is not a Boolean (true/false or 1/0)")
        values: np.ndarray = pc.is_in(lower, pa.array(["true", "1"])).to_numpy(zero_copy_only=False)
        return values
    try:
        values = pc.cast(text, pa.float64()).to_numpy(zero_copy_only=False)
        return values
    except pa.ArrowException:
        ok = [_is_number(s) for s in text.to_pylist()]  # only on the failure path: find the cell
        k = ok.index(False)
        raise ValueError(f"{what}: row {k}: {cells[k].as_py()!r} is not a number ({kind})") from None


def _is_number(text: str) -> bool:
    try:
        pc.cast(pa.array([text]), pa.float64())
        return True
    except pa.ArrowException:
        return False
