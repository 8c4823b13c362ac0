"""The result table of a study written to its output file (``--out``): CSV or Parquet, by
the file's suffix."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from generator.errors import SpacegenError
from generator.fileio import OutputTransaction, transaction

OUTPUT_FORMATS = ("csv", "parquet")


def check_output_path(path: str | Path, option: str = "--out") -> str:
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in OUTPUT_FORMATS:
        raise SpacegenError(f"{path}: {option} must end with .csv or .parquet")
    return suffix


def write_table(table: pa.Table, path: str | Path, inputs=(), tx: OutputTransaction | None = None) -> None:
    """``table`` as CSV (floats as %.17g, as ``spacegen simulate`` writes them) or as
    Parquet (by the suffix), replacing ``path`` in one rename; staged in ``tx`` when given
    (it then replaces ``path`` with the transaction's other outputs)."""
    if tx is None:
        with transaction(inputs) as own:
            write_table(table, path, tx=own)
        return
    if check_output_path(path) == "parquet":
        with tx.open(path, "the results") as fh:
            fh.flush()
            pq.write_table(table, fh.buffer)
        return
    with tx.open(path, "the results") as fh:
        fh.write(",".join(table.column_names) + "\n")
        for batch in table.to_batches(max_chunksize=10_000):
            cols = [_csv_cells(batch.column(k)) for k in range(batch.num_columns)]
            fh.writelines(",".join(row) + "\n" for row in zip(*cols))


def _csv_cells(col: pa.Array) -> list[str]:
    t = col.type
    vals = col.to_pylist()
    if pa.types.is_floating(t):
        return ["" if v is None else "%.17g" % v for v in vals]
    if pa.types.is_boolean(t):
        return ["" if v is None else "true" if v else "false" for v in vals]
    if pa.types.is_integer(t):
        return ["" if v is None else str(v) for v in vals]
    return ["" if v is None else _quoted(str(v)) for v in vals]


def _quoted(text: str) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([text])
    return buf.getvalue()
