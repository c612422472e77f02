"""Typed result tables (``cosim.results``, issue 12 items 1 and 9): CSV and parquet written and read
back with the same names, dtypes and values (derandomized property test with hostile strings and the
float extremes), the CSV text itself, the note, the size limits and the refusals; the run CSV of
``ballscrew run`` (``scenario.write_csv``, vectorized by the same writer) exact."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from ballscrew_cosim.cosim.files import csv_text
from ballscrew_cosim.cosim.files.table import read_table, read_table_and_note, write_table
from ballscrew_cosim.cosim.loop.scenario import COLUMNS, read_csv, write_csv

from .properties import examples

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([-0.0, 0.0, 1.0, 5e-324, -5e-324, 1.7976931348623157e308, 2.5e-5, 1e16]))
TEXT = st.one_of(st.text(), st.sampled_from(['', '"', '""', ',', '\n', '\r', '\r\n', '\n# not a note', '# x',
                                             ' padded ', 'true', '1.5', '12', 'nan', 'a\x00b', 'é✓']))
KINDS = {"f8": FLOATS, "i4": st.integers(-2 ** 31, 2 ** 31 - 1), "?": st.booleans(), "O": TEXT}


@st.composite
def _tables(draw):
    kinds = draw(st.lists(st.sampled_from(sorted(KINDS)), max_size=5))
    names = ["time"] + [f"i{j}.{n}" for j, n in enumerate(draw(st.lists(
        st.sampled_from(["v", "x[1,2]", 'q"uote', "der(y)", "sp ace"]), min_size=len(kinds), max_size=len(kinds))))]
    rows = draw(st.integers(0, 6))
    data = np.empty(rows, dtype=[(n, k) for n, k in zip(names, ["f8"] + kinds, strict=True)])
    for name, kind in zip(names, ["f8"] + kinds, strict=True):
        data[name] = draw(st.lists(KINDS[kind], min_size=rows, max_size=rows)) if rows else []
    note = draw(st.one_of(st.none(), st.text(), st.just('stopped: "x", y\nz')))
    return data, note


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype == np.float64:  # bit for bit (-0.0 and 5e-324 included), NaN as NaN
        nan = np.isnan(a)
        return np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.uint64), b[~nan].view(np.uint64))
    return a.tolist() == b.tolist()


@examples(200)
@given(_tables())
@example((np.array([(0.0, "a\n# b")], dtype=[("time", "f8"), ("i.s", "O")]), None))  # a value, not a note
def test_round_trip_csv_and_parquet(case):
    data, note = case
    with tempfile.TemporaryDirectory() as folder:
        for suffix in (".csv", ".parquet"):
            path = Path(folder) / f"table{suffix}"
            write_table(data, path, note)
            back, back_note = read_table_and_note(path)
            assert back.dtype.names == data.dtype.names
            for name in data.dtype.names:
                if suffix == ".parquet" or len(data):  # a CSV without rows has no types: float64
                    assert back.dtype[name] == data.dtype[name], (suffix, name)
                assert _same(data[name], back[name]), (suffix, name)
            assert back_note == (note if suffix == ".parquet" or note is None else " ".join(note.splitlines()))


def test_csv_text(tmp_path):
    data = np.array([(0.0, 1, True, 'a, "b"\nc'), (-0.0, -2, False, ""), (5e-324, 3, True, "x"),
                     (1.7976931348623157e308, 4, False, "y")],
                    dtype=[("time", "f8"), ("a.n", "i4"), ("a.on", "?"), ("a.s", "O")])
    path = tmp_path / "r.csv"
    write_table(data, path, "run stopped at t = 1")
    assert path.read_text() == ('time,a.n,a.on,a.s\n0.0,1,true,"a, ""b""\nc"\n-0.0,-2,false,""\n5e-324,3,true,"x"\n'
                                '1.7976931348623157e+308,4,false,"y"\n# run stopped at t = 1\n')
    write_table(np.zeros(0, dtype=data.dtype), path)
    assert path.read_text() == "time,a.n,a.on,a.s\n" and read_table(path).dtype.names == data.dtype.names


def test_refusals_in_one_line(tmp_path):
    data = np.zeros(2, dtype=[("time", "f8"), ("a.x", "f8")])
    with pytest.raises(ValueError, match=r"the extension must be .csv or .parquet"):
        write_table(data, tmp_path / "r.txt")
    with pytest.raises(ValueError, match=r"field 'a.x' has dtype int64 \(float64, int32, bool or str objects\)"):
        write_table(np.zeros(1, dtype=[("time", "f8"), ("a.x", "i8")]), tmp_path / "r.csv")
    with pytest.raises(ValueError, match=r"the first field must be 'time' of float64"):
        write_table(np.zeros(1, dtype=[("t", "f8")]), tmp_path / "r.csv")
    strings = np.array([(0.0, None)], dtype=[("time", "f8"), ("a.s", "O")])
    for suffix in (".csv", ".parquet"):
        with pytest.raises(ValueError, match=r"field 'a.s'.*row 0 is None, not a text string"):
            write_table(strings, tmp_path / f"s{suffix}")
        assert not (tmp_path / f"s{suffix}").exists()
    for suffix in (".csv", ".parquet"):
        path = tmp_path / f"r{suffix}"
        write_table(data, path)
        with pytest.raises(ValueError, match=r"the limit of 10 bytes|more than the limit of 10$"):
            read_table(path, max_bytes=10)
        with pytest.raises(ValueError, match=r"2 rows, more than the limit of 1$"):
            read_table(path, max_rows=1)
    path = tmp_path / "r.csv"
    path.write_text("time,a.n\n0,1\n1,2.5\n")
    with pytest.raises(ValueError, match=r"column 'a.n': a value is not of the type of its first row, i4"):
        read_table(path)
    path.write_text("time,a.n\n0,1\n1,2\n3,4\n")
    with pytest.raises(ValueError, match=r"3 rows, more than the limit of 2"):
        read_table(path, max_rows=2)
    path.write_text('time,a.s\n0,"open\n')
    with pytest.raises(ValueError, match=r"a quoted value is not closed"):
        read_table(path)
    path.write_bytes(b"time\n\xff\n")
    with pytest.raises(ValueError, match=r"not UTF-8 text"):
        read_table(path)
    for suffix in (".csv", ".parquet"):
        with pytest.raises(ValueError, match=r"cannot be read \(No such file or directory\)"):
            read_table(tmp_path / f"missing{suffix}")
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(ValueError, match=r"not a readable parquet file"):
        read_table(tmp_path / "bad.parquet")


def test_rows_written_in_chunks_equal_one_block(tmp_path, monkeypatch):
    data = np.zeros(10, dtype=[("time", "f8"), ("a.s", "O")])
    data["time"], data["a.s"] = np.arange(10) / 3, [f'v"{i}\n' for i in range(10)]
    write_table(data, tmp_path / "one.csv")
    monkeypatch.setattr(csv_text, "CHUNK_ROWS", 3)
    write_table(data, tmp_path / "chunks.csv")
    assert (tmp_path / "one.csv").read_bytes() == (tmp_path / "chunks.csv").read_bytes()


def test_run_csv_keeps_every_value_exactly(tmp_path):
    """``ballscrew run``'s CSV (``scenario.write_csv``, header ``name [unit]``): every value read back
    bit for bit by ``read_csv``, float extremes included; ``sticking`` written as an integer."""
    rows = np.zeros(6, dtype=[(name, "f8") for name, _ in COLUMNS])
    extremes = [-0.0, 5e-324, 1.7976931348623157e308, -2.5e-5, 1 / 3, 1e16]
    for name, _ in COLUMNS:
        rows[name] = [1.0, 0.0, 1.0, 0.0, 1.0, 1.0] if name == "sticking" else extremes
    path = tmp_path / "run.csv"
    write_csv(rows, path, "run stopped")
    back = read_csv(path)
    assert all(np.array_equal(back[n].view(np.uint64), rows[n].view(np.uint64)) for n, _ in COLUMNS)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(f"{n} [{u}]" for n, u in COLUMNS) and lines[-1] == "# run stopped"
    assert lines[1].split(",")[[n for n, _ in COLUMNS].index("sticking")] == "1"
