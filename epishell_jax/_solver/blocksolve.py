"""The multiple-shooting linear system solved in O(segments) by orthogonal elimination.

The Jacobian of the shooting residual (`ShootingProblem`) is block bidiagonal in the node
unknowns, bordered by the global unknowns theta:

    row block 0      :  C0 u_0   - u_1     + T_0 theta = f_0     (u_0: south pole, 2)
    row block k      :  A_k u_k  - u_{k+1} + T_k theta = f_k     (k = 1 .. M-3)
    row block M-2    :  A_{M-2} u_{M-2} + D u_{M-1} + T_{M-2} theta = f_{M-2}  (meeting)
    split row        :  a . u_ks + t . theta = f_s                (split interval only)

with u_{M-1} the north-pole unknowns (4). The node blocks are eliminated in order of s by
Householder QR of the stacked rows that involve them (the rows carried over from the
previous node and the node's own row block), so the elimination is backward stable even
when the segment maps A_k are badly conditioned (long tubes: they grow like exp(l / R)).
That is Gaussian elimination's job in the dense solve, at O(M n^3) instead of
O((M n)^3): 256 segments of the nematic system are a 2300 x 2300 dense LU (3.7 s a step on
this machine) but 256 QRs of 20 x 11.

What is left after the last node is a small system for (u_{M-1}, theta): square for a
steady solve, one column more than rows when a continuation parameter is appended to
theta; then the solve takes a bordering row c (the arclength condition) and combines a
particular solution with the null vector of that small system (`solve_bordered`), which
is well defined at folds, where the square system for the shape alone is singular.

`factor(bs, "dense")` gives the LU of the assembled matrix instead (tests, comparisons).
The factors are an `equinox.Module`, so they vmap, live in `lax.while_loop` carries and
are constants under differentiation (every solve is linear in its right-hand side, so JAX
transposes it for reverse mode).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
from jaxtyping import Array


class BlockSystem(eqx.Module):
    """The blocks of the shooting Jacobian (see the module docstring)."""

    C0: Array  # (n, 2)
    A: Array  # (M-2, n, n): row block k on u_k, k = 1 .. M-2
    D: Array  # (n, 4)
    T: Array  # (M-1, n, q)
    split_u: Array | None  # (n,)
    split_t: Array | None  # (q,)
    ks: int = eqx.field(static=True)  # node of the split row (-1: none)
    p: int = eqx.field(static=True)  # theta columns that belong to z


class BlockFactors(eqx.Module):
    """The orthogonal factors of a `BlockSystem` (one scan over the nodes 1 .. M-2)."""

    Q0T: Array  # (n, n)
    R0: Array  # (2, 2)
    S0: Array  # (2, n)
    Tt0: Array  # (2, q)
    QT: Array  # (M-2, r, r): node k's orthogonal factor, r = n + carried rows
    R: Array  # (M-2, n, n)
    S: Array  # (M-2, n, n): on the next node's unknowns (north's padded to n)
    Tt: Array  # (M-2, n, q)
    final: Array  # (c, 4 + q): the small system left for (u_{M-1}, theta)
    final_lu: tuple | None
    n: int = eqx.field(static=True)
    p: int = eqx.field(static=True)
    split: bool = eqx.field(static=True)

    @property
    def M(self) -> int:
        return self.QT.shape[0] + 2

    # ---- the two sweeps -------------------------------------------------------------------
    def _forward(self, F):
        """Apply the orthogonal factors to F: the pivot parts g (per node) and the right-
        hand side left for the final system."""
        n, M = self.n, self.M
        f = F[: (M - 1) * n].reshape(M - 1, n)
        rho = self.Q0T @ f[0]
        g0, carry = rho[:2], rho[2:]
        if self.split:
            carry = jnp.concatenate([carry, F[(M - 1) * n :]])

        def body(c, inp):
            Q, fk = inp
            r = Q @ jnp.concatenate([fk, c])
            return r[n:], r[:n]

        carry, g = jax.lax.scan(body, carry, (self.QT, f[1:]))
        return g0, g, carry

    def _backward(self, g0, g, uN, theta):
        n = self.n
        nxt = jnp.zeros(n).at[:4].set(uN)

        def body(u_next, inp):
            Rk, Sk, Tk, gk = inp
            u = jsl.solve_triangular(Rk, gk - Sk @ u_next - Tk @ theta, lower=False)
            return u, u

        u1, us = jax.lax.scan(body, nxt, (self.R, self.S, self.Tt, g), reverse=True)
        u0 = jsl.solve_triangular(self.R0, g0 - self.S0 @ u1 - self.Tt0 @ theta, lower=False)
        return u0, us

    def _to_z(self, u0, us, uN, theta):
        """(theta[:p], south, north, Y) followed by the extra columns of theta."""
        return jnp.concatenate([theta[: self.p], u0, uN, us.reshape(-1), theta[self.p :]])

    # ---- solves ---------------------------------------------------------------------------
    def solve(self, F):
        """J^-1 F for the square system (no extra columns), in the ordering of z."""
        g0, g, rhs = self._forward(F)
        x = jsl.lu_solve(self.final_lu, rhs)
        u0, us = self._backward(g0, g, x[:4], x[4:])
        return self._to_z(u0, us, x[:4], x[4:])

    def null_and_particular(self, F):
        """With one extra column: a solution of J x = F and a null vector of J (both in
        the ordering of (z, extra)), from the complete QR of the final system's
        transpose (the minimum-norm solution there, and its null vector)."""
        g0, g, rhs = self._forward(F)
        c = self.final.shape[0]
        xn, Qf, Rf = self.null_vector()
        xp = Qf[:, :c] @ jsl.solve_triangular(Rf[:c].T, rhs, lower=True)
        u0, us = self._backward(g0, g, xp[:4], xp[4:])
        return self._to_z(u0, us, xp[:4], xp[4:]), xn

    def solve_bordered(self, F, c, b):
        """Solve [J; c^T] x = [F; b] (one extra column) without forming it."""
        xp, xn = self.null_and_particular(F)
        return xp + ((b - c @ xp) / (c @ xn)) * xn

    def null_vector(self):
        """The null vector of J (one extra column), in the ordering of (z, extra), from
        the final system's null vector (unit length there) and the backward sweep."""
        c = self.final.shape[0]
        Qf, Rf = jnp.linalg.qr(self.final.T, mode="complete")  # (c+1, c+1), (c+1, c)
        xn = Qf[:, c]
        n0, ns = self._backward(
            jnp.zeros(self.R0.shape[0]), jnp.zeros(self.R.shape[:2]), xn[:4], xn[4:]
        )
        return self._to_z(n0, ns, xn[:4], xn[4:]), Qf, Rf

    def bordered_slogdet(self, c):
        """(sign, log |det|) of [J; c^T] (one extra column), up to a sign that depends
        only on the sizes (the column order of the elimination against z's).

        The rows of J are transformed by the orthogonal factors (det +-1 each) into
        [[R, S], [0, F]] with R the triangular node blocks and F the final c x (c + 1)
        system; with x_n = (-R^-1 S n_f, n_f) the null vector of J (n_f the unit null
        vector of F), det [[R, S], [0, F], [c^T]] = det R (c . x_n) det [F; n_f^T], and
        det [F; n_f^T] = det Rf det Qf from the complete QR F^T = Qf [Rf; 0]. So no
        matrix of the full size is formed. Along a branch with c the oriented tangent,
        the sign changes at simple branch points and not at folds (the augmented
        Jacobian is regular there)."""
        xn, Qf, Rf = self.null_vector()
        cx = c @ xn
        diag = jnp.concatenate(
            [jnp.diagonal(self.R0), jnp.diagonal(self.R, axis1=-2, axis2=-1).reshape(-1)]
        )
        diag = jnp.concatenate([diag, jnp.diagonal(Rf)])
        s_q = det_sign(self.Q0T) * jnp.prod(det_sign(self.QT)) * det_sign(Qf)
        sign = s_q * jnp.prod(jnp.sign(diag)) * jnp.sign(cx)
        return sign, jnp.sum(jnp.log(jnp.abs(diag))) + jnp.log(jnp.abs(cx))


