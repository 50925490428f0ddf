"""The instantaneous velocity of a shell: the linear BVP of App. "Force and torque balance
equations and boundary conditions" (eq:dyneq_vs ... eq:dyneq_vn) with the volume and
centroid constraints (eq:volume_constraint_axial, eq:translation_constraint), solved by
Gauss-Legendre collocation on a fixed mesh: one dense linear solve per evaluation.

The unknown fields are y = (v^s, d_s v^s, t_n^s, mbar_s^s, v_n, d_s v_n) and the globals
theta = (P, f^c). The ODE y' = A(s) y + B(s) theta + g(s) (its coefficients:
`coefficients`) is collocated at the m = 3 Gauss points of each mesh interval; the stage
derivatives are eliminated interval by interval (vmapped), leaving the nodal values and
theta. The Gauss points are interior,
so the 1/x terms are never evaluated at a pole: the pole conditions v^s = t_n^s =
d_s v_n = 0 are imposed at the end nodes, and the regular-singular structure of the
equations does the rest (checked against scipy `solve_bvp` with the paper's pole limits
eq:dyn_limit_SP / eq:dyn_limit_NP in tests/test_dynamics.py).

The integral constraints are Gauss quadratures of the collocation polynomial:
dV/dt = 2 pi int x v_n ds (= 0 for fixed volume; P = -eta_V dV/dt for free volume) and
dz_c/dt ~ int x v_n (C (z - z_c) - cos psi) ds = 0, whose multiplier is f^c.
Units: R0 = kappa = eta = 1.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model.equations import IDX
from .._model.scene import Kind
from .chain import back_substitute, cyclic_reduction
from .coefficients import activity_at, applied_coefficients, linear_coefficients
from .gauss import GAUSS_A, GAUSS_B, GAUSS_C
from .surface import (
    Surface,
    geometry_at,
)

#: components of the velocity solution vector (eq:solvec_dynamics)
VEL_FIELDS = ("vs", "dvs", "tns", "mss", "vn", "dvn")
VF = {k: i for i, k in enumerate(VEL_FIELDS)}


class Velocity(eqx.Module):
    """The velocity solution on a surface.

    `y`: (N+1, 6) nodal values of (v^s, d_s v^s, t_n^s, mbar_s^s, v_n, d_s v_n);
    `stages`: (N, 3, 6) values at the Gauss points `s_stages` (N, 3);
    `P`, `fc`: pressure and dummy centroid force; `dVdt`: rate of volume change;
    `rs`: (N+1,) rate of arclength r_s at the nodes (d_s r_s = v_n C_s^s + d_s v^s);
    `zc`: centroid height.
    """

    y: jax.Array
    stages: jax.Array
    s_stages: jax.Array
    P: jax.Array
    fc: jax.Array
    dVdt: jax.Array
    rs: jax.Array
    zc: jax.Array

    @classmethod
    def zeros(cls, n_nodes: int) -> Velocity:
        """A zero velocity of the shapes a solve on `n_nodes` nodes returns (a placeholder
        in a loop's carried state)."""
        zero = jnp.zeros(())
        return cls(
            y=jnp.zeros((n_nodes, 6)),
            stages=jnp.zeros((n_nodes - 1, 3, 6)),
            s_stages=jnp.zeros((n_nodes - 1, 3)),
            P=zero,
            fc=zero,
            dVdt=zero,
            rs=jnp.zeros(n_nodes),
            zc=zero,
        )


#: rows of y' = A y + B theta + g that only copy another component (v^s' = d_s v^s,
#: mbar_s^s' = t_n^s + g_3, v_n' = d_s v_n; no B term), and the component each copies
_COPY_ROWS = np.array([VF["vs"], VF["mss"], VF["vn"]])
_COPY_SRC = np.array([VF["dvs"], VF["tns"], VF["dvn"]])
#: the other rows, in the order of _COPY_SRC (so that a copy row's source is the same slot)
_FULL_ROWS = _COPY_SRC


def _interval_maps(h, A, B, gv, a=None):
    """Eliminate the stage derivatives of one interval.

    Returns Phi (6,6), Gam (6,2), c (6, C) with y_b = Phi y_a + Gam theta + c, and the
    stage values as affine maps: Ys = Sy y_a + St theta + Sc with Sy (3,6,6), St (3,6,2),
    Sc (3,6,C), for C inhomogeneities gv (3,6,C) at once (the columns of `c`, `Sc`).
    With h -> -h and a_jk -> b_k - a_jk the same maps run backwards (y_a from y_b).

    The stage equations K_j = A_j (y_a + h sum_k a_jk K_k) + B_j theta + g_j are 18 per
    interval, but half of them only copy a component (`_COPY_ROWS`): K_j[t] = Y_j[src t]
    + g_j[t]. Substituting those leaves a 9 x 9 system for the other three components,
    whose LU is 8x cheaper than the 18 x 18 one; the algebra is exact.
    """
    m = 3
    C = gv.shape[-1]
    a = jnp.asarray(GAUSS_A) if a is None else a
    b = jnp.asarray(GAUSS_B)
    cvec = jnp.sum(a, axis=1)
    n_, t_ = _FULL_ROWS, _COPY_ROWS
    An = A[:, n_][:, :, n_]  # (3,3,3): full rows on full components
    At = A[:, n_][:, :, t_]  # (3,3,3): full rows on copied components (slot = source)
    # a copied component at stage k: K_k[t] = y_a[src] + g_k[t] + h sum_l a_kl K_l[src]
    M = (
        jnp.eye(3 * m).reshape(m, 3, m, 3)
        - h * jnp.einsum("jl,jpr->jplr", a, An)
        - h * h * jnp.einsum("jl,jpr->jplr", a @ a, At)
    ).reshape(3 * m, 3 * m)
    sel = jnp.eye(6)[_COPY_SRC]  # (3,6): y_a[src]
    Ry = A[:, n_, :] + h * cvec[:, None, None] * jnp.einsum("jpr,rq->jpq", At, sel)
    Rt = B[:, n_, :]
    gt_int = jnp.einsum("jk,krc->jrc", a, gv[:, t_])  # sum_k a_jk g_k[t]
    Rc = gv[:, n_] + h * jnp.einsum("jpr,jrc->jpc", At, gt_int)
    rhs = jnp.concatenate([Ry, Rt, Rc], axis=-1).reshape(3 * m, 8 + C)
    Kn = jnp.linalg.solve(M, rhs).reshape(m, 3, 8 + C)
    # the copied components: y_a[src] (y columns), g[t] (constant columns), + h a Kn
    base = jnp.concatenate(
        [jnp.broadcast_to(sel, (m, 3, 6)), jnp.zeros((m, 3, 2)), gv[:, t_]], axis=-1
    )
    Kt = base + h * jnp.einsum("jk,kpc->jpc", a, Kn)
    sol = jnp.zeros((m, 6, 8 + C)).at[:, n_].set(Kn).at[:, t_].set(Kt)
    # y_b - y_a and Y_j - y_a as combinations of the stage derivatives, all columns
    eye_cols = jnp.concatenate([jnp.eye(6), jnp.zeros((6, 2 + C))], axis=1)
    step = eye_cols + h * jnp.einsum("j,jpc->pc", b, sol)
    stage = eye_cols[None] + h * jnp.einsum("jk,kpc->jpc", a, sol)
    Phi, Gam, c = step[:, :6], step[:, 6:8], step[:, 8:]
    Sy, St, Sc = stage[..., :6], stage[..., 6:8], stage[..., 8:]
    return Phi, Gam, c, Sy, St, Sc


class VelocitySystem(eqx.Module):
    """The collocation system of the velocity BVP on one surface: interval lengths `h`
    (N,), y' = A y + B theta + g at the Gauss points (`A` (N,3,6,6), `B` (N,3,6,2), `gv`
    (N,3,6)), the quadrature weights `wq` (N,3), the constraints' integrand weights
    (`w_vol`, `w_cen`, multiplying v_n), the geometry `g` and points `sg` (N,3) of the
    Gauss points, and the centroid height `zc`."""

    h: jax.Array
    A: jax.Array
    B: jax.Array
    gv: jax.Array
    wq: jax.Array
    w_vol: jax.Array
    w_cen: jax.Array
    g: dict
    sg: jax.Array
    zc: jax.Array


def _gauss_geometry(surf: Surface, kind: Kind, sv, amp, nematic):
    """Interval lengths h, the geometry g at the Gauss points, their quadrature weights
    wq, the centroid height and the activities there."""
    h = jnp.diff(surf.s)
    g = geometry_at(surf, GAUSS_C)
    if kind.nematic:
        if nematic is None:
            raise ValueError("nematic: a nematic scene needs the NematicField on surf")
        g["q"], g["w"] = nematic.q_stages, nematic.w_stages
    wq = h[:, None] * jnp.asarray(GAUSS_B)[None]
    # centroid height: int x z / int x
    zc = jnp.sum(wq * g["x"] * g["z"]) / jnp.sum(wq * g["x"])
    return h, g, wq, zc, activity_at(kind, sv, g, amp)


def velocity_system(surf: Surface, kind: Kind, sv, amp, nematic=None) -> VelocitySystem:
    """The `VelocitySystem` of `surf` for the scene values `sv` at activity ramp `amp`
    (`nematic`: see `solve_velocity`)."""
    h, g, wq, zc, a = _gauss_geometry(surf, kind, sv, amp, nematic)
    sg = surf.s[:-1, None] + h[:, None] * jnp.asarray(GAUSS_C)[None]  # (N,3)
    A, B, gv, w_vol, w_cen = linear_coefficients(g, a, sv, zc)
    return VelocitySystem(h=h, A=A, B=B, gv=gv, wq=wq, w_vol=w_vol, w_cen=w_cen, g=g, sg=sg, zc=zc)


def velocity_residual(surf: Surface, kind: Kind, sv, amp, stages, theta, nematic=None):
    """The velocity system of `surf` applied to given stage values (N,3,6) and theta:
    (h, A stages + B theta + g (N,3,6), wq w_vol, wq w_cen, zc), without forming A and B
    (`applied_coefficients`)."""
    h, g, wq, zc, a = _gauss_geometry(surf, kind, sv, amp, nematic)
    r, w_vol, w_cen = applied_coefficients(g, a, sv, zc, stages, theta)
    return h, r, wq * w_vol, wq * w_cen, zc


def solve_velocity(
    surf: Surface, kind: Kind, sv, amp, method: str = "structured", nematic=None
) -> Velocity:
    """Solve the velocity BVP on `surf` for the scene values `sv` at activity ramp `amp`.

    `method`: "structured" (default; O(N), `_structured_solve`) or "dense" (one LU of
    size 6 (N+1) + 2, kept as a cross-check). `nematic`: for nematic scenes, the
    `NematicField` on this surface (`_nematic.nematic_on_nodes` on the same nodes: its
    stage values sit at the Gauss points used here). vmap over surfaces and scenes.
    """
    n = surf.s.shape[0] - 1
    so = velocity_system(surf, kind, sv, amp, nematic)
    h, A, B, gv, wq = so.h, so.A, so.B, so.gv, so.wq
    w_vol, w_cen, g, sg, zc = so.w_vol, so.w_cen, so.g, so.sg, so.zc
    if method == "structured":
        Y, theta, stages = _structured_solve(
            h, A, B, gv, wq, w_vol, w_cen, kind.fixed_volume, sv[IDX["eta_V"]]
        )
        return _finish(Y, theta, stages, sg, g, wq, w_vol, zc)
    Phi, Gam, c, Sy, St, Sc = jax.vmap(_interval_maps)(h, A, B, gv[..., None])
    c, Sc = c[..., 0], Sc[..., 0]
    # One dense system for the nodal values and theta = (P, f^c). (With theta given,
    # the banded part alone is singular: a rigid translation a e_z satisfies every pole
    # condition; only the centroid row removes it, and that row is dense. The LU with
    # row equilibration handles the large entries of the pole intervals' maps, whose
    # 1/x coefficients act on components that the pole conditions set to zero.)
    nu = 6 * (n + 1) + 2
    iP, ifc = 6 * (n + 1), 6 * (n + 1) + 1
    i = jnp.arange(n)
    r = 6 * i[:, None] + jnp.arange(6)[None]  # (N,6) rows of interval i = cols of y_i
    M = jnp.zeros((nu, nu))
    M = M.at[r[:, :, None], r[:, None, :]].set(-Phi)
    M = M.at[r[:, :, None], r[:, None, :] + 6].set(jnp.broadcast_to(jnp.eye(6), Phi.shape))
    M = M.at[r, iP].set(-Gam[..., 0]).at[r, ifc].set(-Gam[..., 1])
    rhs = jnp.zeros(nu).at[r].set(c)
    # pole conditions v^s = t_n^s = d_s v_n = 0
    row = 6 * n
    for k, comp in enumerate((VF["vs"], VF["tns"], VF["dvn"])):
        M = M.at[row + k, comp].set(1.0)
        M = M.at[row + 3 + k, 6 * n + comp].set(1.0)
    # integral constraints over the stage values: sum_ij wq_ij w_ij vn(Y_ij)
    ivn = VF["vn"]

    def integral_row(wt):
        ww = wq * wt  # (N,3)
        ry = jnp.einsum("ij,ijq->iq", ww, Sy[:, :, ivn, :])  # (N,6) on y_i
        rt = jnp.einsum("ij,ijq->q", ww, St[:, :, ivn, :])
        rc = jnp.einsum("ij,ij->", ww, Sc[:, :, ivn])
        full = jnp.zeros(nu).at[r].add(ry).at[iP].add(rt[0]).at[ifc].add(rt[1])
        return full, rc

    vrow, vconst = integral_row(w_vol)
    crow, cconst = integral_row(w_cen)
    if kind.fixed_volume:
        M = M.at[row + 6].set(vrow)
        rhs = rhs.at[row + 6].set(-vconst)
    else:
        eta_V = sv[IDX["eta_V"]]
        M = M.at[row + 6].set(eta_V * vrow + jnp.zeros(nu).at[iP].set(1.0))
        rhs = rhs.at[row + 6].set(-eta_V * vconst)
    M = M.at[row + 7].set(crow)
    rhs = rhs.at[row + 7].set(-cconst)
    scale = 1.0 / jnp.max(jnp.abs(M), axis=1)
    sol = jnp.linalg.solve(M * scale[:, None], rhs * scale)
    Y = sol[: 6 * (n + 1)].reshape(n + 1, 6)
    theta = sol[6 * (n + 1) :]
    stages = jnp.einsum("ijpq,iq->ijp", Sy, Y[:-1]) + jnp.einsum("ijpq,q->ijp", St, theta) + Sc
    return _finish(Y, theta, stages, sg, g, wq, w_vol, zc)


def _finish(Y, theta, stages, sg, g, wq, w_vol, zc) -> Velocity:
    ivn = VF["vn"]
    dVdt = jnp.sum(wq * w_vol * stages[..., ivn])
    Css = g["C"] - g["Cp"]
    drs = jnp.sum(wq * (stages[..., ivn] * Css + stages[..., VF["dvs"]]), axis=1)
    rs = jnp.concatenate([jnp.zeros(1), jnp.cumsum(drs)])
    return Velocity(
        y=Y, stages=stages, s_stages=sg, P=theta[0], fc=theta[1], dVdt=dVdt, rs=rs, zc=zc
    )


def _structured_solve(h, A, B, gv, wq, w_vol, w_cen, fixed_volume, eta_V):
    """The collocation system solved in O(N) work and O(log N) sequential depth
    (`structured_solve_columns` with the one inhomogeneity `gv` (N,3,6)).

    Returns the nodal values (N+1, 6), theta (2,) and the stage values (N, 3, 6)."""
    zero = jnp.zeros(1)
    Y, theta, stages = structured_solve_columns(
        h, A, B, gv[..., None], wq * w_vol, wq * w_cen, zero, zero, fixed_volume, eta_V
    )
    return Y[..., 0], theta[:, 0], stages[..., 0]


def structured_solve_columns(h, A, B, G, q_vol, q_cen, c_vol, c_cen, fixed_volume, eta_V):
    """The collocation system for C inhomogeneities at once: G (N,3,6,C) in place of g
    at the Gauss points, and c_vol, c_cen (C,) added to the volume and centroid
    integrals, whose quadrature weights of v_n at the Gauss points are q_vol and q_cen
    (N,3: the weights wq times the integrands' w_vol, w_cen). One elimination of the
    system's matrix serves every column (each column is a right-hand side of the same
    factorisations). The chain of interval maps is reduced by orthogonal cyclic
    reduction (`chain.cyclic_reduction`).

    The pole conditions are applied inside the two pole intervals, whose maps run from
    the pole inwards (their 1/x coefficients only act on components that the conditions
    set to zero, so these maps stay well scaled). With theta = (P, f^c) given the system
    is singular: a rigid translation a e_z satisfies all of it, and the total force lies
    in the cokernel. So v_n(0) = a is pinned (a right-hand side of its own) and the t_n^s
    row of the north interval is left out of the elimination; that row, the volume and
    the centroid conditions then fix (P, f^c, a) of each column in a 3 x 3 solve.

    Returns the nodal values (N+1, 6, C), theta (2, C) and the stage values (N, 3, 6, C).
    """
    n = h.shape[0]
    C = G.shape[-1]
    if n < 3:
        raise ValueError(f"surf: the structured velocity solve needs >= 4 nodes, got {n + 1}")
    a_fwd = jnp.asarray(GAUSS_A)
    a_bwd = jnp.asarray(GAUSS_B)[None, :] - a_fwd
    # one vmapped call for all intervals: the north one runs backwards from the pole
    hs = h.at[-1].multiply(-1.0)
    a_all = jnp.concatenate([jnp.broadcast_to(a_fwd, (n - 1, 3, 3)), a_bwd[None]], axis=0)
    maps = jax.vmap(_interval_maps)(hs, A, B, G, a_all)
    Phi, Gam, c = (x[:-1] for x in maps[:3])
    PhiL, GamL, cL = (x[-1] for x in maps[:3])
    # right-hand sides: columns (the C inhomogeneities, P, f^c, a)
    ia = C + 2
    rhs = jnp.concatenate([c, Gam, jnp.zeros((n - 1, 6, 1))], axis=2)
    rhsL = jnp.concatenate([cL, GamL, jnp.zeros((6, 1))], axis=1)
    free0 = jnp.array([VF["dvs"], VF["mss"]])  # v^s = t_n^s = d_s v_n = 0, v_n(0) = a
    freeL = jnp.array([VF["dvs"], VF["mss"], VF["vn"]])  # v^s = t_n^s = d_s v_n = 0
    eye = jnp.eye(6)
    # first interval: y_1 - Phi_0[:, free0] xi0 = rhs_0 (+ Phi_0[:, vn] a); its QR leaves
    # 4 rows on y_1 alone (the boundary condition of the chain) and 2 rows for xi0
    b0 = rhs[0].at[:, ia].add(Phi[0][:, VF["vn"]])
    left0 = -Phi[0][:, free0]  # (6,2)
    Q0, _ = jnp.linalg.qr(left0, mode="complete")
    U0, W0, r0 = (Q0.T @ left0)[:2], Q0.T[:2], (Q0.T @ b0)
    # the chain y_{i+1} = Phi_i y_i + rhs_i, i = 1 .. N-2, reduced to one relation
    # between y_1 and y_{N-1}
    (E, F, g), levels = cyclic_reduction(-Phi[1:], jnp.broadcast_to(eye, Phi[1:].shape), rhs[1:])
    # last interval, backwards from the pole: y_{N-1} - PhiL[:, freeL] xiL = rhsL; with
    # the reduced relation and the 4 rows on y_1 one 15 x 15 system for (y_1, y_{N-1}, xiL)
    keep = jnp.array([k for k in range(6) if k != VF["tns"]])
    z = jnp.zeros
    Mend = jnp.concatenate(
        [
            jnp.concatenate([E, F, z((6, 3))], axis=1),
            jnp.concatenate([Q0.T[2:], z((4, 6)), z((4, 3))], axis=1),
            jnp.concatenate([z((5, 6)), eye[keep], -PhiL[keep][:, freeL]], axis=1),
        ],
        axis=0,
    )
    sol = jnp.linalg.solve(Mend, jnp.concatenate([g, r0[2:], rhsL[keep]], axis=0))  # (15,C+3)
    y1, y_last, xiL = sol[:6], sol[6:12], sol[12:]
    ys = back_substitute(levels, y1, y_last)  # y_1 .. y_{N-1}
    xi0 = jax.scipy.linalg.solve_triangular(U0, r0[:2] - W0 @ y1, lower=False)  # (2,C+3)
    ys = ys[:-1]  # y_1 .. y_{N-2}
    y0 = jnp.zeros((6, C + 3)).at[free0].set(xi0).at[VF["vn"], ia].set(1.0)
    yN = jnp.zeros((6, C + 3)).at[freeL].set(xiL)
    Yk = jnp.concatenate([y0[None], ys, y_last[None], yN[None]], axis=0)  # (N+1,6,C+3)
    # the left-out row, and the constraints, for each column
    res_tns = Yk[-2, VF["tns"]] - PhiL[VF["tns"]] @ Yk[-1] - rhsL[VF["tns"]]  # (C+3,)
    th_k = jnp.zeros((C + 3, 2)).at[C, 0].set(1.0).at[C + 1, 1].set(1.0)
    base = jnp.concatenate([Yk[:-2], Yk[-1:]], axis=0)  # the nodes the stage maps act on
    Sy_all, St_all, Sc_all = maps[3:]  # all intervals, the north one included
    stages_k = (
        jnp.einsum("ijpq,iqk->ijpk", Sy_all, base)
        + jnp.einsum("ijpq,kq->ijpk", St_all, th_k)
        + jnp.concatenate([Sc_all, jnp.zeros((n, 3, 6, 3))], axis=-1)
    )  # (N,3,6,C+3)
    vn_k = stages_k[:, :, VF["vn"], :]
    pad = jnp.zeros(3)
    vol = jnp.einsum("ij,ijk->k", q_vol, vn_k) + jnp.concatenate([c_vol, pad])
    cen = jnp.einsum("ij,ijk->k", q_cen, vn_k) + jnp.concatenate([c_cen, pad])
    row_v = vol if fixed_volume else eta_V * vol + jnp.zeros(C + 3).at[C].set(1.0)
    Gm = jnp.stack([res_tns, row_v, cen])  # (3, C+3)
    phi = jnp.linalg.solve(Gm[:, C:], -Gm[:, :C])  # (3, C): P, f^c, a of each column
    Y = Yk[..., :C] + jnp.einsum("npk,kc->npc", Yk[..., C:], phi)
    stages = stages_k[..., :C] + jnp.einsum("ijpk,kc->ijpc", stages_k[..., C:], phi)
    return Y, phi[:2], stages
