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
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import logging
import math
import os
import re
import shutil
import signal
import tempfile
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from generator import __version__
from generator.errors import SpacegenError
from generator.fileio import Data, OutputTransaction, atomic_open, transaction
from generator.studies.grid import Design

OUTPUT_FORMATS = ("csv", "parquet")
CHUNKS_TARGET = 100
"""How many chunks a study is cut into by default (fewer when it has fewer points)."""
MAX_CHUNK = 1000
WORKER_PRELOAD = "generator.studies.local_worker"
"""The preload of the LocalCluster's worker processes: they ignore SIGINT."""
CONNECT_TIMEOUT = "10s"
"""How long a client tries to reach --scheduler (``$SPACEGEN_CONNECT_TIMEOUT`` overrides it)."""
MAX_CONNECT_TIMEOUT = 86400.0
"""The longest ``$SPACEGEN_CONNECT_TIMEOUT`` taken, in seconds."""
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


def check_cluster(chunk: int | None = None, workers: int | None = None, scheduler: str | None = None) -> None:
    """A SpacegenError for a ``chunk`` or a number of ``workers`` below 1, or for ``workers``
    given with a ``scheduler``; :func:`run` and :func:`open_client` check it, a command
    before its work starts."""
    if chunk is not None and int(chunk) < 1:
        raise SpacegenError(f"--chunk {chunk}: at least 1 point per chunk")
    if workers is not None and scheduler is not None:
        raise SpacegenError("--workers and --scheduler: give one (the workers of a scheduler are started with it)")
    if workers is not None and workers < 1:
        raise SpacegenError(f"--workers {workers}: at least 1")


def study_key(definition: dict) -> str:
    """A short hash of a study's definition (JSON with sorted keys)."""
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------- the cluster

def _dashboard_possible() -> bool:
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None


def connect_timeout() -> float:
    """Seconds a client tries to reach --scheduler: ``$SPACEGEN_CONNECT_TIMEOUT`` (a Dask
    time such as ``30s`` or ``2min``, or seconds), else :data:`CONNECT_TIMEOUT`."""
    from dask.utils import parse_timedelta

    text = os.environ.get("SPACEGEN_CONNECT_TIMEOUT", "").strip() or CONNECT_TIMEOUT
    seconds = None
    if re.fullmatch(r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)? *[a-zA-Z]*", text):
        try:
            seconds = parse_timedelta(text, default="seconds")
        except (KeyError, ValueError, TypeError, OverflowError):
            pass
    if seconds is None or not 0 < seconds <= MAX_CONNECT_TIMEOUT:
        raise SpacegenError(f"SPACEGEN_CONNECT_TIMEOUT={text!r}: not a time from 0 to a day"
                            " (seconds, or with a unit: 30s, 2m, 1h)")
    return float(seconds)


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client: of ``scheduler`` (``tcp://HOST:PORT``) when given, else of a new
    LocalCluster of ``workers`` processes (default: the number of cores) with one thread
    each.  The cluster is closed on leaving (its workers ignore SIGINT: on a Ctrl-C this
    process stops them), quietly when the block failed or was interrupted."""
    from distributed import Client, LocalCluster

    check_cluster(workers=workers, scheduler=scheduler)
    client = cluster = None
    failed = False
    logging.getLogger("tornado.application").addFilter(SYNC_CANCEL_NOISE)    # kept: the loop may log late
    try:
        if scheduler is not None:
            timeout = connect_timeout()
            try:
                client = Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError, TypeError) as err:
                raise SpacegenError(f"--scheduler {scheduler}: cannot connect"
                                    f" ({str(err).splitlines()[0] if str(err) else type(err).__name__})") from None
        else:
            import dask

            n = workers or os.cpu_count() or 1
            with _sigint_held():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR,
                                       preload=[*dask.config.get("distributed.worker.preload"), WORKER_PRELOAD])
            client = Client(cluster)
        yield client
    except BaseException:
        failed = True
        raise
    finally:
        with _distributed_quiet() if failed else contextlib.nullcontext():
            if client is not None:
                with contextlib.suppress(Exception):
                    client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()


class _SyncCancelNoise(logging.Filter):
    """Drops tornado's "Exception in callback" record for distributed's ``sync`` cancel: a
    Ctrl-C while the client waits on the scheduler makes ``sync`` schedule that cancel on the
    client's event loop, and when the loop is already closing it fails there, printing a
    traceback after the study has said it was interrupted.  Every other record passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args if isinstance(record.args, tuple) else ()
        func = getattr(args[0], "func", args[0]) if args else None
        return getattr(func, "__qualname__", "") != "sync.<locals>.cancel"


SYNC_CANCEL_NOISE = _SyncCancelNoise()


@contextlib.contextmanager
def _sigint_held():
    """SIGINT held back from this thread until the block ends (where the platform can): a
    Ctrl-C while a LocalCluster starts comes once it is there to be closed, and the
    threads it starts never take the signal from the main thread."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def _distributed_quiet():
    """No log lines from ``distributed`` in the block: a study that failed or was
    interrupted has said so in one line, and what the cluster reports while it is closed
    after that (the lost tasks and data of the workers it stops) is no news."""
    loggers = [log for name, log in logging.root.manager.loggerDict.items()
               if isinstance(log, logging.Logger) and not log.disabled
               and (name == "distributed" or name.startswith("distributed."))]
    for log in loggers:
        log.disabled = True
    try:
        yield
    finally:
        for log in loggers:
            log.disabled = False


def dashboard(client) -> str | None:
    """The dashboard address of the client's scheduler, when it serves one (it needs bokeh
    where the scheduler runs)."""
    with contextlib.suppress(Exception):
        if ("dashboard" in client.scheduler_info().get("services", {})
                and client.run_on_scheduler(_dashboard_possible)):
            return client.dashboard_link
    return None


# ---------------------------------------------------------------- the study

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


def parts_folder(out: str | Path, key: str) -> Path:
    """The part folder of a study writing ``out``: beside it, named by the study's key."""
    out = Path(out)
    return out.with_name(f"{out.name}.parts-{key}")


def _part(parts: Path, i: int) -> Path:
    return parts / f"chunk-{i:06d}.parquet"


def saved_chunks(parts: Path) -> int:
    """How many chunks the part folder holds."""
    return len(list(Path(parts).glob("chunk-*.parquet")))


def _remove_folders(parts: Path, made: list[Path]) -> None:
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


def _write_part(table: pa.Table, path: Path) -> None:
    with atomic_open(path, "a part file", binary=True) as fh:
        pq.write_table(table, fh, write_page_checksum=True)


def _part_ok(path: Path, rows: int) -> bool:
    """Whether the part file reads whole (every page, not only the footer) with ``rows`` rows."""
    if not path.is_file():
        return False
    try:
        return _read_part(path).num_rows == rows
    except (OSError, pa.ArrowException):
        return False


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
        todo = [i for i in range(nchunks) if not _part_ok(_part(parts, i), rows(i))]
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
            _remove_folders(parts, made)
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
            _write_part(table, _part(parts, i))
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


def combine(parts: Path, nchunks: int) -> pa.Table:
    """The part files 0..nchunks-1 as one table."""
    tables = []
    for i in range(nchunks):
        try:
            tables.append(_read_part(_part(parts, i)))
        except (OSError, pa.ArrowException) as err:
            raise SpacegenError(f"{_part(parts, i)}: cannot read the part file ({err}); run the same command"
                                " again to compute it again") from None
    return pa.concat_tables(tables, promote_options="permissive") if tables else pa.table({})


# ---------------------------------------------------------------- output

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
