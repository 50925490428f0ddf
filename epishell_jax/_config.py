"""JAX configuration: float64, the persistent compilation cache, and one XLA:CPU flag."""

from __future__ import annotations

import os
import warnings

import jax
from jax._src import xla_bridge

# XLA:CPU (jaxlib 0.10) can deadlock when two *batched* LAPACK custom calls (LU, SVD, ...)
# of one program are started concurrently: each runs on a worker of the intra-op pool and
# blocks in jaxlib's ParallelBatchMap waiting for sub-tasks queued on that same pool; with
# as many such calls as pool threads (two on a 2-core machine) nothing is left to run
# them, and the process sits at 0 % CPU for ever (native stacks: both tf_XLAEigen threads
# in lapack_dgetrf_ffi / lapack_dgesdd_ffi -> ParallelBatchMap -> BlockingCounter::Wait).
# The vmapped continuation and dynamics kernels contain such pairs. Disabling the
# concurrency-optimised thunk scheduler makes XLA run them one after the other;
# tests/test_xla_deadlock.py reproduces the hang in a subprocess and checks the flag.
CPU_DEADLOCK_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def _avoid_cpu_lapack_deadlock() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_enable_concurrency_optimized_scheduler" in flags:
        return  # the user chose

    if getattr(xla_bridge, "_backends", None):
        warnings.warn(
            "epishell_jax was imported after JAX initialised its backends, so it could not "
            f"set XLA_FLAGS={CPU_DEADLOCK_FLAG}; batched solves on CPU may deadlock. Import "
            "epishell_jax first or set the flag yourself.",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = (flags + " " + CPU_DEADLOCK_FLAG).strip()


def configure(cache_dir: str | None = None) -> None:
    """Enable float64 and JAX's persistent compilation cache (EPISHELL_JAX_CACHE or
    ~/.cache/epishell_jax/jax); set the XLA:CPU flag above unless XLA_FLAGS names it."""
    _avoid_cpu_lapack_deadlock()
    jax.config.update("jax_enable_x64", True)
    d = (
        cache_dir
        or os.environ.get("EPISHELL_JAX_CACHE")
        or os.path.join(os.path.expanduser("~"), ".cache", "epishell_jax", "jax")
    )
    try:
        os.makedirs(d, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", d)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except OSError:  # read-only home: run without the persistent cache
        pass
