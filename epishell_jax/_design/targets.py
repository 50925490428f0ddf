"""Design targets: the meridian at normalised arclengths, the indentation depth, and the
residual vector of a target (observables, a meridian, or a user function), validated."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .._steady.state import SteadyState

#: observables a target dict may name (attributes of `SteadyState`)
OBSERVABLES = ("L", "L1", "P", "volume", "area", "pole_distance")


def meridian_at(state: SteadyState, sigma):
    """(x, z) of the meridian at the normalised arclengths sigma = s / L in [0, 1].

    Cubic Hermite interpolation of the dense output with the exact slopes dx/ds = cos psi,
    dz/ds = sin psi: C^1 and differentiable in the state (for any sigma, (M n) points).
    """
    lay = state.layout
    s = state.s_grid
    y = state.y_grid
    flat_s = jnp.concatenate([s[0], s[1:, 1:].reshape(-1)])
    flat_y = jnp.concatenate([y[0], y[1:, 1:].reshape(-1, lay.n)])
    x, z, psi = (flat_y[:, lay.i(k)] for k in ("x", "z", "psi"))
    sq = jnp.clip(jnp.asarray(sigma) * state.L, flat_s[0], flat_s[-1])
    i = jnp.clip(
        jnp.searchsorted(jax.lax.stop_gradient(flat_s), jax.lax.stop_gradient(sq)) - 1,
        0,
        flat_s.shape[0] - 2,
    )
    h = flat_s[i + 1] - flat_s[i]
    u = (sq - flat_s[i]) / h
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2

    def herm(v, dv):
        return h00 * v[i] + h10 * h * dv[i] + h01 * v[i + 1] + h11 * h * dv[i + 1]

    return herm(x, jnp.cos(psi)), herm(z, jnp.sin(psi))


def indentation_depth(state: SteadyState):
    """Depth of an invagination at the south pole: -z at the lowest point of the rim, the
    first s > 0 where psi changes from negative to positive (z = 0 at the south pole);
    0 when the south pole is the lowest point (psi > 0 from the pole on).

    psi is interpolated linearly between dense points to locate the rim and z is read
    there by `meridian_at`; since dz/ds = sin psi = 0 at the rim, the position error
    enters z only at second order. Differentiable (piecewise smooth in the parameters).
    """
    lay = state.layout
    s = state.s_grid
    y = state.y_grid
    flat_s = jnp.concatenate([s[0], s[1:, 1:].reshape(-1)])
    psi = jnp.concatenate([y[0, :, lay.i("psi")], y[1:, 1:, lay.i("psi")].reshape(-1)])
    up = (psi[:-1] < 0) & (psi[1:] >= 0)
    k = jnp.argmax(up)
    a = psi[k] / (psi[k] - psi[k + 1])
    s_rim = flat_s[k] + a * (flat_s[k + 1] - flat_s[k])
    _, z_rim = meridian_at(state, s_rim / state.L)
    return jnp.where(jnp.any(up), -z_rim, 0.0)


def resample(x, z, n):
    """A polyline (x, z) resampled at n points uniform in normalised arclength."""
    d = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(z)))])
    sig = np.linspace(0.0, 1.0, n)
    return sig, np.interp(sig * d[-1], d, x), np.interp(sig * d[-1], d, z)


def residual_fn(target, loss, n_points):
    """(state -> residual vector, description) from the target."""
    if callable(loss):
        return lambda st: jnp.atleast_1d(jnp.asarray(loss(st), dtype=jnp.float64)), "custom"
    if isinstance(target, dict):
        names = tuple(target)
        vals = jnp.asarray([float(target[k]) for k in names])
        return (lambda st: jnp.stack([getattr(st, k) for k in names]) - vals), "observables"
    if isinstance(target, SteadyState):
        # the same interpolation on both sides: no resampling bias
        sig = jnp.linspace(0.0, 1.0, n_points)
        xs, zs = (jnp.asarray(np.asarray(a)) for a in meridian_at(target, sig))
    else:
        xt, zt = (np.asarray(a, dtype=float) for a in target)
        sig, xs, zs = (jnp.asarray(a) for a in resample(xt, zt, n_points))
    w = 1.0 / math.sqrt(n_points)

    def curve(st):
        # distance of the two curves at equal normalised arclength: depends on the curves
        # only, not on how either is parametrised (material s0, mesh)
        x, z = meridian_at(st, sig)
        return w * jnp.concatenate([x - xs, z - zs])

    return curve, "meridian"


def check_target(scene, target, loss, n_points):
    if callable(loss):
        if target is not None:
            raise ValueError("target must be None when loss is a residual function")
        return
    if loss != "squares":
        raise ValueError(f"loss must be 'squares' or a callable state -> residual, got {loss!r}")
    if isinstance(target, dict):
        if not target:
            raise ValueError("target: an empty dict")
        for k, v in target.items():
            if k not in OBSERVABLES:
                raise ValueError(f"target: unknown observable {k!r} (one of {OBSERVABLES})")
            if k == "L1" and not scene.kind.split:
                raise ValueError("target: 'L1' exists only for a split (step, la < 1) scene")
            if not isinstance(v, int | float | np.floating) or not math.isfinite(v):
                raise ValueError(f"target[{k!r}] must be a finite number, got {v!r}")
        return
    if isinstance(target, SteadyState):
        if target.batched:
            raise ValueError("target: a batched SteadyState; index it first")
        return
    if isinstance(target, tuple) and len(target) == 2:
        x, z = (np.asarray(a) for a in target)
        if x.ndim != 1 or x.shape != z.shape or x.size < 3:
            raise ValueError("target: a meridian (x, z) needs two 1-D arrays of equal length >= 3")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise ValueError("target: the meridian (x, z) must be finite")
        return
    raise ValueError(
        "target must be a dict {observable: value}, a meridian (x, z) or a "
        f"SteadyState, got {type(target).__name__}"
    )
