"""How lanes are cut into chunks: each chunk is one vmapped computation on one worker.

A vmapped chunk costs about as much as its slowest lane times its lane count (every
lane is in every kernel call until the chunk ends), so chunks are contiguous in la:
neighbouring lanes have similar branches, similar step counts and meshes."""

from __future__ import annotations

import math

import numpy as np

from .._options import positive_int


def check_chunk_size(chunk_size) -> None:
    if chunk_size is not None:
        positive_int("chunk_size", chunk_size)


def default_chunk_size(n_lanes: int, slots: int) -> int:
    """Lanes per chunk when none is given: about four chunks per task slot of the cluster,
    at most 16 lanes. More chunks than slots balance the slots (a slot that finishes
    early takes the next chunk) and keep slow lanes from holding fast ones: on 2 workers
    a 16-lane free-volume diagram took 22.2 s in 2 chunks, 11.0 s in 4 and 7.0 s in 8;
    a balanced 32-lane one 1.94 s in 2, 1.95 s in 4 and 2.25 s in 8 (a kernel call costs
    ~3.5 ms + 4 ms a lane here, so narrow chunks pay the fixed part more often)."""
    return max(1, min(16, math.ceil(n_lanes / (4 * max(1, slots)))))


def chunk_lanes(n_lanes: int, chunk_size: int) -> list[np.ndarray]:
    """The lane indices of each chunk: ceil(n_lanes / chunk_size) contiguous runs of at
    most `chunk_size` lanes, their sizes as equal as the count allows (17 lanes in chunks
    of 16: 9 and 8)."""
    n_chunks = math.ceil(n_lanes / chunk_size)
    return [np.asarray(c) for c in np.array_split(np.arange(n_lanes), n_chunks)]


def plan_chunks(n_lanes: int, chunk_size: int | None, client) -> tuple[list[np.ndarray], int]:
    """The chunks' lane indices (`chunk_lanes`, `chunk_size` by default
    `default_chunk_size` for the client's task slots) and their common padded width."""
    from .client import slots

    if chunk_size is None:
        chunk_size = default_chunk_size(n_lanes, slots(client) if client else 1)
    plan = chunk_lanes(n_lanes, chunk_size)
    return plan, max(len(idx) for idx in plan)


def padded_scenes(scenes, idx, width: int):
    """The stacked batch of `scenes[idx]`, padded with copies of its last lane to `width`
    lanes (every chunk one shape: one compiled kernel); the copies are cut off after."""
    from .._model.scene import stack_scenes

    sub = [scenes[i] for i in idx]
    return stack_scenes(sub + [sub[-1]] * (width - len(sub)))
