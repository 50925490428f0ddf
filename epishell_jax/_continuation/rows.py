"""The rows of a branch (a mixin of `Driver`): one accepted point's numbers, its unknowns
and nodes, and a light copy of its meridian, from the attempt kernel's output."""

from __future__ import annotations

import math

import numpy as np

from .._results import RESULTS
from .lane import OK


class RowAssembly:
    """Methods of `Driver` that turn a kernel output into a branch row."""

    def _row(self, lane, ob, ds, result=None):
        lay, N = self.layout, self.N
        u = ob["ux"]  # the extrapolated point (= ob["u"] without extrapolation)
        th = lambda k: float(u[lay.p(k)]) if k in lay.params else math.nan
        res = int(ob["result"]) if result is None else result
        if res == OK and float(ob["error_estimate"]) > self.opts.rtol:
            res = int(RESULTS.tolerance_not_met._value)
        n_free = len(lay.params) + 2
        return dict(
            control=float(u[N]),
            L=th("L"),
            L1=th("L1"),
            P=th("P") if "P" in lay.params else 0.0,
            fc=th("fc"),
            W0=th("W0"),
            WL=th("WL"),
            volume=float(ob["volume"]),
            area=float(ob["area"]),
            pole_distance=float(u[n_free + 3]),
            neck_radius=float(ob["neck_radius"]),
            max_abs_C=float(ob["max_abs_C"]),
            error_estimate=float(ob["error_estimate"]),
            dparam_ds=float(ob["tau"][N]),
            ds=float(ds),
            newton_steps=int(ob["iters"]),
            mesh_steps=lane.point_steps,
            mesh_segments=self.segments,
            result=res,
            z=np.asarray(ob["u"][:N]).copy(),
            nodes=np.asarray(lane.nodes).copy(),
            meridian=self._meridian(lane, ob),
            self_intersects=bool(ob["self_intersects"]),
            # the branch-point test function (sign, log |det| of the augmented Jacobian)
            bp_sign=float(ob["bp_sign"]),
            bp_logdet=float(ob["bp_logdet"]),
        )

    def _meridian(self, lane, ob, k: int = 64) -> np.ndarray:
        """(k, 3): x, z, s0 at k points uniform in s (a light copy of the shape, for
        diagrams and plots without re-solving)."""
        lay = self.layout
        u = ob["ux"]
        L = float(u[lay.p("L")])
        _, s = self._dense_coordinates(lane, u)
        y = np.asarray(ob["y"])
        s, y = s.reshape(-1), y.reshape(-1, y.shape[-1])
        order = np.argsort(s, kind="stable")
        s, y = s[order], y[order]
        out = np.linspace(0.0, L, k)
        cols = [lay.i("x"), lay.i("z"), lay.i("s0")]
        res = np.stack([np.interp(out, s, y[:, c]) for c in cols], axis=1)
        res[0, 0] = res[-1, 0] = 0.0
        res[0, 1], res[-1, 1] = 0.0, float(u[len(lay.params) + 5])
        return res
