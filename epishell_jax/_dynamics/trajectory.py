"""`Trajectory`: the saved states of an `evolve` run, and its NetCDF form."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from .._io import tag, untag, write_netcdf_atomic
from .._model.scene import Scene
from .options import EvolveOptions


@dataclass
class Trajectory:
    """Saved states of an `evolve` run (numpy arrays; a leading batch axis B for a
    stacked batch of scenes).

    - `t`: (.., T) times of the saved states (a stopped lane repeats its last state;
      `saved` (.., T) marks the states that lane really reached).
    - `s`: (.., T, N+1) arclength of the material nodes; `fields[name]`: (.., T, N+1) for
      x, z, psi, C, dC, Cp, u, s0, and for nematic scenes q, w = d_s q;
      `velocity[name]`: (.., T, N+1) for vs, dvs, tns, mss, vn, dvn.
    - `observables[name]`: (.., T) for P, fc, dVdt, zc, volume, area, pole_distance,
      equator_radius (the largest x), neck_radius (NaN without an interior minimum of x),
      max_vn.
    - `stop_reason`: one of "t_end", "relaxed", "neck", "self_contact", "max_steps",
      "failed" (a list for a batch); `t_stop`, `steps`, `rejected`, `remeshes` (node
      redistributions; 0 with `evolve(remesh=None)`), `solves` (velocity solves: the
      cost of the run).
    - `options`: the run's `EvolveOptions` (`save_every` resolved).
    """

    scene: Scene
    t: np.ndarray
    saved: np.ndarray
    s: np.ndarray
    fields: dict
    velocity: dict
    observables: dict
    stop_reason: str | list
    t_stop: np.ndarray
    steps: np.ndarray
    rejected: np.ndarray
    remeshes: np.ndarray | None = None
    solves: np.ndarray | None = None
    options: EvolveOptions = field(repr=False, default=None)

    @property
    def batched(self) -> bool:
        return self.t.ndim == 2

    def __getitem__(self, i: int) -> Trajectory:
        if not self.batched:
            raise TypeError("only a batched Trajectory can be indexed")
        return Trajectory(
            scene=self.scene[i],
            t=self.t[i],
            saved=self.saved[i],
            s=self.s[i],
            fields={k: v[i] for k, v in self.fields.items()},
            velocity={k: v[i] for k, v in self.velocity.items()},
            observables={k: v[i] for k, v in self.observables.items()},
            stop_reason=self.stop_reason[i],
            t_stop=self.t_stop[i],
            steps=self.steps[i],
            rejected=self.rejected[i],
            remeshes=None if self.remeshes is None else self.remeshes[i],
            solves=None if self.solves is None else self.solves[i],
            options=self.options,
        )

    @property
    def final(self) -> dict:
        """The last saved state: s and the fields (numpy), as a dict: a dynamic state
        is not a steady one, so unlike the `final` of the other results it is no
        `SteadyState` (`delta_shape(tr.final, steady)` compares the two)."""
        if self.batched:
            raise TypeError("index a batched Trajectory first")
        d = {k: v[-1] for k, v in self.fields.items()}
        d["s"] = self.s[-1]
        return d

    def summary(self) -> dict:
        """Why and when the run stopped, and its final observables (JSON-ready)."""
        if self.batched:
            raise TypeError("index a batched Trajectory first")
        last = {k: float(np.asarray(v)[-1]) for k, v in self.observables.items()}
        return {
            "stop_reason": self.stop_reason,
            "t_stop": float(self.t_stop),
            "steps": int(self.steps),
            "rejected": int(self.rejected),
            "remeshes": int(self.remeshes if self.remeshes is not None else 0),
            "solves": None if self.solves is None else int(self.solves),
            "saved": int(np.sum(self.saved)),
            **{k: (None if math.isnan(v) else v) for k, v in last.items()},
        }

    def to_xarray(self) -> xr.Dataset:
        """Dims (time, node), with a leading `lane` for a batch: `s` is a variable of
        (time, node). The nodes are material between redistributions (`evolve(remesh=...)`,
        counted in `remeshes`); the reference arclength `s0` of each node tells where its
        material came from. Observables are variables of (time,); `v_<name>` the
        velocity fields."""
        lead = ("lane",) if self.batched else ()
        tn, t = (*lead, "time", "node"), (*lead, "time")
        data = {"s": (tn, self.s), "t": (t, self.t), "saved": (t, self.saved.astype(np.int8))}
        data.update({k: (tn, v) for k, v in self.fields.items()})
        data.update({"v_" + k: (tn, v) for k, v in self.velocity.items()})
        data.update({k: (t, np.asarray(v)) for k, v in self.observables.items()})
        data.update(
            t_stop=(lead, np.asarray(self.t_stop)),
            steps=(lead, np.asarray(self.steps)),
            rejected=(lead, np.asarray(self.rejected)),
        )
        for name in ("remeshes", "solves"):
            if getattr(self, name) is not None:
                data[name] = (lead, np.asarray(getattr(self, name)))
        ds = xr.Dataset(data)
        o = self.options
        opts = None if o is None else {f.name: getattr(o, f.name) for f in dataclasses.fields(o)}
        meta = dict(
            stop_reason=self.stop_reason,
            fields=list(self.fields),
            velocity=list(self.velocity),
            observables=list(self.observables),
            options=opts,
        )
        return tag(ds, "Trajectory", self.scene, meta)

    def to_netcdf(self, path) -> None:
        write_netcdf_atomic(self.to_xarray(), path)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset) -> Trajectory:
        scene, meta = untag(ds, "Trajectory")
        v = lambda k: np.asarray(ds[k].values)
        opts = meta["options"]
        names = {f.name for f in dataclasses.fields(EvolveOptions)}
        if opts is not None and set(opts) == names - {"scheme"}:
            opts = {**opts, "scheme": "doubling"}  # written before there was a choice
        if opts is not None and set(opts) == names:
            opts = EvolveOptions(
                **{k: tuple(x) if isinstance(x, list) else x for k, x in opts.items()}
            )
        else:
            # files written before Trajectory held EvolveOptions stored the kernel's
            # internal options: their arrays load, their options do not
            opts = None
        return cls(
            scene=scene,
            t=v("t"),
            saved=v("saved").astype(bool),
            s=v("s"),
            fields={k: v(k) for k in meta["fields"]},
            velocity={k: v("v_" + k) for k in meta["velocity"]},
            observables={k: v(k) for k in meta["observables"]},
            stop_reason=meta["stop_reason"],
            t_stop=v("t_stop"),
            steps=v("steps"),
            rejected=v("rejected"),
            remeshes=v("remeshes") if "remeshes" in ds else None,
            solves=v("solves") if "solves" in ds else None,
            options=opts,
        )
