"""`DesignResult`: the outcome of `design`, and its NetCDF form."""

from __future__ import annotations

import dataclasses

import numpy as np
import xarray as xr

from .._io import tag, untag, write_netcdf_atomic
from .._model.scene import Scene
from .._steady.state import SteadyState


@dataclasses.dataclass(frozen=True)
class DesignResult:
    """Outcome of `design`.

    - `scene`, `state`: the final scene and its steady state.
    - `params`: the final parameter vector, in the order of `names`.
    - `names`: the parameter names (a "coefficients" entry is expanded to
      "coefficients[k]").
    - `history`: dict of numpy arrays, one row an iteration (index 0 the start): `loss`,
      `params` (n, P), `grad_norm` (|J^T r| or |grad loss|), `accepted` (bool).
    - `converged`, `message`: why the iteration stopped.
    """

    scene: Scene
    state: SteadyState
    params: np.ndarray
    names: tuple[str, ...]
    history: dict
    converged: bool
    message: str

    @property
    def loss(self) -> float:
        return float(self.history["loss"][-1])

    @property
    def final(self) -> SteadyState:
        """The steady state at the final parameters (the same as `state`)."""
        return self.state

    def summary(self) -> dict:
        return {
            "loss": self.loss,
            "params": {n: float(v) for n, v in zip(self.names, self.params, strict=True)},
            "iterations": len(self.history["loss"]) - 1,
            "converged": bool(self.converged),
            "message": self.message,
        }

    def to_xarray(self) -> xr.Dataset:
        """The history (dim iteration) and final parameters; the state is the group
        `state` of `to_netcdf`'s file."""
        h = self.history
        data = {"params": ("param", np.asarray(self.params, dtype=float))}
        for k, v in h.items():
            v = np.asarray(v)
            dims = ("iteration", "param")[: v.ndim]
            data["history_" + k] = (dims, v.astype(np.int8) if v.dtype == bool else v)
        ds = xr.Dataset(data, coords={"param": list(self.names)})
        meta = dict(
            converged=bool(self.converged),
            message=self.message,
            bools=[k for k, v in h.items() if np.asarray(v).dtype == bool],
        )
        return tag(ds, "DesignResult", self.scene, meta)

    def to_netcdf(self, path) -> None:
        write_netcdf_atomic(self.to_xarray(), path, groups={"state": self.state.to_xarray()})

    @classmethod
    def from_xarray(cls, ds: xr.Dataset, groups: dict) -> DesignResult:
        scene, meta = untag(ds, "DesignResult")
        history = {
            k[len("history_") :]: np.asarray(v.values)
            for k, v in ds.data_vars.items()
            if k.startswith("history_")
        }
        for k in meta["bools"]:
            history[k] = history[k].astype(bool)
        return cls(
            scene=scene,
            state=SteadyState.from_xarray(groups["state"]),
            params=np.asarray(ds["params"].values),
            names=tuple(str(n) for n in ds["param"].values),
            history=history,
            converged=meta["converged"],
            message=meta["message"],
        )