class DenseFactors(eqx.Module):
    """The assembled Jacobian, LU-factored, with the interface of `BlockFactors` (for
    tests and comparisons: on 16 segments it is no faster, ~1 s less to compile, and
    a 64-lane vmapped batch took 1.02 s against the block elimination's 0.99 s)."""

    J: Array
    lu: tuple | None

    def solve(self, F):
        return jsl.lu_solve(self.lu, F)

    def solve_bordered(self, F, c, b):
        Ja = jnp.concatenate([self.J, c[None]], axis=0)
        return jnp.linalg.solve(Ja, jnp.concatenate([F, jnp.atleast_1d(b)]))

    def bordered_slogdet(self, c):
        return jnp.linalg.slogdet(jnp.concatenate([self.J, c[None]], axis=0))


def factor(bs: BlockSystem, method: str = "block") -> BlockFactors | DenseFactors:
    """Factor the shooting Jacobian: `method` "block" (orthogonal elimination, below) or
    "dense" (LU of the assembled matrix)."""
    if method not in ("block", "dense"):
        raise ValueError(f"method must be 'block' or 'dense', got {method!r}")
    if method == "dense":
        J = dense(bs)
        return DenseFactors(J=J, lu=jsl.lu_factor(J) if J.shape[0] == J.shape[1] else None)
    return _block_factor(bs)


