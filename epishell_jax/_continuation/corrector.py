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
from jax.sharding import PartitionSpec

from .._discretisation.extrapolation import CHORD_MAX, extrapolated_root
from .._discretisation.shooting import ShootingProblem
from .._model import equations as eq
from .._model.equations import Layout
from .._model.scene import Kind
from .._results import RESULTS
from .._solver.blocksolve import factor
from .._solver.compile import kernel_jit
from .._solver.sharding import LANES, shard_lanes
from .._steady.kernel import shape_observables


def weights(prob: ShootingProblem) -> np.ndarray:
    """The diagonal weights W of the arclength norm, for u = (z, p): 1 for the control
    parameter, 1/N for each of the N shooting unknowns, so that |du|_W^2 = dp^2 +
    mean(dz^2) (as BifurcationKit's default). Where the branch is a graph over the
    parameter the arclength is ~ the parameter step; at a fold it is the RMS change of
    the unknowns."""
    w = np.full(prob.size + 1, 1.0 / prob.size)
    w[-1] = 1.0
    return w


@functools.lru_cache(maxsize=32)
def step_kernel(kind: Kind, M: int, n: int, param_index: int, max_iter: int):
    """The compiled attempt, vmapped over lanes (every argument, the mesh included, has
    a leading lane axis, but `extrap`, a boolean, and `newton_tol`, for all lanes):
    (u_pred, u0, tau0, c, g, sv, mesh, extrap, newton_tol) -> dict. With `extrap` the
    returned row values (`ux`, the observables, `error_estimate`) are the Richardson
    extrapolation's. The tolerance is an argument: one kernel serves every rtol.
    """
    attempt = _attempt(kind, M, n, param_index, max_iter)
    return kernel_jit(jax.vmap(attempt, in_axes=(0, 0, 0, 0, 0, 0, 0, None, None)))


@functools.lru_cache(maxsize=32)
def sharded_step_kernel(
    kind: Kind, M: int, n: int, param_index: int, max_iter: int, n_devices: int
):
    """`step_kernel` with its lanes (a multiple of `n_devices`) shared over the package's
    CPU devices by `shard_map`, each device's lanes vmapped. Use it only where the
    kernel's LAPACK calls stay inline (`sharding.inline_everywhere`)."""
    attempt = _attempt(kind, M, n, param_index, max_iter)
    lanes = jax.vmap(attempt, in_axes=(0, 0, 0, 0, 0, 0, 0, None, None))
    return kernel_jit(shard_lanes(lanes, n_devices, (LANES,) * 7 + (PartitionSpec(),) * 2))


