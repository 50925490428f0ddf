"""The `client=` argument (a `dask.distributed.Client`), checked before any computation,
and the clusters the command line starts or reaches (`--workers`, `--scheduler`)."""

from __future__ import annotations

import os

from .._options import positive_int

INSTALL = "pip install 'epishell_jax[distributed]'"
#: the command line's help of --scheduler and --workers
SCHEDULER_HELP = "run on the Dask cluster of this scheduler (e.g. tcp://host:8786)"
WORKERS_HELP = "run on a local Dask cluster of N worker processes"


def _client_class():
    try:
        from distributed import Client
    except ImportError as e:  # the extra is not installed
        raise ValueError(f"client: dask.distributed is not installed ({INSTALL})") from e
    return Client


def check_client(client):
    """`client` if it is a running `dask.distributed.Client` (None passes), else a
    ValueError naming the argument."""
    if client is None:
        return None
    Client = _client_class()
    if not isinstance(client, Client):
        raise ValueError(f"client must be a dask.distributed.Client, got {type(client).__name__}")
    if client.status != "running":
        raise ValueError(f"client: the client is not connected (status {client.status!r})")
    return client


def slots(client) -> int:
    """Tasks the cluster runs at once: the workers' threads, summed (at least 1)."""
    return max(1, sum(int(n) for n in client.nthreads().values()))


def connect(scheduler: str | None = None, workers: int | None = None, timeout: float = 10.0):
    """A client of the cluster at `scheduler` (an address such as tcp://host:8786), or of
    a new local cluster of `workers` processes (one thread each: one vmapped chunk a
    process, JAX's CPU kernels are single-threaded here); None when neither is given.
    Checked before anything is computed: `workers` >= 1, only one of the two, and the
    scheduler reachable within `timeout` seconds."""
    if scheduler is not None and workers is not None:
        raise ValueError("scheduler and workers: give one of them (an existing or a local cluster)")
    if workers is not None:
        positive_int("workers", workers)
    if scheduler is None and workers is None:
        return None
    Client = _client_class()
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ValueError(
                f"scheduler must be an address such as tcp://host:8786, got {scheduler!r}"
            )
        try:
            return Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as e:
            raise ValueError(f"scheduler: cannot reach {scheduler!r} ({e})") from e
    return local_client(workers)


def local_client(workers: int):
    """A client of a new local cluster of `workers` processes, one thread each, each
    process pinned to its own core (round robin over this process's cores)."""
    from distributed import Client, LocalCluster

    local = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    try:
        client = Client(local)
        client.started_cluster = local  # closed with the client by `cluster`
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if len(cores) > 1 and os.path.isdir("/proc/self/task"):
            from .pinning import OneCore

            client.register_plugin(OneCore(cores))
    except BaseException:
        local.close()
        raise
    return client


class cluster:
    """`with cluster(scheduler, workers) as client:` the client of `connect` (None when
    neither is given), closed at the end together with a local cluster it started."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        self.client = connect(scheduler, workers)

    def __enter__(self):
        return self.client

    def __exit__(self, *exc) -> None:
        if self.client is None:
            return
        local = getattr(self.client, "started_cluster", None)
        self.client.close()
        if local is not None:
            local.close()
