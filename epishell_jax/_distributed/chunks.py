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
    """Lanes per chunk when none is given: about two chunks per task slot of the cluster
    (so that a slot that finishes early takes another), at most 16 lanes (on a CPU a
    chunk's cost grows with its lanes; more lanes a chunk only pay on an accelerator)."""
    return max(1, min(16, math.ceil(n_lanes / (2 * max(1, slots)))))


def chunk_lanes(n_lanes: int, chunk_size: int) -> list[np.ndarray]:
    """The lane indices of each chunk: contiguous runs of `chunk_size` lanes (the last one
    shorter), sizes as equal as the count allows."""
    n_chunks = math.ceil(n_lanes / chunk_size)
    return [np.asarray(c) for c in np.array_split(np.arange(n_lanes), n_chunks)]


def padded_scenes(scenes, idx, width: int):
    """The stacked batch of `scenes[idx]`, padded with copies of its last lane to `width`
    lanes (every chunk one shape: one compiled kernel); the copies are cut off after."""
    from .._model.scene import stack_scenes

    sub = [scenes[i] for i in idx]
    return stack_scenes(sub + [sub[-1]] * (width - len(sub)))
