"""CSV text of typed columns, written and read without a Python loop per row (pyarrow's C++ kernels).

The text of a cell by column type, what :mod:`.table` writes and reads back exactly:

* ``float64``: the shortest text that reads back to the same double (Arrow's shortest round-trip
  formatting, the digits of ``repr``), marked as a float: ``1.0`` is ``1.0`` (Arrow alone writes ``1``),
  ``-0.0`` is ``-0.0``, ``5e-324``, ``1.7976931348623157e+308``, ``nan``, ``inf``, ``-inf``; so a Real
  column is told from an Integer one by its text;
* ``int32``: the decimal integer;
* ``bool``: ``true`` / ``false``;
* ``str``: always in double quotes, a quote doubled (RFC 4180); commas, ``\\r`` and ``\\n`` stay inside
  the quotes.

A file is a header line of the column names (quoted only when a name needs it), one line per row (``\\n``
ends lines) and an optional final comment line ``# note``. A reader tells the note from a string value
that continues on a line starting with ``#`` by the number of quote characters before that line (even:
outside any quoted value).
"""
from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pcsv

#: Most rows formatted at once.
CHUNK_ROWS = 65536
#: Most cells formatted at once: a block's text and its copies stay within :data:`WRITE_BYTES`.
CHUNK_CELLS = 1 << 19
#: [B] Bound of the working memory of :func:`write` beyond the table itself, the address space
#: counted (the cells' text, offsets and joined lines in the kernels' arrays; 139 MB measured at
#: 2,001 columns under an address-space limit, where Arrow's allocator reserves no arena).
WRITE_BYTES = 320 * CHUNK_CELLS
#: The cells of a block when a write at :data:`CHUNK_CELLS` found no memory.
LOW_MEMORY_CELLS = CHUNK_CELLS // 64
_FLOAT_MARK = "[.en]"  # a '.', an exponent, 'inf' or 'nan': text Arrow gives a float that no integer has
_FIELD_END = re.compile(r"[,\r\n]")


def cell_text(values: np.ndarray, what: str) -> pa.Array:
    """The CSV cells of one column (``float64``, ``int32``, ``bool`` or ``str`` objects), as an Arrow
    string array; ``ValueError`` naming ``what`` for another dtype or a value that is not a ``str``."""
    kind = values.dtype
    if kind == np.float64:
        text = pc.cast(pa.array(values), pa.string())
        integral = np.flatnonzero(values == np.trunc(values))  # the only values Arrow may write as integers
        if not integral.size:
            return text
        candidates = text.take(integral)
        plain = integral[~pc.match_substring_regex(candidates, _FLOAT_MARK).to_numpy(zero_copy_only=False)]
        if not plain.size:
            return text
        mask = np.zeros(len(values), dtype=bool)
        mask[plain] = True
        return pc.replace_with_mask(text, pa.array(mask), pc.binary_join_element_wise(text.take(plain), ".0", ""))
    if kind == np.int32 or kind == np.bool_:
        return pc.cast(pa.array(values), pa.string())
    if kind.kind == "O":
        return pc.binary_join_element_wise('"', pc.replace_substring(strings(values, what), '"', '""'), '"', "")
    raise ValueError(f"{what}: dtype {kind} cannot be written (float64, int32, bool or str objects)")


def strings(values: np.ndarray, what: str) -> pa.Array:
    """The ``str`` objects ``values`` as an Arrow string array; ``ValueError`` naming ``what`` and the
    row for a value that is not a ``str`` (``None`` included) or cannot be UTF-8 (a lone surrogate)."""
    try:
        text = pa.array(values, type=pa.string(), from_pandas=False)
    except (pa.ArrowException, UnicodeError) as exc:
        raise ValueError(f"{what}: a value is not a text string ({first_line(exc)})") from None
    if text.null_count:
        row = int(np.flatnonzero(pc.is_null(text).to_numpy(zero_copy_only=False))[0])
        raise ValueError(f"{what}: row {row} is None, not a text string")
    return text


