"""Map a chunk function over the points of a :class:`~generator.studies.grid.Design` on
Dask, with every finished chunk saved as it arrives and only the missing chunks computed
when a study is run again.

The points are cut into chunks of ``chunk`` points; each chunk is one Dask task,
``task(shared, start, values) -> pyarrow.Table`` (one row per point).  ``shared`` is
scattered to the workers once.  A finished chunk is written to the part folder
(``chunk-000012.parquet``, through a temporary name) by the client as soon as it arrives;
the folder is named by a hash of the study's definition, so a second run of the same study
finds the chunks of the first and computes the others.  A worker lost in the middle of a
chunk is replaced by the scheduler, which runs the chunk again elsewhere.  At the end the
parts are combined into the output file in one rename, and the part folder is removed.
A run that fails or is interrupted before any chunk is saved removes the part folder it
made, so it leaves nothing behind.

The cluster is opened by :mod:`generator.studies.cluster`, the part folder kept by
:mod:`generator.studies.parts`, the output written by :mod:`generator.studies.table`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import shutil
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow as pa

from generator import __version__
from generator.errors import SpacegenError
from generator.fileio import Data, atomic_open, transaction
from generator.studies.cluster import check_cluster, open_client
from generator.studies.grid import Design
from generator.studies.parts import combine, part, part_ok, parts_folder, remove_folders, saved_chunks, write_part
from generator.studies.table import write_table

CHUNKS_TARGET = 100
"""How many chunks a study is cut into by default (fewer when it has fewer points)."""
MAX_CHUNK = 1000
RETRIES = 2
"""Times Dask runs a chunk again after it raised (a lost worker is handled apart: the
scheduler reschedules its chunks)."""
FETCHES = 5
"""Times the client asks again for a finished chunk whose worker was lost before the
result reached the client (the scheduler computes it again meanwhile)."""


def default_chunk(n: int) -> int:
    """Points per chunk when none is given: about :data:`CHUNKS_TARGET` chunks, at most
    :data:`MAX_CHUNK` points each (it depends on the design only, so a study keeps its
    part files whatever the number of workers)."""
    return max(1, min(MAX_CHUNK, math.ceil(n / CHUNKS_TARGET)))


def study_key(definition: dict) -> str:
    """A short hash of a study's definition (JSON with sorted keys)."""
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Outcome:
    """What :func:`run` did: the combined ``table`` (one row per point, in design order)."""

    table: pa.Table
    chunk: int
    """Points per chunk."""
    chunks: int
    computed: list[int] = field(default_factory=list)
    """The chunks computed in this run (the others came from the part folder)."""
    parts: Path | None = None

    @property
    def reused(self) -> int:
        return self.chunks - len(self.computed)



def run(task: Callable, shared, design: Design, *, definition: dict, out: str | Path | None = None,
        parts: str | Path | None = None, chunk: int | None = None, client=None,
        workers: int | None = None, scheduler: str | None = None,
        on_start: Callable[[int, int, int, Path], None] | None = None, on_client: Callable | None = None,
        on_chunk: Callable[[int, int], None] | None = None, inputs=(),
        also: Callable[[pa.Table], list[tuple[str | Path, Data, str]]] | None = None) -> Outcome:
    """Compute ``task`` over every chunk of ``design`` not already in the part folder.

    ``definition`` (JSON-able) is what the results depend on besides the design; its hash
    with the design and ``chunk`` names the part folder (default: beside ``out``; a
    temporary one when there is no ``out``).  With ``out`` (.csv or .parquet) the table is
    written there when complete and the part folder removed.  ``client`` is used as given,
    else one is opened (:func:`open_client`) when there is something to compute.  Hooks:
    ``on_start(chunks, saved chunks, saved rows, parts)`` before anything is submitted,
    ``on_client(client)`` once a client is open, ``on_chunk(i, rows)`` after chunk i is saved.
    ``inputs``: files the output may not replace.  ``also(table)``: more outputs
    ``(path, data, what)`` made from the table (a plot), written with ``out`` as one set:
    if any of them fails, ``out`` stays as it was and the saved chunks are kept.
    """
    n = design.size
    check_cluster(chunk)
    chunk = default_chunk(n) if chunk is None else int(chunk)
    nchunks = math.ceil(n / chunk)
    full = {"spacegen": __version__, "design": design.definition(), "chunk": chunk, "study": definition}
    key = study_key(full)
    temporary = parts is None and out is None
    if temporary:
        parts = Path(tempfile.mkdtemp(prefix="spacegen-study-"))
    elif parts is None:
        parts = parts_folder(out, key)
    else:
        parts = Path(parts) / key
    made = [] if temporary else [d for d in (parts, *parts.parents) if not d.exists()]
    try:
        parts.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SpacegenError(f"{parts}: cannot make the part folder ({err.strerror or err})") from None
    computed: list[int] = []
    try:
        info = parts / "study.json"
        if not info.exists():
            with atomic_open(info, "the study definition") as fh:
                json.dump(full, fh, indent=1, sort_keys=True)
        rows = lambda i: min(chunk, n - i * chunk)   # noqa: E731
        todo = [i for i in range(nchunks) if not part_ok(part(parts, i), rows(i))]
        if on_start is not None:
            on_start(nchunks, nchunks - len(todo), n - sum(rows(i) for i in todo), parts)
        if todo:
            with contextlib.ExitStack() as stack:
                if client is None:
                    client = stack.enter_context(open_client(workers, scheduler))
                if on_client is not None:
                    on_client(client)
                _compute(client, task, shared, design, chunk, todo, parts, key, computed, on_chunk)
        table = combine(parts, nchunks)
        if out is not None:
            with transaction(inputs) as tx:
                write_table(table, out, tx=tx)
                for path, data, what in (also(table) if also is not None else ()):
                    tx.add(path, data, what)
    except BaseException:
        if made and not saved_chunks(parts):
            remove_folders(parts, made)
        raise
    finally:
        if temporary:
            shutil.rmtree(parts, ignore_errors=True)
    if out is not None:
        shutil.rmtree(parts, ignore_errors=True)
    return Outcome(table, chunk, nchunks, computed, None if temporary or out is not None else parts)


