"""One compilation of a kernel at a time across processes that share a cache folder.

The workers of a local cluster (and a `reproduce all` panel's process beside them) start
their first chunks at the same moment with the same kernels: each process traced and
compiled the same program (~10-20 s on a 2-core CPU) before any of them had written it
to the persistent compilation cache. With this lock the first process compiles and
writes, the others wait and then read the cache (~0.5 s).

`held(path)` is an exclusive advisory lock on the file `path` (`fcntl.flock`, released by
the kernel when the holder exits or dies). A process waits at most `WAIT_S` for it, then
goes on without it (a compilation that hangs elsewhere must not hang this one), and
where locks are not available (no `fcntl`, a read-only folder) it goes on at once: the
lock only saves work, it never decides a result.
"""

from __future__ import annotations

import contextlib
import os
import time

from .. import _ledger

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; every process compiles its own
    fcntl = None

#: the longest wait for another process's compilation, s
WAIT_S = 600.0
_POLL_S = 0.05


@contextlib.contextmanager
def held(path: str):
    """Hold the lock of `path` for the body (see the module docstring). The seconds
    spent waiting for it are charged to the ledger as "compile" (they wait for another
    process's compilation)."""
    if fcntl is None:
        yield
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        yield
        return
    try:
        t0 = time.monotonic()
        deadline = t0 + WAIT_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                if time.monotonic() > deadline:
                    break
                time.sleep(_POLL_S)
        waited = time.monotonic() - t0
        if waited > _POLL_S:
            _ledger.charge("compile", waited)
        yield  # the lock is released with the descriptor
    finally:
        os.close(fd)
