"""`phase_diagram`: branches for many la at once, as one batched computation."""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from .._distributed.chunks import check_chunk_size
from .._distributed.client import check_client
from .._io import tag, untag, write_netcdf_atomic
from .._model.scene import Scene
from .._options import UNSET, merge
from .._solver.sharding import lane_sharding
from .._stability.along import check_stability_request, with_stability
from .branch import ROW_FIELDS, Branch
from .continue_branch import continuation_scene, lane_branch, make_options
from .driver import Driver, tqdm_progress
from .options import ContinuationOptions, Options

EVENT_KINDS = ("fold", "neck", "self_contact")


@dataclass
class Diagram:
    """A shape diagram: one branch per la (an empty `Branch` where a lane failed from the
    start: no point converged; its `stop_reason` says why).

    `to_xarray()` is an xarray Dataset with dims (la, step) holding every `Branch` row field
    (NaN-padded), the per-lane `stop_reason`, `n_rows` and the diagram lines
    `fold_line`, `neck_line`, `self_contact_line` (dim la; NaN where the lane has no such
    event; the first fold of each lane). `failed` marks the lanes without a branch.
    `chunks`: for a diagram computed in chunks (`client=` or `chunk_size=`), one dict
    per chunk: `lanes`, `wall_s`, `attempts` (0: loaded from the checkpoint store),
    `resumed` (the same, as a flag) and `error` (None, or why its lanes failed: stop
    reason "chunk_failed").
    """

    la: np.ndarray
    param: str
    branches: list[Branch]
    stop_reasons: list[str]
    chunks: list[dict] = field(default_factory=list)

    @property
    def failed(self) -> np.ndarray:
        return np.array([len(b) == 0 for b in self.branches])

    def line(self, kind: str) -> np.ndarray:
        """The control value of the first `kind` event of every lane (NaN if none)."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"kind must be one of {EVENT_KINDS}, got {kind!r}")
        out = np.full(len(self.la), np.nan)
        for i, br in enumerate(self.branches):
            ev = br.event(kind)
            if ev is not None:
                out[i] = ev.value
        return out

    def to_xarray(self) -> xr.Dataset:

        n = max([len(b) for b in self.branches] or [0])
        data = {}
        # the per-row stability fields only where some lane has them (NaN in the others)
        stab = any(b.n_unstable is not None for b in self.branches)
        for f in (*ROW_FIELDS, *(("n_unstable", "leading_rate") if stab else ())):
            a = np.full((len(self.la), n), np.nan)
            for i, br in enumerate(self.branches):
                if getattr(br, f) is not None:
                    a[i, : len(br)] = np.asarray(getattr(br, f), dtype=float)
            data[f] = (("la", "step"), a)
        data["n_rows"] = ("la", np.array([len(b) for b in self.branches]))
        data["stop_reason"] = ("la", np.array(self.stop_reasons, dtype=object).astype(str))
        for k in EVENT_KINDS:
            data[f"{k}_line"] = ("la", self.line(k))
        ds = xr.Dataset(data, coords={"la": self.la, "step": np.arange(n)})
        meta = dict(param=self.param, stop_reasons=self.stop_reasons, chunks=self.chunks)
        return tag(ds, "Diagram", None, meta)

    def to_netcdf(self, path) -> None:
        """The diagram's dataset, and each lane's `Branch` as the group `lane<i>`."""
        groups = {f"lane{i}": b.to_xarray() for i, b in enumerate(self.branches)}
        write_netcdf_atomic(self.to_xarray(), path, groups=groups)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset, groups: dict) -> Diagram:
        _, meta = untag(ds, "Diagram")
        branches = [Branch.from_xarray(groups[f"lane{i}"]) for i in range(ds.sizes["la"])]
        return cls(
            np.asarray(ds["la"].values),
            meta["param"],
            branches,
            meta["stop_reasons"],
            meta.get("chunks", []),
        )

    def summary(self) -> dict:
        """Per lane: la, rows, stop reason, first fold (JSON-ready)."""
        fold = self.line("fold")
        return {
            "param": self.param,
            "lanes": [
                {
                    "la": float(la),
                    "rows": len(b),
                    "stop_reason": r,
                    "fold": None if np.isnan(f) else float(f),
                }
                for la, b, r, f in zip(self.la, self.branches, self.stop_reasons, fold, strict=True)
            ],
        }


def phase_diagram(
    scene: Scene,
    param: str,
    la,
    to: float,
    *,
    options: ContinuationOptions | None = None,
    ds: float = UNSET,
    ds_min: float = UNSET,
    ds_max: float = UNSET,
    max_steps: int = UNSET,
    neck_stop: float = UNSET,
    rtol: float = UNSET,
    segments: int | None = UNSET,
    eps: float = UNSET,
    max_steps_per_segment: int = UNSET,
    extrapolate: bool = UNSET,
    max_folds: int | None = UNSET,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = True,
    progress: bool = True,
    callback=None,
    stability: bool = False,
    client=None,
    chunk_size: int | None = None,
) -> Diagram:
    """Branches of `param` from the sphere towards `to`, one for each value of `la`, all
    computed together: every continuation attempt of all lanes is one call of one
    vmapped kernel (sharded over the lanes when several devices are present). Each lane
    is its own branch (its own steps, events, mesh); a lane that fails is marked and the
    others are unaffected (`throw=False` semantics).

    **Arguments:** as `continue_branch` (`options` and its keywords, with the same
    defaults), plus

    - `la`: strictly increasing values in (0, 1] (all < 1, or all = 1, for step profiles:
      the active/passive split is a different kind of scene).
    - `checkpoint`: a file where the state of all lanes is saved (atomically) every ~10 s
      and at the end; with `resume=True` an existing checkpoint of the same computation
      is continued, so finished lanes are not recomputed.
    - `progress`: a progress bar (accepted steps, finished lanes) on stderr.
    - `callback(driver)`: called after every iteration (e.g. to stop early).
    - `stability`: also the linear stability of every row of every lane
      (`Branch.n_unstable`, `Branch.leading_rate`; `es.stability` of each row's state,
      row by row after the diagram).
    - `client`: a `dask.distributed.Client`: the lanes are cut into chunks of
      `chunk_size` contiguous lanes, each chunk one vmapped computation on one worker,
      gathered in la order. `checkpoint` is then a folder where each chunk is stored
      (atomically) as it finishes, and a rerun with `resume=True` loads the finished
      chunks instead of computing them; a worker lost mid-run costs only its chunk
      (Dask reruns it elsewhere); a chunk whose computation raises is not retried: its
      lanes come back failed (stop reason "chunk_failed", the error in
      `Diagram.chunks`). Not with `callback`.
    - `chunk_size`: lanes per chunk (default with a client: four chunks per worker
      thread, at most 16 lanes). Given without a client, the chunks run one after the
      other in this process: the same numbers as on a cluster (the lanes of a chunk
      share its meshes, so chunked and unchunked diagrams agree to about `rtol`).

    **Returns:** a `Diagram` (`branches`, `line(kind)`, `to_xarray`, `to_netcdf`).
    """
    if not isinstance(scene, Scene) or scene.batched:
        raise ValueError("scene must be a single epishell_jax.Scene (la is set per lane)")
    check_client(client)
    check_chunk_size(chunk_size)
    if callback is not None and (client is not None or chunk_size is not None):
        raise ValueError("callback: not available with client= or chunk_size= (chunked runs)")
    la = np.asarray(la, dtype=float)
    if la.ndim != 1 or la.size == 0:
        raise ValueError("la must be a non-empty 1-D array")
    if not np.all(np.isfinite(la)) or np.any(la <= 0) or np.any(la > 1):
        raise ValueError(f"la values must be in (0, 1], got {la}")
    if np.any(np.diff(la) <= 0):
        raise ValueError("la must be strictly increasing")
    copts = merge(
        ContinuationOptions,
        options,
        ds=ds,
        ds_min=ds_min,
        ds_max=ds_max,
        max_steps=max_steps,
        neck_stop=neck_stop,
        rtol=rtol,
        segments=segments,
        eps=eps,
        max_steps_per_segment=max_steps_per_segment,
        extrapolate=extrapolate,
        max_folds=max_folds,
    )
    opts = make_options(scene, param, to, copts)
    scenes = [continuation_scene(scene.replace(la=float(v)), param) for v in la]
    for sc in scenes:
        check_stability_request(sc, stability)
    if len({s.kind for s in scenes}) != 1:
        raise ValueError(
            "la: with a step profile, la = 1 and la < 1 are different kinds "
            "of scene; run them as two diagrams"
        )
    if client is not None or chunk_size is not None:
        from .._distributed.diagram import run_diagram

        # stability is computed inside each chunk (on its worker)
        return run_diagram(
            scenes,
            opts,
            la,
            client=client,
            chunk_size=chunk_size,
            checkpoint=checkpoint,
            resume=resume,
            progress=progress,
            stability=stability,
        )
    diagram = run_lanes(
        scenes, opts, la, checkpoint=checkpoint, resume=resume, progress=progress, callback=callback
    )
    if stability:
        diagram.branches = [with_stability(b) if len(b) else b for b in diagram.branches]
    return diagram


def run_lanes(
    scenes,
    opts: Options,
    la,
    *,
    checkpoint=None,
    resume=True,
    progress=True,
    callback=None,
    lanes_per_call: int | None = None,
) -> Diagram:
    """Run the lanes of `scenes` (same kind) to their ends and collect a `Diagram`;
    `lanes_per_call`: pad every kernel call to this many lanes (idle copies), so that
    chunks of unequal sizes share one compiled kernel, until the calls narrow as lanes
    finish (`KernelCalls._width`)."""

    if checkpoint is not None and os.path.isdir(checkpoint):
        raise ValueError(
            f"checkpoint: {os.fspath(checkpoint)!r} is a folder (a chunked run's store); "
            "pass client= or chunk_size=, or another file"
        )
    place, padded = lane_sharding(max(len(scenes), lanes_per_call or 0))
    drv = Driver(scenes, opts, place=place, pad_to=padded)
    if checkpoint is not None and resume and os.path.exists(checkpoint):
        with open(checkpoint, "rb") as f:
            drv.restore(pickle.load(f))
    bar = (
        tqdm_progress(len(scenes) * (opts.max_steps + 1), f"diagram {opts.param}")
        if progress
        else None
    )
    drv.run(progress=bar, checkpoint=checkpoint, callback=callback)
    if checkpoint is not None:
        drv.save(checkpoint)
    branches = [lane_branch(drv, b, scenes[b], throw=False) for b in range(len(scenes))]
    return Diagram(
        la=np.asarray(la, dtype=float),
        param=opts.param,
        branches=branches,
        stop_reasons=[lane.stop for lane in drv.lanes],
    )