def _block_factor(bs: BlockSystem) -> BlockFactors:
    """Orthogonal elimination of the node blocks; see the module docstring.

    The split row (a row on u_ks and theta) waits as the last carried row until node ks.
    Before that its coefficients on the node being eliminated are exactly zero, so the
    Householder reflections of those nodes leave it untouched (their vectors are zero in
    that row) and it is carried unchanged; its coefficient on u_ks is put in when the
    carried rows are written over u_ks. So one scan serves every position of the split.
    """
    n = bs.C0.shape[0]
    M = bs.A.shape[0] + 2
    split = bs.ks >= 0
    eye = jnp.eye(n)
    Q0, _ = jnp.linalg.qr(bs.C0, mode="complete")
    Q0T = Q0.T
    nx0 = -Q0T  # Q0^T (-I): row block 0 on u_1
    th0 = Q0T @ bs.T[0]
    R0, S0, Tt0 = jnp.triu((Q0T @ bs.C0)[:2]), nx0[:2], th0[:2]
    cu, ct = nx0[2:], th0[2:]  # the rows carried to node 1
    ks = jnp.asarray(bs.ks)
    if split:
        cu = jnp.concatenate([cu, jnp.where(ks == 1, bs.split_u, 0.0)[None]])
        ct = jnp.concatenate([ct, bs.split_t[None]])
    # the coefficient of each node's row block on the next node: -I, then north's (D)
    D = jnp.zeros((n, n)).at[:, :4].set(bs.D)
    nexts = jnp.concatenate([jnp.broadcast_to(-eye, (M - 3, n, n)), D[None]], axis=0)
    c = cu.shape[0]

    def body(carry, inp):
        cu, ct = carry
        k, Ak, Nk, Tk = inp
        Wl = jnp.concatenate([Ak, cu], axis=0)
        Wn = jnp.concatenate([Nk, jnp.zeros((c, n))], axis=0)
        if split:  # the waiting split row, written over the next node if that is ks
            Wn = Wn.at[-1].set(jnp.where(k + 1 == ks, bs.split_u, 0.0))
        Wt = jnp.concatenate([Tk, ct], axis=0)
        Q, _ = jnp.linalg.qr(Wl, mode="complete")
        QT = Q.T
        U, V, Th = QT @ Wl, QT @ Wn, QT @ Wt
        return (V[n:], Th[n:]), (QT, jnp.triu(U[:n]), V[:n], Th[:n])

    ks_idx = jnp.arange(1, M - 1)
    (cu, ct), (QT, R, S, Tt) = jax.lax.scan(body, (cu, ct), (ks_idx, bs.A, nexts, bs.T[1:]))
    final = jnp.concatenate([cu[:, :4], ct], axis=1)
    final_lu = jsl.lu_factor(final) if final.shape[0] == final.shape[1] else None
    return BlockFactors(
        Q0T=Q0T,
        R0=R0,
        S0=S0,
        Tt0=Tt0,
        QT=QT,
        R=R,
        S=S,
        Tt=Tt,
        final=final,
        final_lu=final_lu,
        n=n,
        p=bs.p,
        split=split,
    )


@functools.partial(jnp.vectorize, signature="(m,m)->()")
def det_sign(a):
    """The sign of det a (a stack of square matrices) by Gaussian elimination with
    partial pivoting in plain jnp, for the orthogonal factors, whose pivots stay away
    from zero. Not `jnp.linalg.slogdet`: its LAPACK LU of a diagram's 14 node blocks a
    lane is too large a batch to run inline on two CPU devices at once (`lapack_guard`)."""
    m = a.shape[0]
    rows = jnp.arange(m)

    def step(k, carry):
        a, sign = carry
        p = jnp.argmax(jnp.where(rows >= k, jnp.abs(a[:, k]), -1.0))
        ak, ap = a[k], a[p]
        a = a.at[k].set(ap).at[p].set(ak)
        pivot = a[k, k]
        sign = jnp.where(p != k, -sign, sign) * jnp.sign(pivot)
        f = jnp.where(rows > k, a[:, k] / jnp.where(pivot == 0, 1.0, pivot), 0.0)
        return a - f[:, None] * a[k][None, :], sign

    return jax.lax.fori_loop(0, m, step, (a, jnp.ones((), a.dtype)))[1]


def dense(bs: BlockSystem):
    """The Jacobian as a dense matrix in the ordering of (z, extra)."""
    n = bs.C0.shape[0]
    M = bs.A.shape[0] + 2
    p, q = bs.p, bs.T.shape[-1]
    # the node columns u_1 .. u_{M-2}: A_k on row block k's own node, -I on the next
    Y = jnp.zeros((M - 1, n, M - 2, n))
    Y = Y.at[jnp.arange(1, M - 1), :, jnp.arange(0, M - 2), :].set(bs.A)
    Y = Y.at[jnp.arange(0, M - 2), :, jnp.arange(0, M - 2), :].add(
        jnp.broadcast_to(-jnp.eye(n), (M - 2, n, n))
    )
    south = jnp.zeros((M - 1, n, 2)).at[0].set(bs.C0)
    north = jnp.zeros((M - 1, n, 4)).at[M - 2].set(bs.D)
    J = jnp.concatenate(
        [bs.T[..., :p], south, north, Y.reshape(M - 1, n, -1), bs.T[..., p:]], axis=2
    ).reshape((M - 1) * n, -1)
    if bs.ks < 0:
        return J
    col = p + 6 + (bs.ks - 1) * n
    row = jnp.zeros(J.shape[1]).at[col : col + n].set(bs.split_u)
    row = row.at[:p].set(bs.split_t[:p]).at[J.shape[1] - (q - p) :].set(bs.split_t[p:])
    return jnp.concatenate([J, row[None]], axis=0)
