"""Sharding of stacked lanes over the devices JAX sees (several host devices, or GPUs):
`lane_sharding` over devices the user asked for (or GPUs); `package_devices`,
`put_lanes` and `inline_everywhere` for the shard-mapped kernels on the CPU devices the
package makes, which run only where no LAPACK call can hit jaxlib's deadlock."""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .. import _config
from . import exported as _exported
from .lapack_guard import runs_inline

#: the partition of a lane-stacked array (lanes first) over `lanes_mesh`
LANES = PartitionSpec("devices")


def lane_sharding(n_lanes: int):
    """(place, padded): `place` puts a lane-stacked array on all devices, sharded along
    its first axis, after padding it with copies of its lane 0 to `padded` lanes (n_lanes
    rounded up to a multiple of the device count); (None, n_lanes) with a single device,
    and with the CPU devices the package made (one a core: unguarded, a vmapped batch of
    factorisations on two CPU devices at once can deadlock; the shard-mapped kernels use
    them where `inline_everywhere` allows)."""
    devices = jax.devices()
    if devices[0].platform == "cpu" and not _config.cpu_devices_chosen_by_user():
        return None, n_lanes
    if len(devices) < 2:
        return None, n_lanes
    n_dev = len(devices)
    padded = padded_lanes(n_lanes, n_dev)
    return (lambda a: put_lanes(a, n_dev, padded)), padded


def lanes_mode() -> str:
    """How the kernels run the lanes of a stacked batch: "map", one after the other in a
    `lax.map`, on a CPU; "vmap", vectorised, elsewhere (GPUs).

    On a CPU a vmapped batch of small factorisations costs about what its lanes cost one
    by one, and every lane also runs the branches that only some lanes take (a batched
    `while_loop` becomes selects). Measured on the 16-scene steady batch (2 cores): the
    same run time, and 6-10 s less tracing and compilation of a first call, since the
    mapped program is the single lane's in a loop (the figures are in
    benchmarks/README.md)."""
    return "map" if jax.default_backend() == "cpu" else "vmap"


def padded_lanes(n_lanes: int, n_devices: int) -> int:
    """n_lanes rounded up to a multiple of n_devices."""
    return -(-n_lanes // n_devices) * n_devices


def package_devices(n_lanes: int) -> int:
    """How many of the CPU devices the package made (one a core, `_config`) a batch of
    `n_lanes` lanes may be shared over by shard-mapped kernels: min(devices, lanes), or 1
    when the devices are the user's choice (see `lane_sharding`), not CPUs, or one."""
    devices = jax.devices()
    if devices[0].platform != "cpu" or _config.cpu_devices_chosen_by_user():
        return 1
    return max(1, min(len(devices), n_lanes))


@functools.lru_cache(maxsize=8)
def lanes_mesh(n_devices: int) -> Mesh:
    """The mesh of the first `n_devices` devices, its axis named "devices"."""
    return Mesh(np.array(jax.devices()[:n_devices]), ("devices",))


def shard_lanes(fn, n_devices: int, in_specs):
    """`fn` shard-mapped over `lanes_mesh(n_devices)`: each device runs it on its share
    of the lanes. `in_specs`: per argument `LANES` (lane-stacked) or `PartitionSpec()`
    (the same on every device); the outputs are lane-stacked. The lanes are independent,
    so nothing is checked across devices (`check_vma=False`)."""
    return jax.shard_map(
        fn, mesh=lanes_mesh(n_devices), in_specs=in_specs, out_specs=LANES, check_vma=False
    )


def guarded_call(tag: str, key_args, kern, args):
    """A thunk running the shard-mapped `kern(*args)` through its stored export
    (`exported.load`, `tag` naming the device count), or None where a LAPACK call of it
    could block two CPU devices: read from the stored module (`Entry.runs_inline`, no
    tracing in a fresh process), or, with exports off, from a lowering
    (`inline_everywhere`)."""
    entry = _exported.load(tag, key_args, lambda: (kern, args))
    if entry is None:
        return (lambda: kern(*args)) if inline_everywhere(kern, args) else None
    return (lambda: entry.call(*args)) if entry.runs_inline else None


def put_lanes(a, n_devices: int, padded: int | None = None):
    """`a` (an array or a pytree of arrays, lanes first) padded with copies of its lane 0
    to `padded` lanes and sharded along its first axis over `lanes_mesh(n_devices)`, in
    one transfer."""

    def pad(x):
        x = np.asarray(x)
        if padded is not None and padded > x.shape[0]:
            x = np.concatenate([x, np.repeat(x[:1], padded - x.shape[0], 0)])
        return x

    sharding = NamedSharding(lanes_mesh(n_devices), LANES)
    return jax.device_put(jax.tree.map(pad, a), sharding)


def inline_everywhere(*kernels_and_args) -> bool:
    """Whether jitted kernels, each lowered for its arguments (pairs `kernel, args`; the
    arguments' shapes and dtypes count), keep every LAPACK call inline (`lapack_guard`),
    so that they can run on several CPU devices at once without the jaxlib deadlock.
    Cached by kernel and shapes: a kernel is lowered once for the check."""
    key = []
    for kern, args in zip(kernels_and_args[::2], kernels_and_args[1::2], strict=True):
        leaves, tree = jax.tree.flatten(args)
        key.append((kern, tree, tuple((np.shape(a), _dtype(a).str) for a in leaves)))
    return _inline(tuple(key))


def _dtype(a) -> np.dtype:
    return np.dtype(a.dtype) if hasattr(a, "dtype") else np.asarray(a).dtype


@functools.lru_cache(maxsize=64)
def _inline(key) -> bool:
    text = ""
    for kern, tree, shapes in key:
        args = jax.tree.unflatten(tree, [jax.ShapeDtypeStruct(s, np.dtype(d)) for s, d in shapes])
        text += kern.lower(*args).as_text()
    return runs_inline(text)
