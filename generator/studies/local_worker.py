"""The preload of the worker processes of :func:`generator.studies.cluster.open_client`'s
LocalCluster: they ignore SIGINT.  A Ctrl-C on the terminal reaches the whole process
group; the client's process stops the study and closes the cluster, so a worker that
died of the signal on its own would only print its traceback and make the scheduler
report it lost."""

import signal


def dask_setup(worker) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
