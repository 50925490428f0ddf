"""The fold system of a fold line and its Newton corrector: one point X = (z, p, q)
where R(z; p, q) = 0 and dR/dz is singular, on a given plane.

At a fold of a branch R(z; p) = 0 (z the shooting unknowns, p the control) the Jacobian
J = dR/dz is singular. The test function is the one the branches locate their folds
with: g = t_p, the control component of the branch tangent t, the null vector of
A = [dR/dz, dR/dp] normalised by (W tref) . t = 1 against the previous point's tangent
tref. [A; (W tref)^T] stays regular at a fold, and

    dt/dX = -[A; (W tref)^T]^-1 [d(A t)/dX; 0],    so    dg/dX = -y . d(A t)/dX

with y from one transposed solve: one reverse-mode pass (`jax.grad`) over one `jax.jvp`
of the residual. That pass is half the cost of a Newton iteration, and the row dg/dX
changes little between the iterates of a point: it is computed at a point's first
iterate (and while the corrections are > `LAG_BELOW`, or grow) and kept for the
others, a Newton method with one lagged row that converges to the same point (R and g
are evaluated afresh at every iterate).

(The textbook minimally augmented system borders J with approximate null vectors
instead; J's smallest singular vectors, the usual start, were not the fold's on the
nematic shooting Jacobian, whose singular values span 2.4e5 to 4.5e-9.)

Each Newton step is dense: one (N + 1)-square LU of the bordered branch matrix, which
gives the branch tangent and, by bordering, the fold system's correction and the line's
tangent; N ~ 100-300 unknowns on the default meshes (a branch refined to 256 segments
would make it ~2300).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from .._discretisation.shooting import ShootingProblem
from .._model.equations import Layout
from .._model.scene import Kind
from .._solver.blocksolve import dense
from .._solver.compile import kernel_jit
from .corrector import weights

#: Newton iterations a step may take before its length is halved
MAX_ITER = 8
#: the row dg/dX of the Newton matrix is recomputed while the last correction was
#: larger than this (relative) or grew, else kept from the iterate before
LAG_BELOW = 1e-2


@functools.lru_cache(maxsize=16)
def kernel(kind: Kind, M: int, n: int, pidx: int, qidx: int):
    """(X, tref, row, h, ref, gX_in, fresh, sv, mesh) -> (dX, tline, t, gX) at
    X = (z, p, q): the Newton correction dX of the fold system [R; g; row . X - h]
    (g = t_p, the fold test function), the fold line's tangent `tline` (the null vector
    of [dR/dX; dg/dX], unnormalised, with ref . tline > 0), the branch tangent t (the
    null vector of [dR/dz, dR/dp] with (W tref) . t = 1), and the row dg/dX the
    correction used: computed at X where `fresh`, else `gX_in` (a row from an earlier
    iterate; R and g themselves are always evaluated at X). The Jacobian of R is
    assembled dense."""
    prob = ShootingProblem(Layout(kind), M, n)
    N = prob.size
    W = jnp.asarray(weights(prob))

    def scene_vector(sv, X):
        return sv.at[pidx].set(X[N]).at[qidx].set(X[N + 1])

    def run(X, tref, row, h, ref, gX_in, fresh, sv, mesh):
        z, s = X[:N], scene_vector(sv, X)

        dirs = jnp.zeros((2, sv.shape[0])).at[0, pidx].set(1.0).at[1, qidx].set(1.0)
        F, bs, _ = prob.linearise_blocks(z, s, mesh, sv_dirs=dirs)
        A = dense(bs)
        Bm = jnp.concatenate([A[:, : N + 1], (W * tref)[None]], axis=0)
        lu = jsl.lu_factor(Bm)
        e_p = jnp.zeros(N + 1).at[N].set(1.0)
        t = jsl.lu_solve(lu, e_p)  # [dR/dz, dR/dp] t = 0, (W tref) . t = 1
        y = jsl.lu_solve(lu, e_p, trans=1)[:N]

        def y_at(Y):  # y . [dR/dz, dR/dp](Y) t, with y and t fixed
            res = lambda u: prob.residual(
                u[:N], scene_vector(sv, jnp.concatenate([u, Y[N + 1 :]])), mesh
            )
            return jnp.dot(y, jax.jvp(res, (Y[: N + 1],), (t,))[1])

        # dt/dX = -Bm^-1 [d(A t)/dX; 0], so dg/dX = d t_p / dX = -y . d(A t)/dX: the
        # reverse pass is half the call, and the row it gives changes little between a
        # point's iterates (only the branch's own R and g must be fresh)
        gX = jax.lax.cond(fresh, lambda: -jax.grad(y_at)(X), lambda: gX_in)
        dX, v = bordered_solves(lu, t, A[:, N + 1], gX, row, F, t[N], row @ X - h)
        # the line's tangent spans [dR/dX; dg/dX]'s null space: v (row . v = 1),
        # oriented along `ref`
        tline = jnp.where(ref @ v < 0, -v, v)
        return dX, tline, t, gX

    return kernel_jit(run)


def bordered_solves(lu, t, Jq, gX, row, F, b_g, b_row):
    """The Newton correction dX and the line's tangent v of the fold system
    [dR/du, dR/dq; dg/du, dg/dq; row] (u = (z, p), X = (u, q)) for the right-hand sides
    (F, b_g, b_row) and (0, 0, 1), from the LU factors `lu` of the bordered branch
    matrix Bm = [dR/du; (W tref)^T] instead of a second (N + 2)-square factorisation.

    dR/du has the one-dimensional null space t (Bm t = e_p), so dR/du du + Jq dq = f
    is solved by du = Bm^-1 [f - Jq dq; 0] + a t for any a; the fold test's row and
    the step's row then fix (a, dq) by a 2 x 2 system. Bm is regular at a fold (the
    reason the branches border it), so this is as well conditioned as the full matrix
    wherever the fold system itself is regular."""
    N1 = t.shape[0]
    zero = jnp.zeros(1)
    vF = jsl.lu_solve(lu, jnp.concatenate([F, zero]))
    vq = jsl.lu_solve(lu, jnp.concatenate([Jq, zero]))
    gu, gq, ru, rq = gX[:N1], gX[N1], row[:N1], row[N1]
    # unknowns (a, dq): du = vF' - dq vq + a t, with vF' = vF (correction) or 0 (tangent)
    S = jnp.array([[gu @ t, gq - gu @ vq], [ru @ t, rq - ru @ vq]])
    rhs = jnp.stack(
        [jnp.stack([b_g - gu @ vF, b_row - ru @ vF]), jnp.array([0.0, 1.0], dtype=F.dtype)],
        axis=1,
    )
    (a_F, a_v), (dq_F, dq_v) = jnp.linalg.solve(S, rhs)
    dX = jnp.concatenate([vF - dq_F * vq + a_F * t, dq_F[None]])
    v = jnp.concatenate([-dq_v * vq + a_v * t, dq_v[None]])
    return dX, v


def correct(lin, X, tref, Wb, W, row, level, ref, *, tol):
    """Newton on R = 0, g = 0, row . X = level. Returns the point, the branch tangent
    there (W-normalised: the next reference), the fold line's unit tangent there
    (oriented along `ref`), whether it converged and the iterations."""
    scale = 1.0 + np.abs(X)
    prev, grew, gX = math.inf, False, np.zeros_like(X)
    for it in range(1, MAX_ITER + 1):
        fresh = grew or not prev <= LAG_BELOW  # afresh after a growth, too
        dX, tline, t, gX = lin(X, tref, row, level, ref, gX, fresh)
        size = float(np.max(np.abs(dX) / scale))
        # the branch corrector's rule (`corrector._attempt`): one correction up to twice
        # the last is allowed (near-singular Jacobians), two growths in a row or one
        # beyond 2x fail
        grows = it > 1 and size > prev and size > 100 * tol
        if not math.isfinite(size) or (grows and (grew or size > 2.0 * prev)):
            break
        grew = grows
        X = X - dX
        # Newton's next correction, estimated from the contraction of the last two (in
        # its quadratic phase: size^2 / prev), is the error left after this one; stop
        # when that or this correction is under tol (which saves the one confirming
        # iteration whose correction would be ~1e-14)
        converged = size <= tol or (it > 1 and size < 0.1 * prev and size * size / prev <= tol)
        prev = size
        if converged:
            # the tangents of this iteration, at a point within `size` of the converged one
            tline = tline / math.sqrt(float(np.sum(W * tline * tline)))
            if not (np.all(np.isfinite(tline)) and np.all(np.isfinite(t))):
                break
            return X, t / math.sqrt(float(np.sum(Wb * t * t))), tline, True, it
    return X, tref, None, False, it
