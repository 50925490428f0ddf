"""Keeping a long process below Linux's limit on memory mappings.

XLA:CPU compiles every fusion of a kernel as its own small module, each mapped as ~3
memory regions: a steady kernel adds ~2000 mappings to the process (measured: 146 ->
3419 for one solve on 8 steps). Linux caps a process at `vm.max_map_count` mappings
(65530 by default); past it LLVM's allocations fail ("LLVM compilation error: Cannot
allocate memory") and the process aborts or segfaults while serialising the next
executable. That took ~25-30 kernels in one process: a session of many meshes and
kinds (the slow error-control tests did it). `release_if_near_limit` drops the compiled
kernels this package and JAX hold once the process is past half the limit (they come
back from the persistent compilation cache when called again: measured 3405 -> 1406
mappings after a release)."""

from __future__ import annotations

import functools
import gc
import logging
import os

import jax

log = logging.getLogger("epishell_jax")

#: the share of vm.max_map_count past which compiled kernels are released
RELEASE_AT = 0.5


def _count() -> int | None:
    try:
        with open(f"/proc/{os.getpid()}/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return None


@functools.lru_cache(maxsize=1)
def _limit() -> int | None:
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return None


def release_if_near_limit() -> bool:
    """Release the compiled kernels (JAX's caches, this package's kernel caches and
    loaded exports) when the process holds more than RELEASE_AT of its allowed memory
    mappings; whether it did. Called before a kernel new to the process is made."""
    limit, count = _limit(), _count()
    if limit is None or count is None or count < RELEASE_AT * limit:
        return False
    from . import exported

    log.info("%d of %d memory mappings in use: releasing compiled kernels", count, limit)
    jax.clear_caches()
    exported._loaded.clear()
    for obj in gc.get_objects():
        if isinstance(obj, functools._lru_cache_wrapper) and obj is not _limit:
            if getattr(obj, "__module__", "").startswith("epishell_jax"):
                obj.cache_clear()
    gc.collect()
    return True
