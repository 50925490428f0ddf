"""A shape diagram computed in chunks of lanes (`phase_diagram(..., client=)` or
`chunk_size=`), on a Dask cluster or one chunk after the other in this process.

The lanes of a chunk are one vmapped computation and share its meshes (a lane's values
depend on its chunk at the level of `rtol`), so a diagram run with `client=` equals the
one run in this process with the same `chunk_size` (to rounding), not necessarily the
unchunked one."""

from __future__ import annotations

import numpy as np

from .._continuation.branch import empty_branch
from .._results import CHUNK_STOPS
from .chunks import plan_chunks
from .run import Chunk, run_chunks
from .store import ChunkStore, digest


def diagram_chunk(scenes, opts, la, stability: bool, lanes_per_call: int) -> dict:
    """The task of one chunk: its lanes' branches and stop reasons (kernel calls padded
    to `lanes_per_call` lanes, so that chunks of unequal sizes share their kernels,
    until they narrow as lanes finish)."""
    from .._continuation.diagram import run_lanes
    from .._stability.along import with_stability

    d = run_lanes(scenes, opts, la, progress=False, lanes_per_call=lanes_per_call)
    branches = [with_stability(b) if stability and len(b) else b for b in d.branches]
    return dict(branches=branches, stop_reasons=list(d.stop_reasons))


def run_diagram(scenes, opts, la, *, client, chunk_size, checkpoint, resume, progress, stability):
    """The `Diagram` of `scenes` (one lane each), chunk by chunk; lanes of a chunk that
    failed come back as empty branches with stop reason "chunk_failed" (the error in
    `Diagram.chunks`)."""
    from .._continuation.diagram import Diagram

    store = ChunkStore(checkpoint, resume=resume)
    sv = np.stack([np.asarray(s.values()) for s in scenes])
    chunks = []
    plan, width = plan_chunks(len(scenes), chunk_size, client)
    for idx in plan:
        sub = [scenes[i] for i in idx]
        key = digest("diagram", str(scenes[0].kind), opts, sv[idx], la[idx], stability)
        chunks.append(Chunk(list(idx), key, diagram_chunk, (sub, opts, la[idx], stability, width)))
    run_chunks(chunks, store, client=client, progress=progress, desc=f"diagram {opts.param}")
    branches, stops = [], []
    for c in chunks:
        r = c.result
        if r.get("error") is None:
            branches += r["branches"]
            stops += r["stop_reasons"]
            continue
        for i in c.lanes:
            branches.append(
                empty_branch(
                    scenes[i],
                    opts.param,
                    CHUNK_STOPS[0],
                    scenes[i].kind,
                    opts.segments,
                    opts.eps,
                    opts.rtol,
                    opts.extrapolate,
                )
            )
            stops.append(CHUNK_STOPS[0])
    return Diagram(
        la=np.asarray(la, float),
        param=opts.param,
        branches=branches,
        stop_reasons=stops,
        chunks=[
            dict(
                lanes=[int(i) for i in c.lanes],
                wall_s=float(c.result.get("wall_s", 0.0)),
                attempts=c.attempts,
                resumed=c.attempts == 0,
                error=c.result.get("error"),
            )
            for c in chunks
        ],
    )
