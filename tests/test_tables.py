"""The CSV/NPZ column reader (generator/tables.py): numpy's parser for plain files,
the field-by-field reader for the rest, the same numbers and line numbers from both."""

import warnings

import numpy as np
import pytest

from generator import tables
from generator.errors import SpacegenError


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def numbers(rng, n, k):
    return rng.standard_normal((n, k)) * 10.0 ** rng.integers(-8, 8, (n, k))


def test_plain_file_round_trips_exactly(tmp_path):
    data = numbers(np.random.default_rng(7), 200, 4)
    body = "\n".join(",".join(repr(float(x)) for x in row) for row in data)
    t = tables.read_table(write(tmp_path / "a.csv", "t,x,y,z\n" + body + "\n"))
    assert list(t.columns) == ["t", "x", "y", "z"]
    assert np.array_equal(np.column_stack(list(t.columns.values())), data)
    assert t.header_line == 1 and list(t.lines) == list(range(2, 202))


@pytest.mark.parametrize("odd", ["quotes", "empty field"])
def test_both_readers_agree_with_comments_and_blank_lines(tmp_path, odd):
    """Comments, blank and all-empty lines are skipped with their line numbers kept;
    a quoted value or an empty field (NaN) sends the file to the field-by-field reader,
    which must give the same numbers."""
    rows = ["1.5, 2", "# a comment", "", " , ,", "-3e2,\t4.25 ", "  # indented comment", "inf,-5"]
    expected = [[1.5, 2.0], [-300.0, 4.25], [np.inf, -5.0]]
    if odd == "quotes":
        rows.append('"7","8"')
        expected.append([7.0, 8.0])
    else:
        rows.append("7,")
        expected.append([7.0, np.nan])
    text = "# header follows\n\na,b\n" + "\n".join(rows) + "\n"
    t = tables.read_table(write(tmp_path / "b.csv", text))
    got = np.column_stack([t.columns["a"], t.columns["b"]])
    np.testing.assert_array_equal(got, np.array(expected))
    assert t.header_line == 3
    assert list(t.lines) == [4, 8, 10, 11]
    plain = tables.read_table(write(tmp_path / "c.csv", "\n".join(text.splitlines()[:-1]) + "\n"))
    np.testing.assert_array_equal(np.column_stack([plain.columns["a"], plain.columns["b"]]),
                                  np.array(expected[:-1]))
    assert list(plain.lines) == [4, 8, 10]
    assert tables._fast_rows(text.splitlines(), 3, 2) is None
    assert tables._fast_rows(text.splitlines()[:-1], 3, 2) is not None


@pytest.mark.parametrize("line, problem", [
    ("1,2,3", "line 3: 3 fields, the header has 2"),
    ("1", "line 3: 1 fields, the header has 2"),
    ("1,x", "line 3, column b: not a number: 'x'"),
    ("1,2 # note", "line 3, column b: not a number: '2 # note'"),
    ("0x10,1", "line 3, column a: not a number: '0x10'"),
])
def test_bad_rows_are_named_by_line_and_column(tmp_path, line, problem):
    path = write(tmp_path / "bad.csv", f"a,b\n1,2\n{line}\n4,5\n")
    with pytest.raises(SpacegenError) as err:
        tables.read_table(path)
    assert str(err.value) == f"{path}: {problem}"


@pytest.mark.parametrize("text, value", [
    ("1", 1.0), ("-2.5", -2.5), ("+.5", 0.5), ("3.", 3.0), ("1e3", 1000.0), ("-1.5E-3", -0.0015),
    (" \t7\t ", 7.0), ("inf", np.inf), ("-Infinity", -np.inf), ("NaN", np.nan), ("1e999", np.inf),
])
def test_numbers_are_plain_ascii_decimals(text, value):
    np.testing.assert_equal(tables.parse_number(text), value)


EXTRAS = ["0_1", "1_000.5", "１.５", "١٢", "٣", "1\xa0", "\u20031", "1e", ".", "e5", "--1", "1.5.2",
          "0x10", "1d5", "nan(1)", "in f", "infinit", "ｉｎｆ", "1 2", ""]


