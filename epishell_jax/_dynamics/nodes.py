"""Where the dynamics' nodes go: the mesh monitor (curvature plus the sigmoid transition),
its imbalance, the equidistributed arclengths, and the redistribution of every field to
new nodes by the surface's splines (App. "Time update of the surface" keeps material
nodes; these move them back where a neck or tube has drained them)."""

from __future__ import annotations

import interpax
import jax
import jax.numpy as jnp

from .._collocation.surface import SF, Surface
from .._model.equations import IDX, L0, profile_shape
from .._model.scene import Kind


def mesh_weights(kind: Kind, sv, surf: Surface, sub: int = 4, grade: float = 0.5):
    """The mesh monitor of the node redistribution on a fine grid: `sub` points per node
    interval, fields from the surface's splines. Returns (sf, W): the fine grid and the
    weight int rho ds of each fine interval.

    rho = 1 + (|C_s^s| + |C_phi^phi|) / 2 (2 on the unit sphere; ~ 1 / r in a neck or
    tube of radius r, so that such a feature gets nodes in proportion to its curvature),
    plus for a sigmoid profile the transition weight 56 w |Delta chi(s0)| (exact per
    interval; the 8x concentration of `initial_nodes` relative to the sphere's 2). The
    implied spacing h ~ 1 / rho is then limited to |dh/ds| <= `grade` (h in units of the
    real node spacing), so that neighbouring intervals differ by a factor of at most
    ~(1 + grade / 2) / (1 - grade / 2) (5/3 at the default 0.5)."""

    s = surf.s
    n = s.shape[0] - 1
    frac = jnp.arange(sub) / sub
    sf = jnp.concatenate([(s[:-1, None] + jnp.diff(s)[:, None] * frac[None]).ravel(), s[-1:]])
    sp = surf.spline()
    y = jnp.concatenate(
        [sp.on_intervals(frac).reshape(n * sub, -1), sp.on_intervals(jnp.ones(1))[-1]], axis=0
    )
    Cp = y[:, SF["Cp"]]
    Css = y[:, SF["C"]] - Cp
    rho = 1.0 + 0.5 * (jnp.abs(Css) + jnp.abs(Cp))
    hf = jnp.diff(sf)
    W = hf * 0.5 * (rho[1:] + rho[:-1])
    if kind.profile == "sigmoid":
        w = sv[IDX["width"]] * L0
        chi, _ = profile_shape(kind, y[:, SF["s0"]], 1.0, sv)
        W = W + 2.0 * 7.0 * 4.0 * w * jnp.abs(jnp.diff(chi))
    # grading: h_i <= h_j + c |s_i - s_j| with h = hf / W (the local spacing up to the
    # normalisation) and c = grade * n / sum(W) (so that the bound is `grade` in units
    # of the real spacing, sum(W) / n per unit weight)
    h0 = hf / W
    mid = 0.5 * (hf[1:] + hf[:-1])

    def sweep(h, step, c):
        def f(prev, xs):
            hi, d = xs
            hi = jnp.minimum(hi, prev + c * d)
            return hi, hi

        first, rest = h[0], h[1:]
        _, out = jax.lax.scan(f, first, (rest, step))
        return jnp.concatenate([first[None], out])

    # the limit raises sum(W), which tightens c: a few rounds from the unlimited h0
    hloc = h0
    for _ in range(3):
        c = grade * n / jnp.sum(hf / hloc)
        hloc = sweep(h0, mid, c)
        hloc = sweep(hloc[::-1], mid[::-1], c)[::-1]
    return sf, hf / hloc


def mesh_imbalance(W, n_intervals: int):
    """max over the `n_intervals` node intervals of |log(W_i / mean)| (W_i the weight of
    interval i, summed from the fine weights of `mesh_weights`): 0 for an
    equidistributed mesh."""
    Wi = W.reshape(n_intervals, -1).sum(axis=1)
    return jnp.max(jnp.abs(jnp.log(Wi / jnp.mean(Wi))))


def equidistributed(sf, W, n_nodes: int):
    """Arclengths of `n_nodes` nodes with equal shares of the weights W on the grid sf."""
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(W)])
    s_new = jnp.interp(jnp.linspace(0.0, 1.0, n_nodes) * cum[-1], cum, sf)
    return s_new.at[0].set(sf[0]).at[-1].set(sf[-1])


def redistribute(surf: Surface, s_new, nem=None):
    """Carry every field to the nodes `s_new` (same count, poles kept) by the surface's
    cubic splines (`Surface.spline`: x, z clamped to the pole slopes, the rest
    not-a-knot). The reference arclength s0 is one of the fields, so the activity
    profile stays attached to the material. `nem` (N+1, 2) nodal (q, w), the start of
    the next nematic solve, is carried by a cubic spline. Returns (surface, nem)."""
    s = surf.s
    y = surf.spline()(s_new)
    n = s.shape[0]
    pole = jnp.zeros(n, bool).at[0].set(True).at[-1].set(True)
    y = y.at[:, SF["x"]].set(jnp.where(pole, 0.0, y[:, SF["x"]]))
    y = y.at[:, SF["psi"]].set(y[:, SF["psi"]].at[0].set(0.0).at[-1].set(jnp.pi))
    for k in ("z", "s0"):
        y = y.at[:, SF[k]].set(
            y[:, SF[k]].at[0].set(surf.y[0, SF[k]]).at[-1].set(surf.y[-1, SF[k]])
        )
    if nem is not None:
        with jax.numpy_dtype_promotion("standard"):
            nem = interpax.CubicSpline(s, nem, axis=0, check=False)(s_new)
        nem = nem.at[0, 0].set(0.0).at[-1, 0].set(0.0)
    return Surface(s=s_new, y=y), nem
