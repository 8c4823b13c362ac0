"""The Dask cluster a study runs on: a client of a given scheduler or of a new LocalCluster
(:func:`open_client`), the checks of the cluster's options, and the scheduler's dashboard.

A LocalCluster's workers ignore SIGINT (:mod:`generator.studies.local_worker`): on a Ctrl-C
the client's process closes the cluster, quietly, so that the study's one line saying it was
interrupted is the last word.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal

from generator.errors import SpacegenError

WORKER_PRELOAD = "generator.studies.local_worker"
"""The preload of the LocalCluster's worker processes: they ignore SIGINT."""
CONNECT_TIMEOUT = "10s"
"""How long a client tries to reach --scheduler (``$SPACEGEN_CONNECT_TIMEOUT`` overrides it)."""
MAX_CONNECT_TIMEOUT = 86400.0
"""The longest ``$SPACEGEN_CONNECT_TIMEOUT`` taken, in seconds."""


def check_cluster(chunk: int | None = None, workers: int | None = None, scheduler: str | None = None) -> None:
    """A SpacegenError for a ``chunk`` or a number of ``workers`` below 1, or for ``workers``
    given with a ``scheduler``; :func:`~generator.studies.runner.run` and :func:`open_client`
    check it, a command before its work starts."""
    if chunk is not None and int(chunk) < 1:
        raise SpacegenError(f"--chunk {chunk}: at least 1 point per chunk")
    if workers is not None and scheduler is not None:
        raise SpacegenError("--workers and --scheduler: give one (the workers of a scheduler are started with it)")
    if workers is not None and workers < 1:
        raise SpacegenError(f"--workers {workers}: at least 1")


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


def _dashboard_possible() -> bool:
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None


def dashboard(client) -> str | None:
    """The dashboard address of the client's scheduler, when it serves one (it needs bokeh
    where the scheduler runs)."""
    with contextlib.suppress(Exception):
        if ("dashboard" in client.scheduler_info().get("services", {})
                and client.run_on_scheduler(_dashboard_possible)):
            return client.dashboard_link
    return None
