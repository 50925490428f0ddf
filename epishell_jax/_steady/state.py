"""`SteadyState`: a steady shape, its observables and its dense profiles (a PyTree)."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from .._discretisation.mesh import MultipleShooting
from .._discretisation.sampling import sample_state
from .._io import arrays_to_dataset, dataset_arrays, tag, untag, write_netcdf_atomic
from .._model.equations import Layout
from .._model.scene import Kind, Scene
from .._results import RESULTS
from .kernel import dense_t_grid, result_item


class SteadyState(eqx.Module):
    """A steady shape (a PyTree; batched when it comes from a stacked batch of scenes).

    Scalars are arrays of shape () or (batch,). `L1`, `W0`, `WL` are None when the scene
    has no split interval / no nematic field; `neck_radius` is NaN when x has no interior
    local minimum (`summary()` gives None there, for JSON).

    `to_netcdf(path)` stores it exactly (every array, Newton's last Jacobian included, so
    a loaded state warm-starts as the original does) beside its sampled profiles;
    `epishell_jax.load(path)` reads it back.
    """

    result: RESULTS
    scene: Scene
    z: jax.Array
    L: jax.Array
    L1: jax.Array | None
    P: jax.Array
    fc: jax.Array
    W0: jax.Array | None
    WL: jax.Array | None
    volume: jax.Array
    area: jax.Array
    pole_distance: jax.Array
    neck_radius_array: jax.Array
    self_intersects: jax.Array
    error_estimate: jax.Array
    newton_steps: jax.Array
    jac: Any  # Newton's last factored Jacobian, as its leaves (a warm start on the same
    # mesh reuses it)
    t_grid: jax.Array  # (..., M, n+1) normalised coordinate of the dense points
    s_grid: jax.Array  # (..., M, n+1) arclength of the dense points
    y_grid: jax.Array  # (..., M, n+1, dim) states at the dense points
    y_south: jax.Array
    y_north: jax.Array
    kind: Kind = eqx.field(static=True)
    mesh: MultipleShooting = eqx.field(static=True)
    batched: bool = eqx.field(static=True, default=False)

    @property
    def success(self):
        return self.result == RESULTS.successful

    @property
    def layout(self) -> Layout:
        return Layout(self.kind)

    @property
    def message(self) -> str:
        if self.batched:
            raise TypeError("index a batched SteadyState first")
        return RESULTS[self.result] or "successful"

    @property
    def neck_radius(self):
        return self.neck_radius_array

    def __len__(self) -> int:
        if not self.batched:
            raise TypeError("a single SteadyState has no length")
        return int(self.L.shape[0])

    def __getitem__(self, i: int) -> SteadyState:
        if not self.batched:
            raise TypeError("only a batched SteadyState can be indexed")
        arrays, static = eqx.partition(self, eqx.is_array)
        arrays = jax.tree.map(lambda a: a[i], arrays)
        out = eqx.combine(arrays, static)
        fields = {f: getattr(out, f) for f in SteadyState.__dataclass_fields__}
        fields.update(batched=False, scene=self.scene[i])
        return SteadyState(**fields)

    def summary(self) -> dict:
        """Observables as plain Python numbers (JSON-ready)."""
        if self.batched:
            raise TypeError("index a batched SteadyState first")
        f = lambda v: None if v is None or math.isnan(float(v)) else float(v)
        nr = self.neck_radius
        return {
            "result": self.message,
            "success": bool(self.success),
            "L": f(self.L),
            "L1": f(self.L1),
            "P": f(self.P),
            "fc": f(self.fc),
            "W0": f(self.W0),
            "WL": f(self.WL),
            "volume": f(self.volume),
            "area": f(self.area),
            "pole_distance": f(self.pole_distance),
            "neck_radius": f(nr),
            "self_intersects": bool(self.self_intersects),
            "error_estimate": f(self.error_estimate),
            "newton_steps": int(self.newton_steps),
            "segments": self.mesh.segments,
            "steps": self.mesh.steps,
        }

    def sample(self, n: int = 200) -> dict:
        """Profiles on n points uniform in s in [0, L] (numpy arrays):
        s, x, z, psi, C (= C_k^k), Css, Cpp, tss, tns, q, s0, u."""

        if self.batched:
            raise TypeError("index a batched SteadyState first")
        return sample_state(self, n)

    @property
    def final(self) -> SteadyState:
        """The state itself (`final` of a `Branch`, `Trajectory` or `DesignResult` is
        their last state)."""
        return self

    def to_xarray(self, n: int = 400) -> xr.Dataset:
        """The sampled profiles on n points (coordinate s; a single state only), the
        observables as attributes, and every array of the state (variables `state_*`)."""
        exact = {
            f: getattr(self, f)
            for f in _state_fields()
            if f not in _NOT_ARRAYS and getattr(self, f) is not None
        }
        exact["result"] = np.asarray(self.result._value)
        exact.update({f"jac{i}": a for i, a in enumerate(self.jac)})
        ds = arrays_to_dataset(exact, prefix="state_")
        if not self.batched:
            prof = self.sample(n)
            s = prof.pop("s")
            ds = ds.assign_coords(s=s)
            ds = ds.assign({k: ("s", np.asarray(v)) for k, v in prof.items()})
            for k, v in self.summary().items():
                ds.attrs[k] = "none" if v is None else (int(v) if isinstance(v, bool) else v)
        meta = dict(
            segments=self.mesh.segments,
            steps=self.mesh.steps,
            eps=self.mesh.eps,
            batched=self.batched,
            n_jac=len(self.jac),
        )
        return tag(ds, "SteadyState", self.scene, meta)

    def to_netcdf(self, path, n: int = 400) -> None:
        write_netcdf_atomic(self.to_xarray(n), path)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset) -> SteadyState:
        scene, meta = untag(ds, "SteadyState")
        a = {k: jnp.asarray(v) for k, v in dataset_arrays(ds, "state_").items()}
        fields = {f: a.get(f) for f in _state_fields() if f not in _NOT_ARRAYS}
        fields.update(
            result=result_item(a["result"].astype(jnp.int32)),
            jac=[a[f"jac{i}"] for i in range(meta["n_jac"])],
            scene=scene,
            kind=scene.kind,
            mesh=MultipleShooting(meta["segments"], meta["steps"], meta["eps"]),
            batched=meta["batched"],
        )
        return new_state(**fields)


#: fields stored otherwise than as one array each
_NOT_ARRAYS = ("result", "jac", "scene", "kind", "mesh", "batched")


@functools.cache
def _state_fields() -> frozenset:

    return frozenset(f.name for f in dataclasses.fields(SteadyState))


def new_state(**fields) -> SteadyState:
    """A `SteadyState` built as its PyTree unflattening builds one (object.__new__ and
    the fields set directly): its constructor's field processing was ~0.4 ms of a warm
    solve. It has no __post_init__ or checks to skip; every field must be given."""
    if set(fields) != _state_fields():
        raise TypeError(f"SteadyState fields: {sorted(set(fields) ^ _state_fields())}")
    state = object.__new__(SteadyState)
    for k, v in fields.items():
        object.__setattr__(state, k, v)
    return state


def assemble(out, scene, kind, mcfg, mesh, batch) -> SteadyState:
    # the named unknowns come out of the kernel: slicing z here cost ~2 ms of dispatch
    t_grid = dense_t_grid(mesh)
    if batch is not None:
        t_grid = jnp.broadcast_to(t_grid, (batch, *t_grid.shape))
    return new_state(
        result=result_item(out["result"]),
        scene=scene,
        z=out["z"],
        L=out["L"],
        L1=out["L1"] if kind.split else None,
        P=out["P"],
        fc=out["fc"],
        W0=out["W0"] if kind.nematic else None,
        WL=out["WL"] if kind.nematic else None,
        volume=out["volume"],
        area=out["area"],
        pole_distance=out["pole_distance"],
        neck_radius_array=out["neck_radius"],
        self_intersects=out["self_intersects"],
        error_estimate=out["error_estimate"],
        newton_steps=out["steps"],
        jac=out["jac"],
        t_grid=t_grid,
        s_grid=out["s"],
        y_grid=out["y"],
        y_south=out["y0"],
        y_north=out["yL"],
        kind=kind,
        mesh=mcfg,
        batched=batch is not None,
    )
