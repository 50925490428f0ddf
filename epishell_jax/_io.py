"""Datasets: xarray / NetCDF output, written atomically."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ._atomic import atomic_write
from ._model.scene import NUMERIC_FIELDS


def steady_to_xarray(sol, n: int = 400) -> xr.Dataset:
    """The sampled profiles of a steady state (coordinate s) and its observables (attrs)."""
    prof = sol.sample(n)
    s = prof.pop("s")
    ds = xr.Dataset({k: ("s", np.asarray(v)) for k, v in prof.items()}, coords={"s": s})
    summary = sol.summary()
    for k, v in summary.items():
        ds.attrs[k] = "none" if v is None else (int(v) if isinstance(v, bool) else v)
    scene = sol.scene
    ds.attrs["scene"] = json.dumps(scene_to_dict(scene))
    return ds


def scene_to_dict(scene) -> dict:

    d = {f: float(np.asarray(getattr(scene, f))) for f in NUMERIC_FIELDS}
    d.update(profile=scene.profile, volume=scene.volume)
    if scene.coefficients is not None:
        d["coefficients"] = np.asarray(scene.coefficients, dtype=float).tolist()
    return d


def write_netcdf_atomic(ds: xr.Dataset, path: str) -> None:
    """Write a NetCDF file atomically (`_atomic.atomic_write`)."""
    atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf"), suffix=".nc.tmp")
