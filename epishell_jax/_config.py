"""JAX configuration: float64, the persistent compilation cache, one XLA:CPU flag, and
one CPU device per core.

The only module that reads or sets environment variables. `configure()` runs when the
package is imported and does not import JAX: it sets the variables JAX reads when it is
imported (JAX_ENABLE_X64, JAX_COMPILATION_CACHE_DIR, ...), and updates `jax.config`
directly only when JAX is imported already. So `epishell --help` answers without JAX."""

from __future__ import annotations

import os
import sys
import warnings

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

    if _jax_devices_made():
        warnings.warn(
            "epishell_jax was imported after JAX initialised its backends, so it could not "
            f"set XLA_FLAGS={CPU_DEADLOCK_FLAG}; batched solves on CPU may deadlock. Import "
            "epishell_jax first or set the flag yourself.",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    os.environ["XLA_FLAGS"] = (flags + " " + CPU_DEADLOCK_FLAG).strip()


# jaxlib's CPU LAPACK kernels (the QR, LU and triangular solves of every kernel here) call
# the OpenBLAS that scipy bundles. Our matrices are tiny (6 x 6 to ~60 x 60 blocks), and
# OpenBLAS's worker threads busy-wait between calls: alone they made a step ~25 % slower,
# and two processes on a 2-core machine (two pytest workers, two runs side by side)
# starved each other's spinning threads, a nematic run 7.9 s -> 245 s each. That library
# runs single-threaded unless OPENBLAS_NUM_THREADS says otherwise. numpy's own OpenBLAS
# (another library) is left as it is.
#: where scipy's wheels put that library, relative to the scipy package folder
_SCIPY_OPENBLAS = (
    os.path.join("..", "scipy.libs", "libscipy_openblas*.so*"),  # Linux
    os.path.join(".dylibs", "libscipy_openblas*.dylib"),  # macOS
)


def _single_threaded_scipy_blas() -> None:
    if "OPENBLAS_NUM_THREADS" in os.environ:
        return  # the user chose
    import ctypes
    import glob
    import importlib.util

    try:
        spec = importlib.util.find_spec("scipy")
    except (ImportError, ValueError):
        return
    if spec is None:
        return
    for pkg in spec.submodule_search_locations or []:
        for pattern in _SCIPY_OPENBLAS:
            for path in glob.glob(os.path.join(pkg, pattern)):
                try:  # the handle of the library scipy (and so jaxlib) uses: loaded once
                    ctypes.CDLL(path).scipy_openblas_set_num_threads(1)
                except (OSError, AttributeError):  # another build: leave it
                    pass


# A CPU program runs on one core (the small factorisations of every kernel here run
# inline on its thread), so a stacked batch of `evolve` uses the other cores only as
# further CPU devices, each running its share of the lanes. JAX makes one CPU device
# unless told otherwise; the package asks for one a core (at most 8) when neither
# JAX_NUM_CPU_DEVICES nor XLA_FLAGS' device count says otherwise. Only batched `evolve`
# runs and stacked steady batches (>= 8 lanes) place lanes on the extra devices by
# themselves, and only when their kernel cannot hit the LAPACK deadlock
# (`_solver/lapack_guard.py`); every other computation stays on the first device unless
# the user chose the device count (`cpu_devices_chosen_by_user`).
MAX_AUTO_CPU_DEVICES = 8
_auto_cpu_devices = False


#: marks JAX_NUM_CPU_DEVICES as the package's own choice, for the processes it starts
_AUTO_MARK = "EPISHELL_JAX_AUTO_CPU_DEVICES"
_DEVICE_FLAG = "xla_force_host_platform_device_count"


def _one_cpu_device_a_core() -> None:
    global _auto_cpu_devices
    n_set = os.environ.get("JAX_NUM_CPU_DEVICES")
    if n_set is not None and os.environ.get(_AUTO_MARK) == n_set:
        # inherited from a parent process where the package set it: still the package's
        # choice, unless this process's XLA_FLAGS name a device count (JAX would take
        # JAX_NUM_CPU_DEVICES over them)
        if _DEVICE_FLAG in os.environ.get("XLA_FLAGS", ""):
            del os.environ["JAX_NUM_CPU_DEVICES"]
        else:
            _auto_cpu_devices = True
        return
    if n_set is not None or _DEVICE_FLAG in os.environ.get("XLA_FLAGS", ""):
        return  # the user chose
    if _jax_devices_made():
        return  # too late
    n = min(usable_cores(), MAX_AUTO_CPU_DEVICES)
    if n < 2:
        return
    jax = sys.modules.get("jax")
    if jax is not None:
        jax.config.update("jax_num_cpu_devices", n)
    else:
        os.environ["JAX_NUM_CPU_DEVICES"] = os.environ[_AUTO_MARK] = str(n)
    _auto_cpu_devices = True


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity; all cores where the system
    has no affinity, e.g. macOS)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS
        return max(1, os.cpu_count() or 1)


