"""Tables on disk, CSV or Parquet by the suffix: :func:`write_table` and :func:`read_table`, the one
writer and reader of every result (run, simulate, sweep, paper).

A table is a structured array whose fields are ``float64`` (Real), ``int32`` (Integer, Enumeration),
``bool`` (Boolean) or ``object`` holding ``str`` (String); by default its first field is ``time``.

* CSV (``.csv``): a header of the names (``name [unit]`` for a name given a unit) and the text of
  :mod:`.csv_text`. :func:`read_table` tells the types from the first row's text (a quoted cell:
  String; ``true``/``false``: Boolean; an integer: Integer; else Real), so a CSV without rows reads
  back with every column ``float64`` (the text has no type then; Parquet keeps them).
* Parquet (``.parquet``): the Arrow types ``double``, ``int32``, ``bool``, ``string``; a unit is the
  field's metadata ``unit``.

``note`` (e.g. why a run stopped) is the final comment line ``# note`` of a CSV, and the key ``note``
of a Parquet file's metadata. Both are written whole or not at all (:func:`~.atomic.replacing`), with
no Python loop per row.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from . import csv_text
from .atomic import replacing
from .values import INTEGER

SUFFIXES = (".csv", ".parquet")
#: Largest file :func:`read_table` reads [B], and most rows.
MAX_BYTES = 1 << 30
MAX_ROWS = 50_000_000
_ARROW: dict[np.dtype, pa.DataType] = {np.dtype("f8"): pa.float64(), np.dtype("i4"): pa.int32(),
                                        np.dtype("?"): pa.bool_(), np.dtype("O"): pa.string()}
_NOTE, _UNIT = b"note", b"unit"


def write_table(data: np.ndarray | Mapping[str, np.ndarray], path: Path, note: str | None = None, *,
                units: Mapping[str, str] | None = None, first: str | None = "time") -> None:
    """Write ``data`` (a structured array, or columns by name) to ``path`` (``.csv`` or ``.parquet``),
    with ``note`` and the ``units`` of some fields; ``ValueError`` (one line) for another suffix, a
    first field other than ``first`` of ``float64`` (``None``: any), or a field dtype other than
    ``f8``, ``i4``, ``?`` and ``O`` (of ``str``). A CSV whose text blocks find no memory is written
    again in blocks of :data:`~.csv_text.LOW_MEMORY_CELLS` cells."""
    path = Path(path)
    what = f"table {str(path)!r}"
    columns = {name: data[name] for name in data.dtype.names or ()} if isinstance(data, np.ndarray) else data
    _check(columns, path, first)
    units = units or {}
    names = list(columns)
    with replacing(path) as temporary:
        if path.suffix == ".csv":
            header = [f"{name} [{units[name]}]" if name in units else name for name in names]
            with open(temporary, "wb") as f:
                try:
                    csv_text.write(f, header, list(columns.values()), note, what)
                except MemoryError:
                    f.seek(0)
                    f.truncate()
                    csv_text.write(f, header, list(columns.values()), note, what, csv_text.LOW_MEMORY_CELLS)
            return
        arrays = [csv_text.strings(c, f"{what}, field {n!r}") if c.dtype == object
                  else pa.array(c, type=_ARROW[c.dtype]) for n, c in columns.items()]
        fields = [pa.field(n, a.type, metadata={_UNIT: units[n].encode()} if n in units else None)
                  for n, a in zip(names, arrays, strict=True)]
        schema = pa.schema(fields, metadata=None if note is None else {_NOTE: note.encode()})
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), temporary)


def read_table(path: Path, max_bytes: int = MAX_BYTES, max_rows: int = MAX_ROWS, *,
               first: str | None = "time", units: bool = False) -> np.ndarray:
    """The structured array :func:`write_table` wrote to ``path`` (same names, dtypes and values;
    a CSV without rows: every column ``float64``); ``units``: a CSV header's ``name [unit]`` read as
    ``name``. ``ValueError`` (one line naming the file and the limit) for a file over ``max_bytes``
    bytes or ``max_rows`` rows, a first column other than ``first``, or a malformed file."""
    return read_table_and_note(path, max_bytes, max_rows, first=first, units=units)[0]


def read_table_and_note(path: Path, max_bytes: int = MAX_BYTES, max_rows: int = MAX_ROWS, *,
                        first: str | None = "time", units: bool = False) -> tuple[np.ndarray, str | None]:
    """:func:`read_table` and the file's note (``None`` if it has none)."""
    path = Path(path)
    what = f"table {str(path)!r}"
    if path.suffix not in SUFFIXES:
        raise ValueError(f"{what}: the extension must be {' or '.join(SUFFIXES)}")
    if path.suffix == ".parquet":
        return _read_parquet(path, max_bytes, max_rows, what, first)
    cells = csv_text.read(path, max_bytes, max_rows, what)
    names = [name.split(" [", 1)[0] if units else name for name in cells.names]
    if first is not None and names[:1] != [first]:
        raise ValueError(f"{what}: the first column must be {first!r} (got {names[:1]})")
    if len(set(names)) < len(names):
        raise ValueError(f"{what}: a column name appears twice")
    kinds = (["f8"] * len(names) if cells.first_quoted is None else
             [_kind(c[0].as_py(), quoted) for c, quoted in zip(cells.columns, cells.first_quoted, strict=True)])
    out = np.empty(cells.rows, dtype=[(name, kind) for name, kind in zip(names, kinds, strict=True)])
    for name, kind, text in zip(names, kinds, cells.columns, strict=True):
        out[name] = _parse(text, kind, f"{what}, column {name!r}")
    return out, cells.note