@functools.lru_cache(maxsize=32)
def _attempt(kind: Kind, M: int, n: int, param_index: int, max_iter: int):
    """One lane's attempt (u_pred, u0, tau0, c, g, sv, mesh, extrap, newton_tol) -> dict.

    Long by design: its body is the one compiled attempt (Newton, tangent, error
    estimate, extrapolated row), whose parts share the factored Jacobian; one closure
    keeps them in one trace.
    """
    prob = ShootingProblem(Layout(kind), M, n)
    N = prob.size
    W = jnp.asarray(weights(prob))

    def with_param(sv, p):
        return sv.at[param_index].set(p)

    def lin(u, sv, mesh):
        return linearise_augmented(prob, param_index, u, sv, mesh)

    def attempt(u_pred, u0, tau0, c, g, sv, mesh, extrap, newton_tol):
        scale = 1.0 + jnp.abs(u0)

        def cond(carry):
            _, it, _, done, fail, _, _ = carry
            return (~done) & (~fail) & (it < max_iter)

        def body(carry):
            u, it, prev, _, _, _, stalled = carry
            F, fac = lin(u, sv, mesh)
            # [dR/du; c] du = [F; c . (u - u0) - g]
            du = fac.solve_bordered(F, c, c @ (u - u0) - g)
            size = jnp.max(jnp.abs(du) / scale)
            finite = jnp.isfinite(size)
            u_new = jnp.where(finite, u - du, u)
            # a corrector that does not contract is heading for another branch (or none).
            # One correction about as large as the last (theta up to 2) is allowed: where
            # the Jacobian is nearly singular (long tubes: smallest singular value ~1e-7
            # of 1e5) the first correction has a large part along the near-null vector,
            # which the second takes back (measured: the la = 1 nematic bending tube at
            # 512 segments, theta 1.00 then 1e-5, then converged); two in a row, or a
            # growth beyond 2, fail
            theta = size / prev
            grows = (it >= 1) & (theta > 1.0) & (size > 100 * newton_tol)
            fail = (~finite) | (grows & (stalled | (theta > 2.0)))
            # converged when this correction is small, or when the contraction theta
            # bounds the error left after it, theta |du| / (1 - theta) (Deuflhard)
            done = finite & (
                (size <= newton_tol)
                | ((it >= 1) & (theta < 0.5) & (theta * size <= (1.0 - theta) * newton_tol))
            )
            return u_new, it + 1, size, done, fail, fac, grows

        # the factored Jacobian of the last iteration (at the converged point up to
        # newton_tol) gives the tangent and the error estimate without another one
        fac0 = jax.eval_shape(factor, prob.block_shapes(extra=1))
        zeros = lambda t: jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), t)
        init = (
            u_pred,
            jnp.array(0),
            jnp.array(jnp.inf),
            jnp.array(False),
            jnp.array(False),
            zeros(fac0),
            jnp.array(False),
        )
        u, it, last, done, fail, fac, _ = jax.lax.while_loop(cond, body, init)
        converged = done & ~fail
        # tangent: [dR/du; c] t = [0; 1], then W-normalised and oriented along tau0
        t = fac.solve_bordered(jnp.zeros(prob.rows), c, 1.0)
        t = t / jnp.sqrt(jnp.sum(W * t * t))
        t = jnp.where(jnp.sum(W * t * tau0) < 0, -t, t)
        # the branch-point test function: det [dR/du; (W t)^T], whose sign changes at a
        # simple branch point and not at a fold (`BlockFactors.bordered_slogdet`)
        bp_sign, bp_logdet = fac.bordered_slogdet(W * t)
        # the row: the Richardson extrapolation (on the same constraint plane), its dense
        # shape, area, volume and its own error estimate; the branch itself (u, tau)
        # stays on the RK4 discretisation, where the corrector and the tangent live.
        # `fac` is the converged point's own: the chord iterations contract fast. The
        # corrections solve the augmented system: at a fold dR/dz is singular, but the
        # point is well determined by [dR/dz, dR/dp; c]
        X = extrapolated_root(
            prob,
            u,
            sv,
            lambda v, s: (v[:N], with_param(s, v[N])),
            lambda F: fac.solve_bordered(F, c, 0.0),
            mesh,
            enabled=extrap,
            tol=newton_tol,
            max_iter=CHORD_MAX,
        )
        ux = X["u"]
        obs = shape_observables(prob, ux[:N], with_param(sv, ux[N]), X["s"], X["y"])
        obs.pop("s")
        obs.update(
            area=X["area"],
            volume=X["volume"],
            error_estimate=X["error_estimate"],
            seg_error=X["seg_error"],
            ux=ux,
        )
        valid = obs.pop("valid") & jnp.all(jnp.isfinite(t))
        result = RESULTS.where(
            converged,
            RESULTS.where(valid, RESULTS.successful, RESULTS.invalid_shape),
            RESULTS.nonlinear_divergence,
        )
        return dict(
            u=u,
            tau=t,
            iters=it,
            result=result._value,
            cos=jnp.sum(W * t * tau0),
            last_correction=last,
            bp_sign=bp_sign,
            bp_logdet=bp_logdet,
            **obs,
        )

    return attempt


def linearise_augmented(prob: ShootingProblem, param_index: int, u, sv, mesh):
    """Residual and the factored Jacobian [dR/dz, dR/dp] at u = (z, p) (block
    elimination, the control parameter as one more global column)."""
    N = prob.size
    z, p = u[:N], u[N]
    svp = sv.at[param_index].set(p)
    e = jnp.zeros((1, sv.shape[0])).at[0, param_index].set(1.0)
    F, bs, _ = prob.linearise_blocks(z, svp, mesh, sv_dirs=e)
    return F, factor(bs)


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
