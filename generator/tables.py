"""Named numeric columns from CSV (header row, ``#`` comments) or NPZ files.

Shared by the readers of measured poses (:mod:`generator.analysis`) and of limb
motion (:mod:`generator.simulate`); every error names the file and, for CSV,
the line and column.
"""

from __future__ import annotations

import csv
import math
import re
import string
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from generator.errors import SpacegenError

_NUMBER = re.compile(r"[+-]?(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:e[+-]?[0-9]+)?|inf|infinity|nan)",
                     re.ASCII | re.IGNORECASE)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_PLAIN_BYTES = b"0123456789+-.eEnNaAiIfFtTyY,\t\n "
"""Rows of these characters only may go through numpy's parser: those of :data:`_NUMBER`,
commas, blanks and line ends (numpy also takes what :func:`parse_number` refuses, such as
other Unicode blanks)."""


def parse_number(text: str) -> float:
    """``text`` as a float, written in plain ASCII: an optional sign, decimal digits with an
    optional point and exponent (``-1.5``, ``.5``, ``2.``, ``1e-3``), or ``nan``, ``inf`` or
    ``infinity`` in any case; ASCII blanks around it are allowed.

    A ValueError for anything else, also for what Python's ``float`` takes besides: digit
    separators (``1_000``), non-ASCII digits and blanks (``１.５``, ``١٢``).  Whether NaN and the
    infinities are allowed is for the caller to decide.  The one number syntax of every
    file and option: CSV fields, ``--pose`` and ``--twist``, the number options.
    """
    s = text.strip(string.whitespace)
    if not _NUMBER.fullmatch(s):
        raise ValueError(f"not a number: {s!r}")
    return float(s)


def parse_integer(text: str) -> int:
    """``text`` as an int, in the syntax of :func:`parse_number` without point, exponent or words."""
    s = text.strip(string.whitespace)
    if not _INTEGER.fullmatch(s):
        raise ValueError(f"not a whole number: {s!r}")
    return int(s)


@dataclass(frozen=True)
class Table:
    """Columns in file order; ``lines`` are the CSV line numbers of the rows (None for NPZ)."""

    columns: dict[str, np.ndarray]
    lines: np.ndarray | None
    source: str
    header_line: int = 0

    def where(self, i: int) -> str:
        return f"line {int(self.lines[i])}" if self.lines is not None else f"row {i + 1}"


def read_table(path: str | Path, what: str = "data file") -> Table:
    """Read a CSV (header row, ``#`` comments) or NPZ file into named 1-D float columns.

    Numbers are in the syntax of :func:`parse_number`; empty CSV fields read as NaN; what
    may be NaN or infinite is decided by the caller.
    """
    src = str(path)
    p = Path(path)
    if not p.exists():
        raise SpacegenError(f"{src}: no such file")
    if p.is_dir():
        raise SpacegenError(f"{src}: is a directory, not a {what}")
    if p.suffix.lower() == ".npz":
        return _read_npz(p, src)
    return _read_csv(p, src)


def _read_npz(p: Path, src: str) -> Table:
    import zipfile

    columns: dict[str, np.ndarray] = {}
    if not zipfile.is_zipfile(p):
        raise SpacegenError(f"{src}: not an NPZ file (numpy.savez writes a zip archive of named arrays)")
    try:
        data = np.load(p, allow_pickle=False)
        if not hasattr(data, "files"):
            raise SpacegenError(f"{src}: a single array, not an NPZ archive of named arrays")
        with data:
            for name in data.files:
                a = data[name]
                if a.ndim != 1 or a.dtype.kind not in "iuf":
                    raise SpacegenError(f"{src}: array {name!r} must be a 1-D array of real numbers "
                                        f"(integer or float, not complex or boolean), has shape "
                                        f"{a.shape} and dtype {a.dtype}")
                columns[name] = a.astype(float)
    except SpacegenError:
        raise
    except Exception as err:
        raise SpacegenError(f"{src}: not a readable NPZ file "
                            f"({type(err).__name__}: {err})") from None
    lengths = {len(a) for a in columns.values()}
    if len(lengths) > 1:
        raise SpacegenError(f"{src}: the arrays have different lengths {sorted(lengths)}")
    return Table(columns, None, src)


def blank_or_comment(fields: list[str]) -> bool:
    return not fields or all(not f.strip() for f in fields) or fields[0].lstrip().startswith("#")


def _read_csv(p: Path, src: str) -> Table:
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise SpacegenError(f"{src}: cannot read ({err})") from None
    lines = text.splitlines()
    header, header_line = None, 0
    try:
        for lineno, fields in enumerate(csv.reader(lines), start=1):
            if not blank_or_comment(fields):
                header, header_line = _check_header(fields, src, lineno), lineno
                break
    except csv.Error as err:
        raise SpacegenError(f"{src}: malformed CSV ({err})") from None
    if header is None:
        raise SpacegenError(f"{src}: empty file, expected a header row")
    fast = _fast_rows(lines, header_line, len(header))
    data, numbers = fast if fast is not None else _checked_rows(lines, header, header_line, src)
    return Table({h: data[:, j] for j, h in enumerate(header)}, numbers, src, header_line)


def _check_header(fields: list[str], src: str, lineno: int) -> list[str]:
    header = [f.strip() for f in fields]
    if any(not h for h in header):
        raise SpacegenError(f"{src}: line {lineno}: empty column name in the header")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise SpacegenError(f"{src}: line {lineno}: duplicate columns {', '.join(dup)}")
    return header


def _fast_rows(lines: list[str], header_line: int, ncols: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The rows after the header through numpy's C parser, or None when the plain
    reader is needed (quotes, empty fields, any character :func:`parse_number` has no use
    for, anything numpy refuses): that reader gives the same numbers where both succeed,
    and the messages that name the line."""
    numbers = [n for n, line in enumerate(lines[header_line:], start=header_line + 1)
               if (t := line.strip()) and t[0] != "#" and t.replace(",", "").strip()]
    if not numbers:
        return None
    body = [lines[n - 1] for n in numbers]
    text = "\n".join(body)
    if not text.isascii() or text.encode("ascii").translate(None, _PLAIN_BYTES):
        return None
    try:
        data = np.loadtxt(body, delimiter=",", comments=None, dtype=float, ndmin=2)
    except ValueError:
        return None
    if data.shape != (len(body), ncols):
        return None
    return data, np.array(numbers)


def _checked_rows(lines: list[str], header: list[str], header_line: int,
                  src: str) -> tuple[np.ndarray, np.ndarray]:
    """The rows after the header field by field; empty fields read as NaN, and
    every other problem is an error that names the line and the column."""
    rows: list[list[float]] = []
    numbers: list[int] = []
    try:
        reader = csv.reader(lines[header_line:])
        for lineno, fields in enumerate(reader, start=header_line + 1):
            if blank_or_comment(fields):
                continue
            if len(fields) != len(header):
                raise SpacegenError(f"{src}: line {lineno}: {len(fields)} fields, "
                                    f"the header has {len(header)}")
            row = []
            for name, f in zip(header, fields):
                if not f.strip(string.whitespace):
                    row.append(math.nan)
                    continue
                try:
                    row.append(parse_number(f))
                except ValueError as err:
                    raise SpacegenError(f"{src}: line {lineno}, column {name}: {err}") from None
            rows.append(row)
            numbers.append(lineno)
    except csv.Error as err:
        raise SpacegenError(f"{src}: malformed CSV ({err})") from None
    return np.array(rows, dtype=float).reshape(len(rows), len(header)), np.array(numbers)
