"""The linearised shape dynamics at a steady state, on a smooth basis of displacements.

The dynamics moves material points with the surface velocity, which the velocity BVP
gives as a function of the shape (`_collocation.velocity`). At a steady state that
velocity vanishes, so a small displacement delta X = h n + w t of the material points
(normal h, tangential w) grows as d(delta X)/dt = J delta X with J delta X the velocity
of the displaced shape: the normal and tangential velocity v_n, v^s at the nodes. J is
the derivative of the velocity solve along each displacement direction, all directions
as right-hand sides of one elimination (`linearisation_kernel`).

The directions are a cosine series for h and a sine series for w in s / L: they satisfy
the pole conditions of a smooth axisymmetric displacement (d_s h = 0 and w = 0 at the
poles), and each field's image is projected back onto its series by least squares at
the nodes. On nodal values instead (one direction per node), the linearisation holds
spurious slow modes: tangential fields near a pole that are divergence-free away from
it (w ~ 1 / sin s on a sphere), which no smooth displacement is and which the nodes
resolve worse the finer they are (measured on the homogeneous sphere: a leading
eigenvalue of -0.15, +0.025, +0.010 at 33, 65, 129 nodes, where the series gives -11.313
on all three). On a sphere the series holds the exact eigenmodes (P_l(cos s) and its
derivative are trigonometric polynomials of degree l).

The displaced shape is built by the kinematics of the dynamics' own time update
(`_dynamics.update.euler_update` with the displacement as velocity, then the curvature
reset), so the linearisation is that of the scheme `evolve` steps.
"""

from __future__ import annotations

import functools

import interpax
import jax
import jax.numpy as jnp

from .._collocation.gauss import GAUSS_B, GAUSS_C
from .._collocation.nematic import nematic_on_nodes
from .._collocation.surface import SF, Surface
from .._collocation.velocity import (
    VF,
    Velocity,
    structured_solve_columns,
    velocity_residual,
    velocity_system,
)
from .._dynamics.update import curvature_from_shape, euler_update, volume_area
from .._model.equations import IDX
from .._model.scene import Kind
from .._solver.compile import kernel_jit


def displacement_velocity(surf: Surface, h, w) -> Velocity:
    """A `Velocity` whose normal and tangential components are the displacement (h, w)
    at the nodes (their s-derivatives from cubic splines, d_s h = 0 at the poles) and
    whose arclength rate is r_s = int (h C_s^s + d_s w) ds: the input of `euler_update`
    that moves the material points by (h, w) per unit time."""
    s = surf.s
    n = s.shape[0]
    with jax.numpy_dtype_promotion("standard"):
        sh = interpax.CubicSpline(s, h, bc_type=((1, 0.0), (1, 0.0)), check=False)
        sw = interpax.CubicSpline(s, w, check=False)
        dh, dw = sh(s, nu=1), sw(s, nu=1)
        step = jnp.diff(s)
        sg = (s[:-1, None] + step[:, None] * jnp.asarray(GAUSS_C)[None]).ravel()
        vals = surf.spline()(sg)
        Css = vals[:, SF["C"]] - vals[:, SF["Cp"]]
        integrand = (sh(sg) * Css + sw(sg, nu=1)).reshape(n - 1, 3)
    drs = jnp.sum(step[:, None] * jnp.asarray(GAUSS_B)[None] * integrand, axis=1)
    y = jnp.zeros((n, 6))
    y = y.at[:, VF["vs"]].set(w).at[:, VF["dvs"]].set(dw)
    y = y.at[:, VF["vn"]].set(h).at[:, VF["dvn"]].set(dh)
    zero = jnp.zeros(())
    return Velocity(
        y=y,
        stages=jnp.zeros((n - 1, 3, 6)),
        s_stages=sg.reshape(n - 1, 3),
        P=zero,
        fc=zero,
        dVdt=zero,
        rs=jnp.concatenate([jnp.zeros(1), jnp.cumsum(drs)]),
        zc=zero,
    )


def series_bases(s, n_series: int):
    """(cosine basis of h (N+1, K+1), sine basis of w (N+1, K)) at the nodes s, K =
    n_series: cos(k pi s / L), k = 0..K, and sin(k pi s / L), k = 1..K."""
    k = jnp.arange(n_series + 1, dtype=s.dtype)
    arg = jnp.pi * s[:, None] * k[None] / s[-1]
    return jnp.cos(arg), jnp.sin(arg[:, 1:])