def header_line(names: Sequence[str]) -> str:
    """The header: the names joined by commas, each quoted only if it holds a comma, quote or line end."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(names)
    return out.getvalue()


def write(f: BinaryIO, names: Sequence[str], columns: Sequence[np.ndarray], note: str | None = None,
          what: str = "table", block_cells: int | None = None) -> None:
    """Write the header, the rows of ``columns`` (equal lengths) and ``note`` as a final comment line
    (line ends in it become spaces, so that it stays one line) to the binary file ``f``; errors name
    ``what`` and the field. The rows go in blocks of :func:`chunk_rows` rows, each formatted and joined
    by Arrow kernels, so that the text held at once is bounded by :data:`CHUNK_CELLS` cells whatever
    the number of columns (:data:`WRITE_BYTES`), or by ``block_cells`` if given."""
    f.write(header_line(names).encode())
    rows = len(columns[0]) if columns else 0
    step = chunk_rows(len(columns), CHUNK_CELLS if block_cells is None else block_cells)
    for start in range(0, rows, step):
        cells = [cell_text(c[start:start + step], f"{what}, field {name!r}")
                 for name, c in zip(names, columns, strict=True)]
        cells[-1] = pc.binary_join_element_wise(cells[-1], "\n", "")  # the line end on one column, not the line
        lines = pc.binary_join_element_wise(*cells, ",") if len(cells) > 1 else cells[0]
        del cells
        f.write(_text_bytes(lines))
    if note is not None:
        f.write(f"# {' '.join(note.splitlines())}\n".encode())


def chunk_rows(columns: int, cells: int) -> int:
    """Rows formatted at once for ``columns`` columns: at most :data:`CHUNK_ROWS` and ``cells``
    cells, at least one row."""
    return max(1, min(CHUNK_ROWS, cells // max(columns, 1)))


def _text_bytes(strings: pa.StringArray) -> memoryview:
    """The concatenated text of ``strings``: a slice of its data buffer, no copy per value."""
    offsets = np.frombuffer(strings.buffers()[1], dtype=np.int32)
    first, last = offsets[strings.offset], offsets[strings.offset + len(strings)]
    return memoryview(strings.buffers()[2])[first:last]


@dataclass(frozen=True)
class Cells:
    """A CSV file's text split into cells: the header ``names``, one Arrow string array per column,
    whether each cell of the first row was quoted (``None`` without rows) and the final comment."""

    names: list[str]
    columns: list[pa.Array]
    first_quoted: list[bool] | None
    note: str | None

    @property
    def rows(self) -> int:
        return len(self.columns[0]) if self.columns else 0


def read(path: Path, max_bytes: int, max_rows: int, what: str, max_columns: int | None = None) -> Cells:
    """The cells of the CSV file ``path``: at most ``max_bytes`` bytes, ``max_rows`` rows and
    ``max_columns`` columns (``None``: any; else ``ValueError`` naming ``what``, the size and the
    limit; the columns are counted from the header, before Arrow reads the rows, whose memory grows
    with the columns); UTF-8 (a byte-order mark is skipped); a header line, records with as many
    cells (quoted cells may hold commas, quotes as ``""`` and line ends, a record may be as long as
    the file; a record of another length is named by its number) and optionally one final ``#``
    comment line. Every malformed file is a one-line ``ValueError``."""
    try:
        with open(path, "rb") as f:  # at most one byte more than allowed: a growing or endless file stops there
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{what}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise ValueError(f"{what}: the file is larger than the limit of {max_bytes} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    text, note = _split_note(text)
    if not text.strip():
        raise ValueError(f"{what}: no header line (expected the column names, 'time' first)")
    names, _, end = _record(text, 0, what)
    if max_columns is not None and len(names) > max_columns:
        raise ValueError(f"{what}: the header has {len(names)} columns, more than the limit of {max_columns}")
    first_quoted = _record(text, end, what)[1] if end < len(text) else None
    body = text[end:].encode()
    if not body:
        return Cells(names, [pa.array([], pa.string()) for _ in names], None, note)
    generated = [f"c{i}" for i in range(len(names))]
    ragged: list[pcsv.InvalidRow] = []

    def refuse(row: pcsv.InvalidRow) -> str:
        ragged.append(row)
        return "error"

    try:
        table = pcsv.read_csv(io.BytesIO(body),
                              # one block: Arrow's blocks refuse a record longer than one block
                              read_options=pcsv.ReadOptions(column_names=generated, block_size=len(body)),
                              parse_options=pcsv.ParseOptions(newlines_in_values=True, invalid_row_handler=refuse),
                              convert_options=pcsv.ConvertOptions(
                                  column_types={g: pa.string() for g in generated}, null_values=[],
                                  strings_can_be_null=False, quoted_strings_can_be_null=False))
    except pa.ArrowException as exc:
        if ragged:
            row = ragged[0]
            raise ValueError(f"{what}: row {_row_number(body, row.text)} has {row.actual_columns} fields "
                             f"(the header has {row.expected_columns})") from None
        raise ValueError(f"{what}: {first_line(exc)}") from None
    if table.num_rows > max_rows:
        raise ValueError(f"{what}: {table.num_rows} rows, more than the limit of {max_rows}")
    return Cells(names, [table.column(g).combine_chunks() for g in generated], first_quoted, note)


def _row_number(body: bytes, text: str) -> int:
    """The number (1: the first) of the record of ``body`` whose text is ``text``: one more than the
    line ends before it outside quoted values (an even count of quotes before them)."""
    before = np.frombuffer(body[:max(body.find(text.encode()), 0)], dtype=np.uint8)
    ends = np.flatnonzero(before == ord("\n"))
    quotes = np.flatnonzero(before == ord('"'))
    return int(np.count_nonzero(np.searchsorted(quotes, ends) % 2 == 0)) + 1


def _split_note(text: str) -> tuple[str, str | None]:
    """``text`` without its final ``#`` comment line, and that comment (without ``#`` and one space)."""
    body = text[:-1] if text.endswith("\n") else text
    start = max(body.rfind("\n"), body.rfind("\r")) + 1
    if not body.startswith("#", start) or text.count('"', 0, start) % 2:
        return text, None
    comment = body[start + 1:]
    return text[:start], comment[1:] if comment.startswith(" ") else comment