@pytest.mark.parametrize("text", EXTRAS)
def test_what_python_float_adds_is_not_a_number(text):
    with pytest.raises(ValueError):
        tables.parse_number(text)


def test_whole_numbers_are_plain_ascii_digits():
    assert [tables.parse_integer(s) for s in ("0", "-7", "+12", " 3 ")] == [0, -7, 12, 3]
    for text in ("1_0", "١٢", "１", "1.0", "1e2", "nan", ""):
        with pytest.raises(ValueError):
            tables.parse_integer(text)


@pytest.mark.parametrize("text", [s for s in EXTRAS if s.strip(" \t")])
def test_a_csv_field_with_python_float_extras_is_named(tmp_path, text):
    """Both readers refuse them: numpy's is not given a row the field-by-field one refuses."""
    path = tmp_path / "x.csv"
    path.write_text(f"a,b\n1,2\n1,{text}\n4,5\n", encoding="utf-8")
    with pytest.raises(SpacegenError) as err:
        tables.read_table(path)
    assert str(err.value) == f"{path}: line 3, column b: not a number: {text.strip(' ' + chr(9))!r}"


def test_numpy_reads_no_field_that_the_field_by_field_reader_refuses():
    """Random fields of the characters numpy's reader is given: where it reads one, the
    other reads the same number."""
    rng = np.random.default_rng(3)
    pieces = ["1", "23", ".", "e", "E", "-", "+", "0", " ", "\t", "nan", "inf", "inity", "INF", "N", "a",
              "i", "t", "y", "f"]
    read = 0
    for _ in range(3000):
        lines = ["a", "".join(rng.choice(pieces, rng.integers(1, 5)))]
        fast = tables._fast_rows(lines, 1, 1)
        if fast is not None:
            checked, _ = tables._checked_rows(lines, ["a"], 1, "x.csv")
            np.testing.assert_array_equal(fast[0], checked, err_msg=lines[1])
            read += 1
    assert read > 100


def test_header_only_gives_empty_columns(tmp_path):
    t = tables.read_table(write(tmp_path / "h.csv", "# only a header\na,b\n\n"))
    assert t.columns["a"].shape == (0,) and t.columns["b"].shape == (0,)


@pytest.mark.parametrize("values, dtype", [
    (np.arange(6) * (1 + 0j), "complex128"),
    (np.arange(6) + 0.5j, "complex128"),
    (np.arange(6, dtype=np.complex64), "complex64"),
    (np.arange(6) % 2 == 0, "bool"),
])
def test_npz_refuses_complex_and_boolean_arrays(tmp_path, values, dtype):
    path = tmp_path / "c.npz"
    np.savez(path, t=np.arange(6.0), x=values)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SpacegenError) as err:
            tables.read_table(path)
    assert str(err.value) == (f"{path}: array 'x' must be a 1-D array of real numbers (integer or "
                              f"float, not complex or boolean), has shape (6,) and dtype {dtype}")


def test_npz_reads_integer_and_float_arrays_exactly(tmp_path):
    path = tmp_path / "n.npz"
    ints = np.array([-2**53, -1, 0, 7, 2**53], dtype=np.int64)
    small = np.array([1, 2, 3, 4, 5], dtype=np.uint8)
    halves = np.array([0.5, 1.5, -2.25, 1e4, 65504], dtype=np.float16)
    np.savez(path, a=ints, b=small, c=halves)
    t = tables.read_table(path)
    assert [c.dtype for c in t.columns.values()] == [np.float64] * 3
    assert t.columns["a"].tolist() == [float(x) for x in ints.tolist()]
    assert t.columns["b"].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert t.columns["c"].tolist() == [0.5, 1.5, -2.25, 1e4, 65504.0]


def test_rows_of_an_npz_are_counted_from_one_as_csv_lines_are(tmp_path):
    path = tmp_path / "p.npz"
    np.savez(path, t=np.array([0.0, 0.01, 0.01]))
    table = tables.read_table(path)
    assert table.where(0) == "row 1" and table.where(2) == "row 3"
