"""`Branch`: a solution branch, one row per accepted continuation step."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from .._discretisation.mesh import MultipleShooting
from .._io import tag, untag, write_netcdf_atomic
from .._model.scene import Kind, Scene
from .._steady.solve import solve_from_unknowns

#: per-row observables of a branch (arrays of shape (n_rows,))
ROW_FIELDS = (
    "control",
    "L",
    "L1",
    "P",
    "fc",
    "W0",
    "WL",
    "volume",
    "area",
    "pole_distance",
    "neck_radius",
    "max_abs_C",
    "error_estimate",
    "dparam_ds",
    "ds",
    "newton_steps",
    "mesh_steps",
    "mesh_segments",
    "result",
)


class Event(NamedTuple):
    """A located event: `kind` in {"fold", "branch_point", "neck", "self_contact"}, the
    control value `value` at which it happens (refined), the row index just before it
    (for a branch point: the row of the located point itself, within ~1e-8 of `value`),
    and whether it ended the branch. A "branch_point" is a simple bifurcation point: the
    determinant of the augmented Jacobian [dR/dz, dR/dp; tangent] changes sign there
    (at a fold it does not); `es.switch_branch` follows the branch that crosses it."""

    kind: str
    value: float
    row: int
    terminal: bool


class Branch(eqx.Module):
    """A branch of steady states (a PyTree of arrays with one row per accepted step).

    Fields of `ROW_FIELDS` are arrays of shape (n_rows,): the control value, L, L1 (NaN
    without a split interval), P (0 for free volume), fc, W0, WL (NaN without a nematic
    field), volume, area, pole distance, neck radius (NaN without a neck), max |C_k^k|,
    the error estimate, d param / d arclength, the step length, Newton iterations, RK4
    steps per segment, shooting segments (they grow along a branch whose shape needs
    them), and the result code (int, `RESULTS`). With `extrapolate` (the
    default of `continue_branch`) the row values and their error estimate are those of
    the Richardson extrapolation of each point. `z` (n_rows, N) holds the RK4 shooting
    unknowns the row values come from and `nodes` (n_rows, segments + 1) the node
    positions (they move to follow necks and tubes), from which `state(i)` rebuilds the
    full `SteadyState`; `meridian` (n_rows, 64, 3) is a light copy of each shape (x, z,
    s0 uniform in s). `stop_reason` is one of `_results.BRANCH_STOPS` (0 rows: the first
    point failed); `events` lists the located events. With `stability=True`
    (`continue_branch`, `phase_diagram`): `n_unstable` (n_rows,) the number of unstable
    axisymmetric modes of each row (-1 where the row's state could not be rebuilt, at a
    fold) and `leading_rate` (n_rows,) the largest real part of its growth rates
    (`es.stability`); else both None.
    """

    control: jax.Array
    L: jax.Array
    L1: jax.Array
    P: jax.Array
    fc: jax.Array
    W0: jax.Array
    WL: jax.Array
    volume: jax.Array
    area: jax.Array
    pole_distance: jax.Array
    neck_radius: jax.Array
    max_abs_C: jax.Array
    error_estimate: jax.Array
    dparam_ds: jax.Array
    ds: jax.Array
    newton_steps: jax.Array
    mesh_steps: jax.Array
    mesh_segments: jax.Array
    result: jax.Array
    z: jax.Array
    nodes: jax.Array
    meridian: jax.Array
    scene: Scene
    param: str = eqx.field(static=True)
    stop_reason: str = eqx.field(static=True)
    events: tuple = eqx.field(static=True)
    kind: Kind = eqx.field(static=True)
    segments: int = eqx.field(static=True)
    eps: float = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    extrapolate: bool = eqx.field(static=True, default=True)
    # per-row stability (`continue_branch(..., stability=True)`), else None
    n_unstable: jax.Array | None = None
    leading_rate: jax.Array | None = None

    def __len__(self) -> int:
        return int(self.control.shape[0])

    @property
    def folds(self) -> list[float]:
        return [e.value for e in self.events if e.kind == "fold"]

    def event(self, kind: str) -> Event | None:
        """The first event of this kind, or None."""
        return next((e for e in self.events if e.kind == kind), None)

    def scene_at(self, i: int) -> Scene:
        return self.scene.replace(**{self.param: float(self.control[i])})

    def state(self, i: int):
        """The `SteadyState` of row i (re-assembled by one Newton solve from the stored
        unknowns, which converges at once)."""

        i = range(len(self))[i]
        mcfg = MultipleShooting(
            segments=int(self.mesh_segments[i]), steps=int(self.mesh_steps[i]), eps=self.eps
        )
        # rows of fewer segments than the last are padded with NaN
        z, nodes = np.asarray(self.z[i]), np.asarray(self.nodes[i])
        z, nodes = z[np.isfinite(z)], nodes[np.isfinite(nodes)]
        return solve_from_unknowns(
            self.scene_at(i),
            z,
            mcfg,
            self.rtol,
            nodes=nodes,
            extrapolate="full" if self.extrapolate else False,
        )

    @property
    def final(self):
        """The last row as a `SteadyState` (as `final` of the other results). A branch
        stores its rows' unknowns, not their states: each access rebuilds the state by
        one warm Newton solve on the row's mesh (milliseconds); keep it if it is used
        often."""
        return self.state(-1)

    def summary(self) -> dict:
        """The branch in a few plain numbers (JSON-ready)."""
        c = np.asarray(self.control)
        return {
            "param": self.param,
            "rows": len(self),
            "stop_reason": self.stop_reason,
            "control_start": float(c[0]) if len(c) else None,
            "control_end": float(c[-1]) if len(c) else None,
            "events": [(e.kind, e.value) for e in self.events],
            "segments": self.segments,
            **(
                {}
                if self.n_unstable is None
                else {"unstable_rows": int(np.sum(np.asarray(self.n_unstable) > 0))}
            ),
        }

    def to_xarray(self) -> xr.Dataset:
        data = {f: ("step", np.asarray(getattr(self, f))) for f in ROW_FIELDS}
        ds = xr.Dataset(data, coords={"step": np.arange(len(self))})
        ds["z"] = (("step", "unknown"), np.asarray(self.z))
        ds["nodes"] = (("step", "node"), np.asarray(self.nodes))
        ds["meridian"] = (("step", "point", "xzs0"), np.asarray(self.meridian))
        if self.n_unstable is not None:
            ds["n_unstable"] = ("step", np.asarray(self.n_unstable))
            ds["leading_rate"] = ("step", np.asarray(self.leading_rate))
        meta = dict(
            param=self.param,
            stop_reason=self.stop_reason,
            events=[list(e) for e in self.events],
            segments=self.segments,
            eps=self.eps,
            rtol=self.rtol,
            extrapolate=bool(self.extrapolate),
        )
        return tag(ds, "Branch", self.scene, meta)

    def to_netcdf(self, path) -> None:
        write_netcdf_atomic(self.to_xarray(), path)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset) -> Branch:
        scene, meta = untag(ds, "Branch")
        extra = ("n_unstable", "leading_rate") if "n_unstable" in ds else ()
        fields = {
            f: jnp.asarray(ds[f].values) for f in (*ROW_FIELDS, "z", "nodes", "meridian", *extra)
        }
        events = tuple(Event(k, float(v), int(r), bool(t)) for k, v, r, t in meta.pop("events"))
        return cls(**fields, scene=scene, events=events, kind=scene.kind, **meta)


def empty_branch(scene, param, stop_reason, kind, segments, eps, rtol, extrapolate) -> Branch:
    """A branch without rows: the lane failed before its first point converged."""
    f = lambda f: jnp.zeros(0, jnp.int32 if f in _INT_FIELDS else jnp.float64)
    return Branch(
        **{k: f(k) for k in ROW_FIELDS},
        z=jnp.zeros((0, 0)),
        nodes=jnp.zeros((0, 0)),
        meridian=jnp.zeros((0, 64, 3)),
        scene=scene,
        param=param,
        stop_reason=stop_reason,
        events=(),
        kind=kind,
        segments=segments,
        eps=eps,
        rtol=rtol,
        extrapolate=extrapolate,
    )


_INT_FIELDS = ("newton_steps", "mesh_steps", "mesh_segments", "result")


def rows_to_branch(
    rows: list[dict], scene, param, stop_reason, events, kind, segments, eps, rtol, extrapolate=True
) -> Branch:
    def col(f):
        v = [r[f] for r in rows]
        dt = np.int32 if f in _INT_FIELDS else np.float64
        return jnp.asarray(np.asarray(v, dtype=dt))

    fields = {f: col(f) for f in ROW_FIELDS}

    def padded(key):
        # segments may grow along a branch: shorter rows are padded with NaN
        n = max(len(r[key]) for r in rows)
        return jnp.asarray(
            np.stack(
                [
                    np.pad(
                        np.asarray(r[key], dtype=float),
                        (0, n - len(r[key])),
                        constant_values=np.nan,
                    )
                    for r in rows
                ]
            )
        )

    z, nodes = padded("z"), padded("nodes")
    meridian = jnp.asarray(np.stack([r["meridian"] for r in rows]))
    return Branch(
        **fields,
        z=z,
        nodes=nodes,
        meridian=meridian,
        scene=scene,
        param=param,
        stop_reason=stop_reason,
        events=tuple(events),
        kind=kind,
        segments=segments,
        eps=eps,
        rtol=rtol,
        extrapolate=extrapolate,
    )