def _check(columns: Mapping[str, np.ndarray], path: Path, first: str | None) -> None:
    what = f"table {str(path)!r}"
    if path.suffix not in SUFFIXES:
        raise ValueError(f"{what}: the extension must be {' or '.join(SUFFIXES)}")
    names = list(columns)
    if not names or first is not None and (names[0] != first or columns[first].dtype != np.float64):
        got = ", ".join(f"{n}: {c.dtype}" for n, c in list(columns.items())[:3])
        raise ValueError(f"{what}: the first field must be {first!r} of float64 (got {got or 'no field'})")
    lengths = {len(c) for c in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"{what}: the columns have different lengths ({', '.join(map(str, sorted(lengths)))})")
    for name, column in columns.items():
        if column.dtype not in _ARROW:
            raise ValueError(f"{what}: field {name!r} has dtype {column.dtype} (float64, int32, bool or str objects)")


def _kind(first: str, quoted: bool) -> str:
    """The dtype of a CSV column from the text of its first cell (module docstring)."""
    if quoted:
        return "O"
    if first in ("true", "false"):
        return "?"
    return "i4" if INTEGER.fullmatch(first) else "f8"


def _parse(text: pa.Array, kind: str, what: str) -> np.ndarray:
    """The values of one column's cells as ``kind``; ``ValueError`` naming the first cell that is not one."""
    if kind == "O":
        return np.array(text.to_pylist(), dtype=object)
    try:
        values: np.ndarray = pc.cast(text, _ARROW[np.dtype(kind)]).to_numpy(zero_copy_only=False)
        return values
    except pa.ArrowException as exc:
        raise ValueError(f"{what}: a value is not of the type of its first row, {kind} "
                         f"({csv_text.first_line(exc)})") from None


def _read_parquet(path: Path, max_bytes: int, max_rows: int, what: str,
                  first: str | None) -> tuple[np.ndarray, str | None]:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"{what}: cannot be read ({exc.strerror or exc})") from None
    if size > max_bytes:
        raise ValueError(f"{what}: {size} bytes, more than the limit of {max_bytes}")
    try:
        file = pq.ParquetFile(path)
        if file.metadata.num_rows > max_rows:
            raise ValueError(f"{what}: {file.metadata.num_rows} rows, more than the limit of {max_rows}")
        table = file.read()
    except pa.ArrowException as exc:
        raise ValueError(f"{what}: not a readable parquet file ({csv_text.first_line(exc)})") from None
    dtypes: dict[pa.DataType, np.dtype] = {arrow: dtype for dtype, arrow in _ARROW.items()}
    fields: list[tuple[str, np.dtype]] = []
    for field in table.schema:
        if field.type not in dtypes:
            raise ValueError(f"{what}: column {field.name!r} has type {field.type} (double, int32, bool or string)")
        fields.append((field.name, dtypes[field.type]))
    if not fields or first is not None and fields[0] != (first, np.dtype("f8")):
        raise ValueError(f"{what}: the first column must be {first!r} of type double")
    out = np.empty(table.num_rows, dtype=fields)
    for (name, dtype), column in zip(fields, table.columns, strict=True):
        if column.null_count:
            raise ValueError(f"{what}: column {name!r} has missing values")
        out[name] = (np.array(column.to_pylist(), dtype=object) if dtype.kind == "O"
                     else column.to_numpy())
    note = (table.schema.metadata or {}).get(_NOTE)
    return out, note.decode() if note is not None else None
