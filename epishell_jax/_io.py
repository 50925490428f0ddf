"""The shared conventions of every result file: one NetCDF file per result, written
atomically, with the result's type and its scene stored the same way in each.

Every result (`SteadyState`, `Branch`, `Diagram`, `Trajectory`, `DesignResult`) has
`to_xarray()`, `to_netcdf(path)`, `summary()` and a `from_xarray(ds)` that inverts
`to_xarray()`; `epishell_jax.load(path)` reads any of them back. The attributes of each
dataset:

- `epishell_type`: the result's class name (what `load` dispatches on);
- `scene`: the scene as JSON (`scene_to_dict`), a stacked batch as lists;
- `meta`: everything else that is not an array, as JSON (stop reasons, events, options).

A result made of other results (a `Diagram`'s branches, a `DesignResult`'s state) keeps
them as NetCDF groups of the same file.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import xarray as xr

from ._atomic import atomic_write
from ._model.scene import NUMERIC_FIELDS, Scene

TYPE_ATTR = "epishell_type"


def scene_to_dict(scene: Scene) -> dict:
    """The fields of a scene as JSON-ready values (lists for a stacked batch)."""

    def num(v):
        a = np.asarray(v, dtype=float)
        return a.tolist() if a.ndim else float(a)

    d = {f: num(getattr(scene, f)) for f in NUMERIC_FIELDS}
    d.update(profile=scene.profile, volume=scene.volume, nematic=scene.nematic)
    if scene.coefficients is not None:
        d["coefficients"] = np.asarray(scene.coefficients, dtype=float).tolist()
    if scene.batched:
        d["batched"] = True
    return d


def scene_from_dict(d: dict) -> Scene:
    d = dict(d)
    batched = d.pop("batched", False)
    if batched:
        d = {k: np.asarray(v) if isinstance(v, list) else v for k, v in d.items()}
    return Scene(**d, batched=batched)


def tag(ds: xr.Dataset, kind: str, scene: Scene | None, meta: dict) -> xr.Dataset:
    """Set the three conventional attributes of a result dataset."""
    ds.attrs[TYPE_ATTR] = kind
    if scene is not None:
        ds.attrs["scene"] = json.dumps(scene_to_dict(scene))
    ds.attrs["meta"] = json.dumps(meta)
    return ds


def untag(ds: xr.Dataset, kind: str) -> tuple[Scene | None, dict]:
    """The scene and meta of a result dataset, checking that it holds a `kind`."""
    got = ds.attrs.get(TYPE_ATTR)
    if got != kind:
        raise ValueError(f"the dataset holds a {got or 'non-epishell result'}, not a {kind}")
    scene = ds.attrs.get("scene")
    return (None if scene is None else scene_from_dict(json.loads(scene))), json.loads(
        ds.attrs["meta"]
    )


def arrays_to_dataset(arrays: dict, prefix: str = "") -> xr.Dataset:
    """Arrays of any shapes as variables with their own dimension names."""
    data = {}
    for name, a in arrays.items():
        a = np.asarray(a)
        data[prefix + name] = (tuple(f"{prefix}{name}_{k}" for k in range(a.ndim)), a)
    return xr.Dataset(data)


def dataset_arrays(ds: xr.Dataset, prefix: str = "") -> dict:
    """The inverse of `arrays_to_dataset` (numpy arrays, the prefix removed)."""
    n = len(prefix)
    return {k[n:]: np.asarray(v.values) for k, v in ds.data_vars.items() if k.startswith(prefix)}


def write_netcdf_atomic(ds: xr.Dataset, path, groups: dict | None = None) -> None:
    """Write a NetCDF file atomically (`_atomic.atomic_write`), with optional groups
    (name -> Dataset) in the same file."""

    def write(tmp):
        ds.to_netcdf(tmp, engine="h5netcdf")
        for name, g in (groups or {}).items():
            g.to_netcdf(tmp, engine="h5netcdf", group=name, mode="a")

    atomic_write(str(path), write, suffix=".nc.tmp")


def read_netcdf(path, group: str | None = None) -> xr.Dataset:
    """A NetCDF file (or one of its groups) read into memory and closed."""
    with xr.open_dataset(str(path), engine="h5netcdf", group=group) as ds:
        return ds.load()


def group_names(path) -> list[str]:
    with h5py.File(str(path), "r") as f:
        return sorted(k for k, v in f.items() if isinstance(v, h5py.Group))
