"""`solve_steady(stacked, client=)`: a stacked batch cut into chunks of lanes, each
chunk one vmapped solve on a worker, the results joined into one batched `SteadyState`.

A stacked batch shares one mesh: the chunks that stopped refining on a coarser mesh than
the finest chunk are solved once more on it from their own solution (what the whole
batch does when one lane asks for more steps), so the joined state is the whole batch's
to Newton's convergence."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from .._model.scene import stack_scenes
from .chunks import padded_scenes, plan_chunks
from .run import Chunk, raise_failed, run_chunks
from .store import ChunkStore, digest


def take(state, idx):
    """The lanes `idx` of a batched SteadyState, as a batched SteadyState."""
    arrays, static = eqx.partition(state, eqx.is_array)
    arrays = jax.tree.map(lambda a: np.asarray(a)[idx], arrays)
    out = eqx.combine(arrays, static)
    return eqx.tree_at(lambda s: s.scene, out, stack_scenes([state.scene[i] for i in idx]))


def join(states, scene):
    """One batched SteadyState from batched ones on the same mesh, lanes in order."""
    parts = [eqx.partition(s, eqx.is_array) for s in states]
    arrays = jax.tree.map(
        lambda *a: np.concatenate([np.asarray(x) for x in a]), *[p[0] for p in parts]
    )
    out = eqx.combine(arrays, parts[0][1])
    return eqx.tree_at(lambda s: s.scene, out, scene)


def steady_chunk(scene, guess, kwargs, n: int) -> dict:
    """The task of one chunk: its first `n` solved lanes (never raises for a failed
    lane; the others are padding)."""
    from .._steady.solve import solve_steady

    state = solve_steady(scene, guess=guess, throw=False, **kwargs)
    return dict(state=take(state, np.arange(n)) if n < len(state) else state)


def solve_chunked(scene, guess, kwargs, *, client, chunk_size, progress=False):
    """The stacked batch `scene` solved chunk by chunk (see the module docstring)."""
    lanes = [scene[i] for i in range(scene.batch_size)]
    plan, width = plan_chunks(len(lanes), chunk_size, client)
    pad = lambda idx: np.concatenate([idx, np.repeat(idx[-1:], width - len(idx))])
    chunks = []
    for idx in plan:
        sub = padded_scenes(lanes, idx, width)
        # a single guess serves every lane, as in the unchunked batch
        g = take(guess, pad(idx)) if guess is not None and guess.batched else guess
        key = digest("steady", list(idx))
        chunks.append(Chunk(list(idx), key, steady_chunk, (sub, g, kwargs, len(idx))))
    run_chunks(chunks, ChunkStore(None), client=client, progress=progress, desc="steady")
    raise_failed(chunks, "solve_steady")
    states = [c.result["state"] for c in chunks]
    finest = max(states, key=lambda s: s.mesh.steps).mesh
    again = [k for k, s in enumerate(states) if s.mesh != finest]
    if again:
        redo = [
            Chunk(
                chunks[k].lanes,
                chunks[k].key + "-finest",
                steady_chunk,
                (
                    chunks[k].args[0],
                    take(states[k], np.minimum(np.arange(width), len(chunks[k].lanes) - 1)),
                    dict(kwargs, segments=finest.segments, steps=finest.steps),
                    len(chunks[k].lanes),
                ),
            )
            for k in again
        ]
        run_chunks(redo, ChunkStore(None), client=client, progress=False)
        raise_failed(redo, "solve_steady")
        for k, c in zip(again, redo, strict=True):
            states[k] = c.result["state"]
    if any(s.mesh != finest for s in states):
        raise RuntimeError("solve_steady: the chunks did not end on one mesh")
    return join(states, scene)