def _compute(client, task, shared, design, chunk, todo, parts, key, computed, on_chunk) -> None:
    from distributed import as_completed

    shared_f = client.scatter(shared, broadcast=True, hash=False)
    # Each run's task keys are its own: a key cancelled by an interrupted run is still being
    # cancelled on the scheduler for a while, and a run that resubmitted it (the same study
    # resumed at once, or started by someone else on a shared scheduler) would see it cancelled.
    run = uuid.uuid4().hex[:8]
    futures = {}
    for i in todo:
        start = i * chunk
        fut = client.submit(task, shared_f, start, design.points(start, start + chunk), key=f"spacegen-{key}-{run}-{i}",
                            retries=RETRIES, pure=False)
        futures[fut.key] = (i, fut)
    fetches: dict[str, int] = {}
    try:
        done = as_completed([f for _, f in futures.values()])
        for fut in done:
            i = futures[fut.key][0]
            try:
                table = fut.result()
            except Exception as err:
                fetches[fut.key] = fetches.get(fut.key, 0) + 1
                if fut.status not in ("error", "cancelled") and fetches[fut.key] <= FETCHES:
                    done.add(fut)           # its worker died before the result came: computed again
                    continue
                first = (str(err).splitlines() or [""])[0]
                kept = (f"the {len(computed)} chunks finished in this run are kept in {parts}" if computed
                        else "no chunk was finished in this run")
                raise SpacegenError(f"chunk {i} failed on a worker ({type(err).__name__}: {first}); {kept}") from None
            write_part(table, part(parts, i))
            computed.append(i)
            del futures[fut.key]
            fut.release()
            if on_chunk is not None:
                on_chunk(i, table.num_rows)
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel([f for _, f in futures.values()])
        with contextlib.suppress(Exception):
            client.cancel([shared_f])


# ---------------------------------------------------------------- any function

@dataclass(frozen=True)
class _Mapped:
    fn: Callable
    names: tuple[str, ...]


def _apply(mapped: _Mapped, start: int, values: np.ndarray) -> pa.Table:
    """One chunk of :func:`run_study`: ``fn(point)`` for each point, as table rows."""
    rows = []
    for k, v in enumerate(values):
        point = {name: float(x) for name, x in zip(mapped.names, v)}
        result = mapped.fn(dict(point))
        if not isinstance(result, dict):
            raise TypeError(f"the study function returned {type(result).__name__}, not a dict of results")
        clash = sorted(set(result) & ({"point"} | set(point)))
        if clash:
            raise ValueError(f"the study function returned {clash[0]!r}, a name of the point's own columns")
        rows.append({"point": start + k, **point, **result})
    return pa.Table.from_pylist(rows)


def run_study(fn: Callable[[dict], dict], design: Design, *, key=None, out=None, parts=None,
              chunk: int | None = None, client=None, workers: int | None = None,
              scheduler: str | None = None, on_chunk=None) -> Outcome:
    """``fn(point) -> dict`` over every point of ``design`` on Dask: one row per point, the
    point's index (``point``), its values (one column per varied name) and ``fn``'s results.

    ``fn`` is pickled (cloudpickle) to the workers; a function of a script's ``__main__``
    travels by value.  ``key`` (anything JSON-able) is part of the study's hash beside the
    design and the function's name: change it when ``fn`` would give other results (its
    options), so that a re-run does not take the chunks of the earlier one.  ``out``,
    ``parts``, ``chunk``, ``client``, ``workers``, ``scheduler`` and ``on_chunk``: as
    :func:`run`.
    """
    if "point" in design.names:
        raise SpacegenError("point: a varied name may not be 'point', the column of the points' index")
    name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', type(fn).__name__)}"
    return run(_apply, _Mapped(fn, design.names), design, definition={"function": name, "key": key},
               out=out, parts=parts, chunk=chunk, client=client, workers=workers, scheduler=scheduler,
               on_chunk=on_chunk)
