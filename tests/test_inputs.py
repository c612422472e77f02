"""Time-table inputs (``cosim.inputs``, issue 12 item 6): the values applied at the communication
points agree bit for bit with fmpy's own ``Input.interpolate(..., after_event=True)`` on many tables
(derandomized property test), hand-computed cases, and every refusal of a bad table in one line."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from fmpy.simulation import Input
from hypothesis import example, given
from hypothesis import strategies as st

from ballscrew_cosim.cosim.fmi.inputs import MAX_ROWS, InputTable

from .properties import examples

TYPES = {"a.x": "Real", "a.y": "Real", "b.n": "Integer", "b.on": "Boolean", "b.e": "Enumeration",
         "b.s": "String"}


def _table(rows, fields=("a.x",)):
    dtype = [("time", "f8")] + [(f, {"Real": "f8", "Integer": "i4", "Enumeration": "i4", "Boolean": "?",
                                     "String": "O"}[TYPES[f]]) for f in fields]
    return np.array(rows, dtype=dtype)


def _fmpy(t, table, times, discrete):
    """fmpy's values (one row per time) for the 2-D table (variables x rows), flattened as its
    ``Input.apply`` does (a one-row table comes back whole)."""
    return np.array([Input.interpolate(time=float(x), t=t, table=table, discrete=discrete,
                                       after_event=True)[0].flatten() for x in times])


@st.composite
def _tables(draw):
    """Times on a coarse grid of 0.1 (so that the communication points k*h meet them only within
    rounding, like real tables), events (two rows at one time, also the first and the last), Real
    values with extremes and Integer values; a grid of times before, on and after the table."""
    n = draw(st.integers(1, 12))
    ticks = sorted(draw(st.lists(st.integers(-20, 40), min_size=n, max_size=n)))
    ticks = [k for i, k in enumerate(ticks) if i < 2 or not ticks[i - 2] == ticks[i - 1] == k]
    t = np.array(ticks, dtype=float) * 0.1
    real = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, -0.0, 5e-324, -1e300, 1e300]))
    x = np.array(draw(st.lists(real, min_size=len(t), max_size=len(t))))
    y = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=len(t), max_size=len(t))))
    m = np.array(draw(st.lists(st.integers(-2 ** 31, 2 ** 31 - 1), min_size=len(t), max_size=len(t))), dtype=np.int32)
    h = draw(st.sampled_from([0.1, 0.05, 0.3, 0.07, 1e-3]))
    t0 = draw(st.sampled_from([-2.5, -2.0, 0.0, 0.1]))
    k = np.arange(draw(st.integers(1, 8000)) if h == 1e-3 else 120)
    return t, x, y, m, t0 + k * h


@examples(300)
@given(_tables())
@example((np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 3.0]), np.zeros(3), np.arange(3, dtype=np.int32),
          np.array([-1.0, 0.0, 0.5, 1.0, 2.0])))  # an event at the first time: fmpy holds the first row
def test_values_agree_with_fmpy_bit_for_bit(case):
    t, x, y, m, times = case
    rows = list(zip(t, x, y, m, m != 0, strict=False))
    table = InputTable.read(np.array(rows, dtype=[("time", "f8"), ("a.x", "f8"), ("a.y", "f8"), ("b.n", "i4"),
                                                  ("b.on", "?")]), TYPES)
    linear = table.values_on(times, "linear")
    hold = table.values_on(times, "hold")
    reals = np.stack([x, y])
    expected_linear = _fmpy(t, reals, times, discrete=False)
    expected_hold = _fmpy(t, reals, times, discrete=True)
    expected_int = _fmpy(t, np.stack([m, (m != 0).astype(np.int32)]), times, discrete=True)
    for i, name in enumerate(("a.x", "a.y")):
        assert linear[name].dtype == np.float64
        assert np.array_equal(linear[name].view(np.uint64), expected_linear[:, i].view(np.uint64)), name
        assert np.array_equal(hold[name].view(np.uint64), expected_hold[:, i].view(np.uint64)), name
    for result in (linear, hold):
        assert result["b.n"].dtype == np.int32 and np.array_equal(result["b.n"], expected_int[:, 0])
        assert result["b.on"].dtype == np.bool_ and np.array_equal(result["b.on"], expected_int[:, 1] != 0)
    assert list(linear) == ["a.x", "a.y", "b.n", "b.on"]
    assert np.array_equal(table.values_on(times, "linear", held={"a.y"})["a.y"], hold["a.y"])


def test_hand_computed_values():
    table = InputTable.read(_table([(0.0, 0.0), (1.0, 10.0), (1.0, 20.0), (2.0, 30.0)]), TYPES)
    times = np.array([-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0])
    assert table.values_on(times)["a.x"].tolist() == [0.0, 0.0, 5.0, 20.0, 25.0, 30.0, 30.0]
    assert table.values_on(times, "hold")["a.x"].tolist() == [0.0, 0.0, 0.0, 20.0, 20.0, 30.0, 30.0]
    # 0.1 * 7 = 0.7000000000000001 meets the event at 0.7 (fmpy's relative 1e-9): the value after it
    steps = InputTable.read(_table([(0.0, 0, "off"), (0.7, 0, "off"), (0.7, 5, "on")], ("b.n", "b.s")), TYPES)
    grid = 0.1 * np.arange(10)
    values = steps.values_on(grid)
    assert values["b.n"].tolist() == [0] * 7 + [5] * 3 and values["b.n"].dtype == np.int32
    assert values["b.s"].tolist() == ["off"] * 7 + ["on"] * 3 and values["b.s"].dtype == object
    one = InputTable.read(_table([(0.5, 3.0)]), TYPES)
    assert one.values_on(np.array([0.0, 0.5, 9.0]))["a.x"].tolist() == [3.0, 3.0, 3.0]


def test_csv_table_with_every_type(tmp_path):
    path = tmp_path / "in.csv"
    path.write_text('time,a.x,b.n,b.on,b.e,b.s\n0, 1.5 ,3,true,1,"a, ""b"""\n1,2.5,4.0,FALSE,2,plain\n'
                    '# a final comment is ignored\n')
    table = InputTable.read(path, TYPES)
    assert table.columns == ("a.x", "b.n", "b.on", "b.e", "b.s")
    v = table.values_on(np.array([0.0, 0.5, 1.0]))
    assert v["a.x"].tolist() == [1.5, 2.0, 2.5] and v["b.n"].tolist() == [3, 3, 4]
    assert v["b.on"].tolist() == [True, True, False] and v["b.e"].dtype == np.int32
    assert v["b.s"].tolist() == ['a, "b"', 'a, "b"', "plain"]


