"""Sharding of stacked lanes over the devices JAX sees (several host devices, or GPUs)."""

from __future__ import annotations

import math

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .. import _config


def lane_sharding(n_lanes: int):
    """(place, padded): `place` puts a lane-stacked array on all devices, sharded along
    its first axis, after padding it with copies of its lane 0 to `padded` lanes (n_lanes
    rounded up to a multiple of the device count); (None, n_lanes) with a single device,
    and with the CPU devices the package made (one a core, for `evolve`'s batches: a
    vmapped batch of factorisations on two CPU devices at once can deadlock, see
    `lapack_guard`)."""
    devices = jax.devices()
    if devices[0].platform == "cpu" and not _config.cpu_devices_chosen_by_user():
        return None, n_lanes
    if len(devices) < 2:
        return None, n_lanes

    sharding = NamedSharding(Mesh(np.array(devices), ("lanes",)), PartitionSpec("lanes"))
    padded = int(math.ceil(n_lanes / len(devices)) * len(devices))

    def place(a):
        a = np.asarray(a)
        a = np.concatenate([a, np.repeat(a[:1], padded - a.shape[0], 0)])
        return jax.device_put(a, sharding)

    return place, padded