def _jax_devices_made() -> bool:
    """Whether JAX has made its devices (their number is then fixed)."""
    return bool(getattr(sys.modules.get("jax._src.xla_bridge"), "_backends", None))


def fit_cpu_devices_to_cores() -> None:
    """For a process pinned to fewer cores after the package chose its CPU devices (a
    local cluster's worker, `_distributed.pinning`): one device a core it may run on,
    while JAX has not made its devices yet (afterwards they stay)."""
    if not _auto_cpu_devices or _jax_devices_made():
        return
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # macOS: no pinning either
        return
    n = max(1, min(cores, MAX_AUTO_CPU_DEVICES))
    # in the environment too, marked as the package's: the worker's child processes
    # (a panel's computation) are pinned like it
    os.environ["JAX_NUM_CPU_DEVICES"] = os.environ[_AUTO_MARK] = str(n)
    jax = sys.modules.get("jax")
    if jax is not None:
        jax.config.update("jax_num_cpu_devices", n)


def cpu_devices_chosen_by_user() -> bool:
    """Whether the CPU devices JAX sees are the user's choice (not the package's one a
    core): only then do steady batches and diagrams shard their lanes over them without
    the LAPACK guard (`sharding.lane_sharding`)."""
    return not _auto_cpu_devices


def default_cache_dir() -> str:
    """The persistent compilation cache: EPISHELL_JAX_CACHE, else
    ~/.cache/epishell_jax/jax."""
    return os.environ.get("EPISHELL_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "epishell_jax", "jax"
    )


def export_enabled() -> bool:
    """Whether stored (exported) kernels are used: EPISHELL_JAX_EXPORT=0 turns them off."""
    return os.environ.get("EPISHELL_JAX_EXPORT", "1") != "0"


def xla_flags() -> str:
    return os.environ.get("XLA_FLAGS", "")


def configure(cache_dir: str | None = None) -> None:
    """Enable float64 and JAX's persistent compilation cache (`default_cache_dir()`); set the
    XLA:CPU flag above unless XLA_FLAGS names it; run scipy's OpenBLAS single-threaded
    unless OPENBLAS_NUM_THREADS is set; one CPU device a core (`_one_cpu_device_a_core`)."""
    _avoid_cpu_lapack_deadlock()
    _single_threaded_scipy_blas()
    _one_cpu_device_a_core()
    d = cache_dir or default_cache_dir()
    settings = {"jax_enable_x64": True}
    try:
        os.makedirs(d, exist_ok=True)
        settings.update(
            jax_compilation_cache_dir=d,
            jax_persistent_cache_min_compile_time_secs=0.5,
            jax_persistent_cache_min_entry_size_bytes=0,
        )
    except OSError:  # read-only home: run without the persistent cache
        pass
    jax = sys.modules.get("jax")
    for name, value in settings.items():
        if jax is not None:
            jax.config.update(name, value)
        else:  # read by JAX when it is imported
            os.environ[name.upper()] = str(int(value) if isinstance(value, bool) else value)