@pytest.mark.parametrize("rows, fields, message", [
    ([], ("a.x",), r"no row \(at least one is needed\)"),
    ([(0.0, 1.0), (np.nan, 2.0)], ("a.x",), r"row 1: nan is not finite"),
    ([(1.0, 1.0), (0.5, 2.0)], ("a.x",), r"time\[1\] = 0.5 is before time\[0\] = 1.0"),
    ([(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)], ("a.x",), r"time 1.0 has three rows \(at most two"),
    ([(1.0, 1.0), (1.0 + 1e-12, 2.0)], ("a.x",), r"differ by less than 1e-09 relative"),
    ([(0.0, np.inf)], ("a.x",), r"column 'a.x': row 0: inf is not finite"),
    ([(0.0, 2.5)], ("b.n",), r"column 'b.n': row 0: 2.5 is not an integer \(Integer\)"),
    ([(0.0, 2.0 ** 31)], ("b.e",), r"2147483648.0 is outside the Enumeration range \[-2147483648, 2147483647\]"),
    ([(0.0, "a\x00b")], ("b.s",), r"row 0 holds a NUL character"),
])
def test_bad_tables_refused_in_one_line(rows, fields, message):
    dtype = [("time", "f8")] + [(f, "O" if TYPES[f] == "String" else "f8") for f in fields]
    with pytest.raises(ValueError, match=message):
        InputTable.read(np.array(rows, dtype=dtype), TYPES)


