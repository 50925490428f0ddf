"""An axisymmetric surface at material nodes, its cubic splines in s, and the fields at
the collocation points of every node interval (the input of the velocity BVP and of the
nematic field)."""

from __future__ import annotations

import equinox as eqx
import interpax
import jax
import jax.numpy as jnp

#: columns of the surface state carried at the nodes
SURFACE_FIELDS = ("x", "z", "psi", "C", "dC", "Cp", "u", "s0")
SF = {k: i for i, k in enumerate(SURFACE_FIELDS)}


class Surface(eqx.Module):
    """An axisymmetric surface given at material nodes (Lagrangian points).

    `s`: (N+1,) arclength of the nodes, s[0] = 0 (south pole), s[-1] = L (north pole).
    `y`: (N+1, 8) the fields `SURFACE_FIELDS` at the nodes: x, z, psi, C = C_k^k,
    dC = d_s C_k^k, Cp = C_phi^phi, the area strain u and the reference arclength s0.
    Between the nodes the fields are cubic splines in s (interpax): x and z clamped to
    the pole slopes d_s x = cos psi = +-1, d_s z = sin psi = 0 (so that x / (s - s_pole)
    tends to the right limit and the singular coefficients cos psi / x keep their exact
    local exponents), the other fields not-a-knot.
    """

    s: jax.Array
    y: jax.Array

    @property
    def L(self):
        return self.s[..., -1]

    def spline(self):
        return _SurfaceSpline(self.s, self.y)


def on_intervals(spline, frac, nu: int = 0):
    """Evaluate an interpax spline (axis 0) at s_i + frac_j h_i in every knot interval i:
    (N, len(frac), ...). The interval of each point is known, so this skips the
    `searchsorted` of `spline(r)` (a sequential loop on the CPU)."""
    c = spline.c  # (4, N, ...): cubic coefficients, highest power first
    frac = jnp.asarray(frac)
    t = jnp.diff(spline.x)[:, None] * frac[None]  # (N, m)
    t = t.reshape(t.shape + (1,) * (c.ndim - 2))
    c3, c2, c1, c0 = (ci[:, None] for ci in c)
    if nu == 0:
        return ((c3 * t + c2) * t + c1) * t + c0
    if nu == 1:
        return (3 * c3 * t + 2 * c2) * t + c1
    raise ValueError("nu must be 0 or 1")


def at_nodes(spline, nu: int = 0):
    """An interpax spline (axis 0) or its derivative at its own knots."""
    inner = on_intervals(spline, jnp.zeros(1), nu)[:, 0]
    last = on_intervals(spline, jnp.ones(1), nu)[-1:, 0]
    return jnp.concatenate([inner, last], axis=0)


class _SurfaceSpline:
    def __init__(self, s, y):
        xz = y[:, :2]
        d0 = jnp.array([1.0, 0.0])
        dL = jnp.array([-1.0, 0.0])
        # interpax mixes integer and float arrays internally (clamped end conditions)
        with jax.numpy_dtype_promotion("standard"):
            self.xz = interpax.CubicSpline(s, xz, axis=0, bc_type=((1, d0), (1, dL)), check=False)
            self.rest = interpax.CubicSpline(s, y[:, 2:], axis=0, check=False)

    def __call__(self, r, nu=0):
        with jax.numpy_dtype_promotion("standard"):
            return jnp.concatenate([self.xz(r, nu=nu), self.rest(r, nu=nu)], axis=-1)

    def on_intervals(self, frac, nu=0):
        """(N, len(frac), 8): the fields at s_i + frac_j h_i (see `on_intervals`)."""
        return jnp.concatenate(
            [on_intervals(self.xz, frac, nu), on_intervals(self.rest, frac, nu)], axis=-1
        )


def sphere_surface(nodes_s0: jax.Array) -> Surface:
    """The undeformed unit sphere on nodes at reference arclengths `nodes_s0` (0 ... pi)."""
    s = jnp.asarray(nodes_s0, dtype=jnp.float64)
    one = jnp.ones_like(s)
    y = jnp.stack(
        [jnp.sin(s), 1.0 - jnp.cos(s), s, 2.0 * one, 0.0 * one, one, 0.0 * one, s], axis=-1
    )
    y = y.at[0, SF["x"]].set(0.0).at[-1, SF["x"]].set(0.0)
    return Surface(s=s, y=y)


def geometry_at(surf: Surface, frac):
    """Surface fields (dict of (N, len(frac)) arrays) at the points s_i + frac_j h_i of
    every node interval, including d_s u from the spline derivative."""
    sp = surf.spline()
    vals = sp.on_intervals(frac)
    d = {k: vals[..., i] for k, i in SF.items()}
    d["du"] = sp.on_intervals(frac, nu=1)[..., SF["u"]]
    return d
