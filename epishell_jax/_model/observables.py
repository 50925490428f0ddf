"""Shape observables computed inside jit from the dense meridian (vmappable)."""

from __future__ import annotations

import jax.numpy as jnp


def neck_radius_of(s, x, psi):
    """Smallest interior local minimum of x(s), refined by a parabola; NaN if none.

    `s`, `x` are the meridian points in increasing s without duplicates; the poles (end
    points) are excluded.
    """
    del psi
    xm, x0, xp = x[:-2], x[1:-1], x[2:]
    sm, s0, sp = s[:-2], s[1:-1], s[2:]
    is_min = (x0 <= xm) & (x0 < xp)
    # parabola through the three points
    d1 = (x0 - xm) / (s0 - sm)
    d2 = (xp - x0) / (sp - s0)
    c2 = (d2 - d1) / (sp - sm)
    c2 = jnp.where(c2 > 0, c2, 1.0)
    smin = 0.5 * (s0 + sm) - d1 / (2 * c2)
    smin = jnp.clip(smin, sm, sp)
    xmin = x0 + d1 * (smin - s0) + c2 * (smin - s0) * (smin - sm)
    xmin = jnp.minimum(xmin, x0)
    val = jnp.where(is_min, xmin, jnp.inf)
    best = jnp.min(val)
    return jnp.where(jnp.isfinite(best), best, jnp.nan)


def self_intersects_of(x, z, pole_distance):
    """True if the surface passes through itself: the meridian crosses the axis (x <= 0
    inside), the poles have passed each other, or two pieces of the meridian cross."""
    axis = jnp.any(x[1:-1] <= 0.0)
    poles = pole_distance <= 0.0
    # segment-segment crossings of the polyline (x, z), non-adjacent pairs
    ax, az, bx, bz = x[:-1], z[:-1], x[1:], z[1:]

    def orient(px, pz, qx, qz, rx, rz):
        # the sine of the angle at p (scale-free), so that round-off on nearly collinear
        # tiny segments (at the poles, in thin tubes) cannot fake a crossing
        a = (qx - px) * (rz - pz) - (qz - pz) * (rx - px)
        n = jnp.hypot(qx - px, qz - pz) * jnp.hypot(rx - px, rz - pz)
        return a / jnp.where(n > 0, n, 1.0)

    o1 = orient(ax[:, None], az[:, None], bx[:, None], bz[:, None], ax[None], az[None])
    o2 = orient(ax[:, None], az[:, None], bx[:, None], bz[:, None], bx[None], bz[None])
    o3 = orient(ax[None], az[None], bx[None], bz[None], ax[:, None], az[:, None])
    o4 = orient(ax[None], az[None], bx[None], bz[None], bx[:, None], bz[:, None])
    tol = 1e-12
    cross = (o1 * o2 < -tol) & (o3 * o4 < -tol)
    m = ax.shape[0]
    i = jnp.arange(m)
    far = jnp.abs(i[:, None] - i[None]) > 1
    return axis | poles | jnp.any(cross & far)
