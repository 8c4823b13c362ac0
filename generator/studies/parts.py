"""The part folder of a study: one Parquet file per finished chunk
(``chunk-000012.parquet``, written through a temporary name, its pages checksummed), beside
the output and named by the study's key, so that a study run again finds the chunks of the
first run; at the end the part files are combined into one table.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from generator.errors import SpacegenError
from generator.fileio import atomic_open


def parts_folder(out: str | Path, key: str) -> Path:
    """The part folder of a study writing ``out``: beside it, named by the study's key."""
    out = Path(out)
    return out.with_name(f"{out.name}.parts-{key}")


def part(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:06d}.parquet"


def saved_chunks(parts: Path) -> int:
    """How many chunks the part folder holds."""
    return len(list(Path(parts).glob("chunk-*.parquet")))


def remove_folders(parts: Path, made: list[Path]) -> None:
    """Undo the part folder of a run that saved no chunk: its study.json, then the folders
    ``made`` (innermost first) while they are empty."""
    with contextlib.suppress(OSError):
        (parts / "study.json").unlink(missing_ok=True)
        for folder in made:
            folder.rmdir()


def _read_part(path: Path) -> pa.Table:
    """A part file, its pages checked against the checksums they were written with: a
    damaged page fails to read instead of giving other numbers."""
    return pq.read_table(path, page_checksum_verification=True)


def write_part(table: pa.Table, path: Path) -> None:
    with atomic_open(path, "a part file", binary=True) as fh:
        pq.write_table(table, fh, write_page_checksum=True)


def part_ok(path: Path, rows: int) -> bool:
    """Whether the part file reads whole (every page, not only the footer) with ``rows`` rows."""
    if not path.is_file():
        return False
    try:
        return _read_part(path).num_rows == rows
    except (OSError, pa.ArrowException):
        return False


def combine(parts: Path, nchunks: int) -> pa.Table:
    """The part files 0..nchunks-1 as one table."""
    tables = []
    for i in range(nchunks):
        try:
            tables.append(_read_part(part(parts, i)))
        except (OSError, pa.ArrowException) as err:
            raise SpacegenError(f"{part(parts, i)}: cannot read the part file ({err}); run the same command"
                                " again to compute it again") from None
    return pa.concat_tables(tables, promote_options="permissive") if tables else pa.table({})
