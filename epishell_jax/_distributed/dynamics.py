"""`evolve(stacked, client=)`: a stacked batch cut into chunks of lanes, each chunk one
vmapped run on a worker, the trajectories joined into one batched `Trajectory`.

The lanes of a batched run are independent (each has its own time steps and stop), so
the joined trajectory is the whole batch's; chunks that stopped after fewer saved
states are padded with their last state (`saved` False), as a stopped lane is."""

from __future__ import annotations

import dataclasses

import numpy as np

from .chunks import padded_scenes, plan_chunks
from .run import Chunk, raise_failed, run_chunks
from .store import ChunkStore, digest


def evolve_chunk(scene, t_end, options, n: int) -> dict:
    """The task of one chunk: the batched trajectory of its first `n` lanes (the others
    are padding)."""
    from .._dynamics.evolve import evolve

    tr = evolve(scene, t_end=t_end, options=options)
    return dict(trajectory=_first(tr, n) if n < len(tr.t) else tr)


def _first(tr, n: int):
    """The first `n` lanes of a batched Trajectory."""
    from .._model.scene import stack_scenes

    cut = lambda a: np.asarray(a)[:n]
    return dataclasses.replace(
        tr,
        scene=stack_scenes([tr.scene[i] for i in range(n)]),
        t=cut(tr.t),
        saved=cut(tr.saved),
        s=cut(tr.s),
        fields={k: cut(v) for k, v in tr.fields.items()},
        velocity={k: cut(v) for k, v in tr.velocity.items()},
        observables={k: cut(v) for k, v in tr.observables.items()},
        stop_reason=list(tr.stop_reason)[:n],
        t_stop=cut(tr.t_stop),
        steps=cut(tr.steps),
        rejected=cut(tr.rejected),
        remeshes=cut(tr.remeshes),
        solves=cut(tr.solves),
    )


def _pad(a: np.ndarray, T: int) -> np.ndarray:
    """`a` (B, T', ...) with its last saved state repeated up to T states."""
    if a.shape[1] == T:
        return a
    return np.concatenate([a, np.repeat(a[:, -1:], T - a.shape[1], axis=1)], axis=1)


def join(trajs, scene):
    """One batched Trajectory from batched ones, lanes in order."""
    from .._dynamics.trajectory import Trajectory

    T = max(tr.t.shape[1] for tr in trajs)
    cat = lambda get: np.concatenate([_pad(np.asarray(get(tr)), T) for tr in trajs])
    flat = lambda get: np.concatenate([np.asarray(get(tr)) for tr in trajs])
    saved = np.concatenate(
        [
            np.concatenate([tr.saved, np.zeros((len(tr.t), T - tr.t.shape[1]), bool)], 1)
            for tr in trajs
        ]
    )
    first = trajs[0]
    return Trajectory(
        scene=scene,
        t=cat(lambda tr: tr.t),
        saved=saved,
        s=cat(lambda tr: tr.s),
        fields={k: cat(lambda tr, k=k: tr.fields[k]) for k in first.fields},
        velocity={k: cat(lambda tr, k=k: tr.velocity[k]) for k in first.velocity},
        observables={k: cat(lambda tr, k=k: tr.observables[k]) for k in first.observables},
        stop_reason=[r for tr in trajs for r in tr.stop_reason],
        t_stop=flat(lambda tr: tr.t_stop),
        steps=flat(lambda tr: tr.steps),
        rejected=flat(lambda tr: tr.rejected),
        remeshes=flat(lambda tr: tr.remeshes),
        solves=flat(lambda tr: tr.solves),
        options=first.options,
    )


def evolve_chunked(scene, t_end, options, *, client, chunk_size, progress=False):
    """The stacked batch `scene` evolved chunk by chunk (see the module docstring)."""
    lanes = [scene[i] for i in range(scene.batch_size)]
    plan, width = plan_chunks(len(lanes), chunk_size, client)
    chunks = [
        Chunk(
            list(idx),
            digest("evolve", list(idx)),
            evolve_chunk,
            (padded_scenes(lanes, idx, width), t_end, options, len(idx)),
        )
        for idx in plan
    ]
    run_chunks(chunks, ChunkStore(None), client=client, progress=progress, desc="evolve")
    raise_failed(chunks, "evolve")
    return join([c.result["trajectory"] for c in chunks], scene)
