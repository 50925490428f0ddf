"""Continuation of steady branches: natural-parameter steps, then pseudo-arclength.

A point of the branch is u = (z, p): the shooting unknowns and the control parameter.
One *attempt* solves the augmented system

    R(z; p) = 0,        c . (u - u0) = g

by Newton from a predictor, where (c, g) = (e_p, dp) for a natural-parameter step and
(W tau0, ds) for a pseudo-arclength step (W: the weights of the arclength norm, tau0: the
tangent at u0). The tangent at the new point is the null vector of [dR/dz, dR/dp]
(computed from the Jacobian, `jax.jacfwd` per segment and one `jax.jvp` for dR/dp,
factored by block elimination along the meridian, `_blocksolve`),
normalised in the W-norm and oriented along tau0. Every attempt of every lane is one call
of the same compiled, vmapped kernel, so a whole shape diagram is one batched computation;
the step-size control, events and refinement of events are done per lane between calls
(plain numpy on a few numbers per lane).

The W-norm weighs the control parameter with 1 and every shooting unknown with 1/N, so
the arclength measures changes of the branch, not the number of nodes (the paper uses
only a subset of the parameters, App. "Construction of solution branches").
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import _equations as eq
from ._blocksolve import factor
from ._equations import Layout
from ._results import RESULTS
from ._scene import Kind
from ._shooting import ShootingProblem
from ._steady import observe


def weights(prob: ShootingProblem) -> np.ndarray:
    """The diagonal weights W of the arclength norm, for u = (z, p): 1 for the control
    parameter, 1/N for each of the N shooting unknowns, so that |du|_W^2 = dp^2 +
    mean(dz^2) (as BifurcationKit's default). Where the branch is a graph over the
    parameter the arclength is ~ the parameter step; at a fold it is the RMS change of
    the unknowns."""
    w = np.full(prob.size + 1, 1.0 / prob.size)
    w[-1] = 1.0
    return w


#: a chord corrector iteration that contracts worse than this asks for a fresh Jacobian
REUSE_THETA = 0.3


@functools.lru_cache(maxsize=32)
def step_kernel(kind: Kind, M: int, n: int, param_index: int, newton_tol: float,
                max_iter: int):
    """The compiled attempt for a batch of lanes (every argument, the mesh included, has
    a leading lane axis): (u_pred, u0, tau0, c, g, sv, mesh, fac0, have) -> dict
    (`fac0`, "fac": the leaves of the factors).

    The corrector is a chord iteration: it solves with factored augmented Jacobians
    `fac0` (lanes with `have`; the lane's last point's, which the previous attempt
    returned) and linearises afresh only where a lane's corrections contract by less
    than `REUSE_THETA` (or it has none). The choice is made for the whole batch
    (`lax.cond` on "any lane needs one", outside `vmap`), so an iteration without a
    request costs residuals only. After the corrector one linearisation at the new
    points gives the tangents, the error estimates and the next attempt's factors
    (returned as "fac")."""
    prob = ShootingProblem(Layout(kind), M, n)
    N = prob.size
    W = jnp.asarray(weights(prob))

    def with_param(sv, p):
        return sv.at[param_index].set(p)

    def lin(u, sv, mesh):
        """Residual, the factored Jacobian [dR/dz, dR/dp] (block elimination, the control
        parameter as one more global column)."""
        z, p = u[:N], u[N]
        svp = with_param(sv, p)
        e = jnp.zeros_like(sv).at[param_index].set(1.0)
        _, Jp = jax.jvp(lambda s: prob.residual(z, s, mesh), (svp,), (e,))
        F, bs, _ = prob.linearise_blocks(z, svp, mesh, extra=Jp[:, None])
        return F, factor(bs)

    def res(u, sv, mesh):
        return prob.residual(u[:N], with_param(sv, u[N]), mesh)

    vlin = jax.vmap(lambda u, sv, mesh: lin(u, sv, mesh)[1])
    vres = jax.vmap(res)
    vsolve = jax.vmap(lambda f, F, c, b: f.solve_bordered(F, c, b))

    def select(mask, a, b):
        return jax.tree.map(
            lambda x, y: jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y),
            a, b)

    def refreshed(need, u, sv, mesh, fac):
        return jax.lax.cond(jnp.any(need), lambda: select(need, vlin(u, sv, mesh), fac),
                            lambda: fac)

    def finish(u, it, last, converged, tau0, c, sv, mesh, fac):
        # tangent: [dR/du; c] t = [0; 1], then W-normalised and oriented along tau0
        t = fac.solve_bordered(jnp.zeros(prob.rows), c, 1.0)
        t = t / jnp.sqrt(jnp.sum(W * t * t))
        t = jnp.where(jnp.sum(W * t * tau0) < 0, -t, t)
        z, p = u[:N], u[N]
        svp = with_param(sv, p)
        obs = observe(prob, z, svp, mesh, with_error=False)
        obs.pop("s")
        # error estimate through the augmented system: at a fold dR/dz is singular, but
        # the branch point is well determined by [dR/dz, dR/dp; c]
        local, E = prob.local_error(z, svp, mesh, E=obs.pop("ends"))
        du = fac.solve_bordered(prob.propagate_local(z, E, svp, local), c, 0.0)
        err = jnp.max(jnp.abs(du) / (1.0 + jnp.abs(u)))
        obs["error_estimate"] = jnp.where(jnp.isfinite(err), err, jnp.inf)
        obs["seg_error"] = jnp.max(jnp.abs(local), axis=-1)
        valid = obs.pop("valid") & jnp.all(jnp.isfinite(t))
        result = RESULTS.where(converged, RESULTS.where(valid, RESULTS.successful,
                                                        RESULTS.invalid_shape),
                               RESULTS.nonlinear_divergence)
        return dict(u=u, tau=t, iters=it, result=result._value, cos=jnp.sum(W * t * tau0),
                    last_correction=last, **obs)

    def attempts(u_pred, u0, tau0, c, g, sv, mesh, fac0, have):
        # fac0 and the returned "fac" are the factors' leaves (no custom pytree crosses
        # the kernel's boundary: it can be exported, see _exported)
        fac_def = jax.tree.structure(jax.eval_shape(vlin, u_pred, sv, mesh))
        fac0 = jax.tree.unflatten(fac_def, fac0)
        B = u_pred.shape[0]
        scale = 1.0 + jnp.abs(u0)
        fac = refreshed(~have, u_pred, sv, mesh, fac0)
        false = jnp.zeros(B, bool)

        def cond(carry):
            _, k, _, _, done, fail, _, _, _ = carry
            return jnp.any(~done & ~fail) & (k < 2 * max_iter)

        def body(carry):
            u, k, it, prev, done, fail, fac, need, fresh = carry
            active = ~done & ~fail
            need = need & active
            fac = refreshed(need, u, sv, mesh, fac)
            fresh = fresh | need  # the lane's factors are at its current iterate
            F = vres(u, sv, mesh)
            # [dR/du; c] du = [F; c . (u - u0) - g]
            du = vsolve(fac, F, c, jnp.sum(c * (u - u0), axis=1) - g)
            size = jnp.max(jnp.abs(du) / scale, axis=1)
            finite = jnp.isfinite(size)
            theta = size / prev
            grows = (it >= 1) & (theta > 1.0) & (size > 100 * newton_tol)
            # a corrector whose Newton step (fresh factors) does not contract is heading
            # for another branch (or none); a chord step that does not is undone and
            # retried with fresh factors
            fail_new = active & ((~finite) | (grows & fresh))
            back = active & finite & grows & ~fresh
            take = active & finite & ~back
            u_new = jnp.where(take[:, None], u - du, u)
            done_new = done | (take & (size <= newton_tol))
            slow = take & (it >= 1) & (theta > REUSE_THETA) & (size > newton_tol)
            prev = jnp.where(take, size, prev)
            it = it + active.astype(it.dtype)
            return (u_new, k + 1, it, prev, done_new, fail | fail_new, fac, back | slow,
                    fresh & ~take)

        init = (u_pred, jnp.array(0), jnp.zeros(B, jnp.int32), jnp.full(B, jnp.inf), false,
                false, fac, false, ~have)
        u, _, it, last, done, fail, _, _, _ = jax.lax.while_loop(cond, body, init)
        converged = done & ~fail
        fac = vlin(u, sv, mesh)
        out = jax.vmap(finish)(u, it, last, converged, tau0, c, sv, mesh, fac)
        out["fac"] = jax.tree.leaves(fac)
        return out

    return jax.jit(attempts)


@functools.lru_cache(maxsize=32)
def factor_zeros(kind: Kind, M: int, n: int, param_index: int, n_sv: int):
    """Zeros in the structure of one lane's factored augmented Jacobian (the attempt
    kernel's `fac0` for lanes without factors; numpy)."""
    from ._mesh import MultipleShooting
    from ._steady import mesh_arrays

    prob = ShootingProblem(Layout(kind), M, n)
    mesh = mesh_arrays(MultipleShooting(segments=M, steps=n).build(
        kind.split, None, pole_substeps=8 if kind.nematic else 1))

    def fac_of(u, sv):
        z, p = u[: prob.size], u[prob.size]
        svp = sv.at[param_index].set(p)
        e = jnp.zeros_like(sv).at[param_index].set(1.0)
        _, Jp = jax.jvp(lambda s: prob.residual(z, s, mesh), (svp,), (e,))
        return factor(prob.linearise_blocks(z, svp, mesh, extra=Jp[:, None])[1])

    st = jax.eval_shape(fac_of, jax.ShapeDtypeStruct((prob.size + 1,), jnp.float64),
                        jax.ShapeDtypeStruct((n_sv,), jnp.float64))
    return [np.zeros(a.shape, a.dtype) for a in jax.tree.leaves(st)]


def param_index(param: str) -> int:
    return eq.IDX[param]


def secant_point(lo, hi) -> float:
    """False position on a bracket (sigma, f), kept away from its ends."""
    (s0, f0), (s1, f1) = lo, hi
    if f0 == f1 or not (math.isfinite(f0) and math.isfinite(f1)):
        return 0.5 * (s0 + s1)
    s = (s0 * f1 - s1 * f0) / (f1 - f0)
    a, b = min(s0, s1), max(s0, s1)
    margin = 0.01 * (b - a)
    return float(np.clip(s, a + margin, b - margin))