def test_bad_columns_and_csv_refused(tmp_path):
    with pytest.raises(ValueError, match=r"column 'x' is not of the form instance.variable"):
        InputTable.read(np.zeros(1, dtype=[("time", "f8"), ("x", "f8")]), TYPES)
    with pytest.raises(ValueError, match=r"column 'a.zz' is not a variable an input table can set"):
        InputTable.read(np.zeros(1, dtype=[("time", "f8"), ("a.zz", "f8")]), TYPES)
    with pytest.raises(ValueError, match=r"the first column must be 'time'"):
        InputTable.read(np.zeros(1, dtype=[("t", "f8"), ("a.x", "f8")]), TYPES)
    with pytest.raises(ValueError, match=r"type 'Float64' is not one of Real"):
        InputTable.read(np.zeros(1, dtype=[("time", "f8")]), {"a.x": "Float64"})
    path = tmp_path / "in.csv"
    path.write_text("time,a.x,a.x\n0,1,2\n")
    with pytest.raises(ValueError, match=r"column 'a.x' appears twice"):
        InputTable.read(path, TYPES)
    path.write_text("time,b.on\n0,yes\n")
    with pytest.raises(ValueError, match=r"row 0: 'yes' is not a Boolean \(true/false or 1/0\)"):
        InputTable.read(path, TYPES)
    path.write_text("time,a.x\n0,1\n1,one\n")
    with pytest.raises(ValueError, match=r"row 1: 'one' is not a number \(Real\)"):
        InputTable.read(path, TYPES)
    path.write_text("time,a.x\n" + "0,1\n" * 11)
    with pytest.raises(ValueError, match=r"11 rows, more than the limit of 10"):
        InputTable.read(path, TYPES, max_rows=10)
    with pytest.raises(ValueError, match=r"larger than the limit of 20 bytes"):
        InputTable.read(path, TYPES, max_bytes=20)
    big = np.zeros(MAX_ROWS + 1, dtype=[("time", "f8")])
    with pytest.raises(ValueError, match=rf"{MAX_ROWS + 1} rows, more than the limit of {MAX_ROWS}"):
        InputTable.read(big, TYPES)
    table = InputTable.read(np.zeros(1, dtype=[("time", "f8"), ("a.x", "f8")]), TYPES)
    with pytest.raises(ValueError, match=r"interpolation 'cubic' is not one of linear, hold"):
        table.values_on(np.zeros(1), "cubic")
    with pytest.raises(ValueError, match=r"expected a 1-D array of finite times"):
        table.values_on(np.array([np.nan]))


def test_csv_header_wider_than_the_variables_refused_before_arrow_reads(tmp_path, monkeypatch):
    """A one-row file of a million columns took 5.8 GB in Arrow before it was refused: the header's
    columns are counted first (at most 1 + the variables a column may set), Arrow is never called."""
    def no_arrow(*args, **kwargs):
        raise AssertionError("Arrow read the rows of a file whose header is over the limit")

    monkeypatch.setattr("pyarrow.csv.read_csv", no_arrow)
    path = tmp_path / "wide.csv"
    path.write_text("time," + ",".join(f"a.c{i}" for i in range(len(TYPES) + 1)) + "\n"
                    + "0," * (len(TYPES) + 1) + "0\n")
    limit = len(TYPES) + 1
    with pytest.raises(ValueError, match=rf"^input table '.*wide.csv': the header has {limit + 1} columns, more "
                                         rf"than the limit of {limit}$"):
        InputTable.read(path, TYPES)


def test_csv_row_and_quoted_cell_longer_than_arrows_block(tmp_path):
    """Arrow's default block of 1 MB refused a longer record ("straddling object straddles two block
    boundaries"): a 3 MB quoted String cell and a 2 MB Real row are read."""
    path = tmp_path / "long.csv"
    text = "x" * (3 << 20)
    path.write_text(f'time,b.s,a.x\n0,"{text}",1\n1,"",{"0" * (2 << 20)}2.5\n')
    table = InputTable.read(path, TYPES)
    assert table.data["b.s"].tolist() == [text, ""]
    assert table.data["a.x"].tolist() == [1.0, 2.5]


@pytest.mark.parametrize("times,k", [((-1e308, 1e308), 1), ((-1e308, -1e308, 1e308), 2)])
def test_times_further_apart_than_the_largest_double_refused_without_warnings(tmp_path, times, k):
    """fmpy's weights (t1 - t)/(t1 - t0) are x/inf there (a wrong value, no error), and numpy printed
    "RuntimeWarning: overflow" lines to stderr: refused in one line, no warning."""
    path = tmp_path / "wide_times.csv"
    path.write_text("time,a.x\n" + "".join(f"{t!r},{i}\n" for i, t in enumerate(times)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"time\[{k}\] - time\[{k - 1}\] = 1e\+308 - -1e\+308 is beyond the "
                                             r"largest double "
                                             r"1\.7976931348623157e\+308 \(the interpolation weights"):
            InputTable.read(path, TYPES)
