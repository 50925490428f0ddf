"""One core a worker process of a local cluster (Linux): the `OneCore` worker plugin."""

from __future__ import annotations

import os

from distributed.diagnostics.plugin import WorkerPlugin

from .. import _config


def pin_process(core: int) -> None:
    """Pin every thread of this process (and so the threads it starts later) to `core`,
    and give it one CPU device (the package's one a core, for the core it has now)."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), {core})
        except OSError:  # a thread that ended meanwhile
            pass
    _config.fit_cpu_devices_to_cores()


class OneCore(WorkerPlugin):
    """A Dask worker plugin: worker `name` k of a local cluster runs on core k (mod the
    cores). Unpinned, one worker's XLA:CPU and LAPACK thread pools take ~1.35 cores, and
    two workers on two cores got in each other's way: a 32-lane diagram on 2 workers was
    1.31x one process, pinned 1.83x (`benchmarks/distributed.py`). A plugin, so that a
    worker restarted after a loss is pinned again."""

    name = "epishell-one-core"

    def __init__(self, cores):
        self.cores = list(cores)

    def setup(self, worker) -> None:
        try:
            k = int(worker.name)
        except (TypeError, ValueError):
            k = abs(hash(worker.name))
        pin_process(self.cores[k % len(self.cores)])
