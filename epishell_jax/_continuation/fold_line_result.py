"""`FoldLine`: a fold of a branch continued in a second parameter, as `es.fold_line`
returns it (arrays, interpolation in its arclength, files)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

from .._io import tag, untag, write_netcdf_atomic
from .._model.scene import Scene
from .branch import Event

#: the stop reasons of a fold line
FOLD_LINE_STOPS = ("reached", "turned", "max_steps", "newton_failed")


@dataclass(frozen=True)
class FoldLine:
    """A fold of a branch continued in a second parameter (`es.fold_line`).

    - `along` (rows,): the values of the second parameter `along_param` (e.g. la);
    - `control` (rows,): the fold's value of the branch's control `param` there;
    - `arclength` (rows,): the distance along the line (the norm of its steps:
      |dz|^2 / N + dcontrol^2 + dalong^2), and `slopes` (rows, 2) the derivatives of
      (along, control) in it, with which `at` interpolates;
    - `L` (rows,): the meridian length of the fold's shape;
    - `z` (rows, N): the shooting unknowns of each point, on the mesh of the fold row
      (`segments`, `steps`, `nodes`; a fold is where the fixed-control solve is
      singular, so these are not rebuilt into `SteadyState`s);
    - `stop_reason`: "reached" (`to` reached), "turned" (the line turns back in `along`:
      the branch's fold meets another one and both vanish), "max_steps" or
      "newton_failed"; `events`: the turn, if any (`Event(kind="turn")`).

    `at(value)` interpolates the control at a value of `along` on the part of the line
    from its start to its first turn."""

    along: np.ndarray
    control: np.ndarray
    arclength: np.ndarray
    slopes: np.ndarray
    L: np.ndarray
    z: np.ndarray
    nodes: np.ndarray
    scene: Scene
    param: str
    along_param: str
    segments: int
    steps: int
    eps: float
    rtol: float
    stop_reason: str
    events: tuple = ()

    def __len__(self) -> int:
        return len(self.along)

    def _monotone(self) -> int:
        """Rows of the first part of the line that is monotone in `along`."""
        d = np.sign(np.diff(self.along))
        if len(d) == 0:
            return len(self)
        turn = np.flatnonzero(d != d[0])
        return int(turn[0]) + 1 if turn.size else len(self)

    def at(self, value: float) -> float:
        """The fold's control value at `along_param = value`, on the part of the line from
        its start to its first turn. Both coordinates are interpolated in the line's
        arclength (cubic Hermite, with the points' tangents), which stays smooth where
        the line is steep in `along` (next to a turn the control goes like a square root
        of the distance in `along`). Raises `ValueError` outside that part of the
        line."""
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ValueError(f"value must be a number, got {value!r}")
        n = self._monotone()
        a, c = self.along[:n], self.control[:n]
        lo, hi = float(min(a[0], a[-1])), float(max(a[0], a[-1]))
        if not lo <= value <= hi:
            raise ValueError(
                f"value: {self.along_param} = {value} is outside the fold line's "
                f"range [{lo:.6g}, {hi:.6g}]"
            )
        if n == 1:
            return float(c[0])
        from scipy.interpolate import CubicHermiteSpline
        from scipy.optimize import brentq

        s = self.arclength[:n]
        sa = CubicHermiteSpline(s, a, self.slopes[:n, 0])
        sc = CubicHermiteSpline(s, c, self.slopes[:n, 1])
        key, v = (a, value) if a[-1] > a[0] else (-a, -value)  # increasing for searchsorted
        k = int(np.clip(np.searchsorted(key, v), 1, n - 1))
        for j in (k - 1, k):  # a point of the line (its ends land exactly)
            if a[j] == value:
                return float(c[j])
        root = brentq(lambda t: float(sa(t)) - value, s[k - 1], s[k], xtol=1e-14)
        return float(sc(root))

    def scene_at(self, i: int) -> Scene:
        return self.scene.replace(
            **{self.param: float(self.control[i]), self.along_param: float(self.along[i])}
        )

    def summary(self) -> dict:
        return {
            "param": self.param,
            "along": self.along_param,
            "points": len(self),
            "stop_reason": self.stop_reason,
            "along_range": [float(np.min(self.along)), float(np.max(self.along))],
            "control_start": float(self.control[0]),
            "control_end": float(self.control[-1]),
            "events": [(e.kind, e.value) for e in self.events],
        }

    def to_xarray(self) -> xr.Dataset:
        ds = xr.Dataset(
            {
                "along": ("point", self.along),
                "control": ("point", self.control),
                "arclength": ("point", self.arclength),
                "slopes": (("point", "pair"), self.slopes),
                "L": ("point", self.L),
                "z": (("point", "unknown"), self.z),
                "nodes": ("node", self.nodes),
            }
        )
        meta = dict(
            param=self.param,
            along_param=self.along_param,
            segments=self.segments,
            steps=self.steps,
            eps=self.eps,
            rtol=self.rtol,
            stop_reason=self.stop_reason,
            events=[list(e) for e in self.events],
        )
        return tag(ds, "FoldLine", self.scene, meta)

    def to_netcdf(self, path) -> None:
        write_netcdf_atomic(self.to_xarray(), path)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset) -> FoldLine:
        scene, meta = untag(ds, "FoldLine")
        events = tuple(Event(k, float(v), int(r), bool(t)) for k, v, r, t in meta.pop("events"))
        names = ("along", "control", "arclength", "slopes", "L", "z", "nodes")
        arrays = {k: np.asarray(ds[k].values) for k in names}
        return cls(**arrays, scene=scene, events=events, **meta)