@functools.lru_cache(maxsize=32)
def linearisation_kernel(kind: Kind, n_nodes: int, n_series: int):
    """The jitted map (surface s, y, scene values, nematic guess) -> the images of the
    2 n_series + 1 basis directions: (v_n, v^s at the nodes, q at the nodes (nematic;
    else zeros), dV, dz_c) per direction, and the steady shape's (v_n, v^s, q) (its
    velocity is the steady residual). One compiled function per (kind, nodes, series length).

    The velocity solve's derivative comes from the implicit function theorem: a
    direction changes the collocation system's coefficients (A, B, g, the interval
    lengths h and the constraints' weights: derivatives of cheap, elementwise
    functions of the shape), and the velocity's derivative solves the same system with
    the right-hand side that change makes on the steady velocity. So one elimination
    of the steady shape's system serves every direction, as a column each
    (`structured_solve_columns`), where a derivative through the solve would repeat its
    elimination's work for each one."""

    def run(s, y, sv, q0, w0):
        surf = Surface(s=s, y=y)
        Bh, Bw = series_bases(s, n_series)
        lc = sv[IDX["lc"]]

        def order_of(shape, guess):
            return nematic_on_nodes(
                shape.s, shape.y[:, SF["x"]], shape.y[:, SF["psi"]], lc, guess[0], guess[1]
            )

        # the perturbed shapes' nematic solves start from the steady shape's q
        guess = (q0, w0)
        if kind.nematic:
            base = order_of(surf, guess)
            guess = (base.q, base.w)

        def moved_shape(a):
            # the material points moved by (h, w) = the series with coefficients a, to
            # first order (what one Euler step of unit length with that velocity does)
            h = Bh @ a[: n_series + 1]
            w = Bw @ a[n_series + 1 :]
            moved = euler_update(surf, displacement_velocity(surf, h, w), kind, sv, 1.0, 1.0)
            moved = curvature_from_shape(moved)
            return moved, (order_of(moved, guess) if kind.nematic else None)

        m = 2 * n_series + 1
        a0 = jnp.zeros(m)
        # a = 0 is the steady shape itself (through the same kinematics): its velocity
        # is the residual, and its system's elimination serves every direction
        steady, nem0 = moved_shape(a0)
        so = velocity_system(steady, kind, sv, 1.0, nematic=nem0)
        h, A, B, g = so.h, so.A, so.B, so.gv
        q_vol, q_cen = so.wq * so.w_vol, so.wq * so.w_cen
        q_s = nem0.q if kind.nematic else jnp.zeros_like(s)
        fixed, eta_V = kind.fixed_volume, sv[IDX["eta_V"]]
        zero = jnp.zeros(1)
        Y, theta, stages = structured_solve_columns(
            h, A, B, g[..., None], q_vol, q_cen, zero, zero, fixed, eta_V
        )
        Y, theta, stages = Y[..., 0], theta[:, 0], stages[..., 0]
        # the stage derivatives K = A Y + B theta + g of the steady velocity
        K = jnp.einsum("ijpq,ijq->ijp", A, stages) + jnp.einsum("ijpq,q->ijp", B, theta) + g
        vn = stages[..., VF["vn"]]

        def applied(a):
            # the moved shape's system applied to the steady velocity: its derivative
            # along a direction is dA Y + dB theta + dg (A is never formed per direction)
            moved, nem = moved_shape(a)
            hm, r, qv, qc, zc = velocity_residual(moved, kind, sv, 1.0, stages, theta, nematic=nem)
            q = nem.q if nem is not None else jnp.zeros_like(moved.s)
            V, _ = volume_area(moved)
            return (hm, r, jnp.sum(qv * vn), jnp.sum(qc * vn)), (q, V, zc)

        _, along = jax.linearize(applied, a0)

        def change(e):
            # a direction's right-hand side: (dA Y + dB theta + dg) + (dh / h) K at the
            # stages (the interval lengths enter the collocation equations as h A, h B,
            # h g on the scaled stage derivatives h K), and the change of the
            # constraints' weights on the steady v_n
            (dh, dr, c_vol, c_cen), rest = along(e)
            return (dr + (dh / h)[:, None, None] * K, c_vol, c_cen), rest

        # all directions at once: the linearised map's matrices are the steady shape's,
        # so under vmap the directions become columns of their solves (a nematic
        # solve's tridiagonal and dense LUs, the splines' solves), not a batch of
        # factorisations (large batched LAPACK calls can deadlock jaxlib's CPU thread
        # pool: a derivative through the velocity solve did so at 513 nodes, 8
        # directions a batch)
        (rhs, c_vol, c_cen), (dq, dV, dzc) = jax.vmap(change)(jnp.eye(m))
        rhs = jnp.moveaxis(rhs, 0, -1)
        dY, _, _ = structured_solve_columns(h, A, B, rhs, q_vol, q_cen, c_vol, c_cen, fixed, eta_V)
        cols = (dY[:, VF["vn"]].T, dY[:, VF["vs"]].T, dq, dV, dzc)
        return cols, (Y[:, VF["vn"]], Y[:, VF["vs"]], q_s)

    return kernel_jit(run)