def _record(text: str, i: int, what: str) -> tuple[list[str], list[bool], int]:
    """The cells of the record starting at ``text[i]``, whether each was quoted, and where the next
    record starts (RFC 4180; a loop over the cells of one record, used for the header and the first row)."""
    cells, quoted = [], []
    while True:
        if text.startswith('"', i):
            parts, j = [], i + 1
            while True:
                k = text.find('"', j)
                if k < 0:
                    raise ValueError(f"{what}: a quoted value is not closed (quote at character {i})")
                parts.append(text[j:k])
                if not text.startswith('"', k + 1):
                    break
                parts.append('"')
                j = k + 2
            cells.append("".join(parts))
            quoted.append(True)
            i = k + 1
        else:
            m = _FIELD_END.search(text, i)
            k = m.start() if m else len(text)
            cells.append(text[i:k])
            quoted.append(False)
            i = k
        if text.startswith(",", i):
            i += 1
            continue
        if i < len(text) and text[i] not in "\r\n":
            raise ValueError(f"{what}: text after a quoted value at character {i} (a quote inside a value "
                             "must be doubled)")
        return cells, quoted, i + (2 if text.startswith("\r\n", i) else 1 if i < len(text) else 0)


def first_line(exc: Exception, limit: int = 200) -> str:
    line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return line if len(line) <= limit else line[:limit] + "..."
