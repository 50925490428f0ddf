"""Where a computation's time goes: a process-wide ledger of seconds by kind, read
around a computation (`reproduce` does so for each panel).

- "compile": tracing, lowering and XLA compilation (and persistent-cache retrieval),
  from JAX's own monitoring events, and the wait for another process compiling the
  same kernel (`_solver.compile_lock`);
- "corrector", "events", "start", "remesh": the continuation driver's kernel calls,
  by what the lanes in the call were doing (a step along the branch; locating a
  fold, neck, self-contact or branch point; the first point or a branch switch; a
  point re-converged on moved nodes or more segments), each call's compile time taken
  out; a call carrying lanes in several phases is shared out by lane count;
- "driver": the driver's host work between its kernel calls (requests, decisions,
  remeshing, rows).

A chunk computed on a Dask worker brings its worker's seconds back with it; the client
charges them as `worker_` kinds (`worker_compile`, `worker_corrector`, ...): worker
seconds, which add up to more than the wall time when workers run in parallel, and are
not part of the client's own.

The seconds outside all of these (drawing, files, dynamics, single solves) are the
caller's: `reproduce` reports them as the rest of a panel's time."""

from __future__ import annotations

import collections
import threading

#: seconds by kind since the process started (see the module docstring)
SECONDS: collections.Counter = collections.Counter()
_LOCK = threading.Lock()
_installed = False
#: JAX's monitoring events that make up "compile"
_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
    "/jax/compilation_cache/cache_retrieval_time_sec",
)
#: the prefix of the kinds charged from the workers of a Dask cluster
WORKER = "worker_"
#: the driver's phases (its requests' first field) -> ledger kinds
PHASE_KIND = {
    "step": "corrector",
    "search": "events",
    "init": "start",
    "switch": "start",
    "remesh": "remesh",
}


def charge(kind: str, seconds: float) -> None:
    with _LOCK:
        SECONDS[kind] += seconds


def _on_event(name: str, seconds: float, **_) -> None:
    if name in _COMPILE_EVENTS:
        charge("compile", seconds)


def install() -> None:
    """Listen to JAX's compile events (once a process; JAX imported here)."""
    global _installed
    if _installed:
        return
    import jax

    jax.monitoring.register_event_duration_secs_listener(_on_event)
    _installed = True


def snapshot() -> dict:
    install()
    with _LOCK:
        return dict(SECONDS)


def since(before: dict, digits: int | None = 1) -> dict:
    """The seconds by kind charged since `before` (a `snapshot()`), rounded to `digits`
    decimals (None: not rounded)."""
    now = snapshot()
    d = {k: v - before.get(k, 0.0) for k, v in now.items() if v > before.get(k, 0.0)}
    return d if digits is None else {k: round(v, digits) for k, v in d.items()}
