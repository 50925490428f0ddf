"""Multiple shooting for the stationary shape equations.

Unknowns z = [theta (global params), south pole free values (tss, C), north pole free
values (tss, tns, C, z), node states Y_1 .. Y_{M-2}]. Segment 0 starts from the south-pole
series, segments 1..M-2 from Y_k, segment M-1 from the north-pole series (backward).
Residual: E_k - Y_{k+1} (with the C jump at L1), E_{M-2} - E_{M-1} at the meeting node,
and s0(L1) = la L0 for a split interval.

The Jacobian is structured: each segment's flow is differentiated with respect to its own
start state and theta only (vmapped over segments); `linearise_blocks` returns it as the
blocks that `_blocksolve` factors in O(segments). `linearise` (dense) is kept for tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import jax
import jax.numpy as jnp

from .._model import equations as eq
from .._model.equations import IDX, L0, Layout
from .._solver.blocksolve import BlockSystem, factor


def rk4_path(rhs, y0, grid):
    """Classical RK4 on the fixed points `grid` (n+1,); returns the states (n+1, dim)."""

    def step(y, tt):
        h = tt[1] - tt[0]
        k1 = rhs(y)
        k2 = rhs(y + 0.5 * h * k1)
        k3 = rhs(y + 0.5 * h * k2)
        k4 = rhs(y + h * k3)
        y1 = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y1, y1

    pairs = jnp.stack([grid[:-1], grid[1:]], axis=-1)
    _, ys = jax.lax.scan(step, y0, pairs)
    return jnp.concatenate([y0[None], ys], axis=0)


@dataclass(frozen=True)
class ShootingProblem:
    """The shooting discretisation of one kind of scene at a fixed (segments, steps)."""

    layout: Layout
    segments: int
    steps: int

    # ---- sizes -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def p(self) -> int:
        return len(self.layout.params)

    @property
    def n_pole(self) -> int:
        return len(self.layout.south_free) + len(self.layout.north_free)

    @property
    def size(self) -> int:
        return self.p + self.n_pole + (self.segments - 2) * self.n

    @property
    def rows(self) -> int:
        """Number of residual equations (== size)."""
        return (self.segments - 1) * self.n + (1 if self.layout.kind.split else 0)

    @cached_property
    def split_node(self) -> int:
        return self.segments // 2 if self.layout.kind.split else -1

    # ---- unpacking ---------------------------------------------------------------------
    def unpack(self, z):
        p, n, M = self.p, self.n, self.segments
        theta = z[:p]
        south = z[p : p + 2]
        north = z[p + 2 : p + 6]
        Y = z[p + 6 :].reshape(M - 2, n)
        return theta, south, north, Y

    # ---- per-segment data --------------------------------------------------------------
    def seg_scale(self, theta, half):
        """ds/dt on each segment."""
        L = theta[self.layout.p("L")]
        if not self.layout.kind.split:
            return jnp.full(half.shape, L)
        L1 = theta[self.layout.p("L1")]
        return jnp.where(half == 0, L1, L - L1)

    def regions(self, half):
        """1 on the active interval, 0 on the passive one (step profiles)."""
        if self.layout.kind.split:
            return (half == 0).astype(jnp.float64)
        return jnp.ones(half.shape, jnp.float64)

    def start_south(self, south, theta, sv, mesh):
        """Start state of the south-pole segment (the series at s = eps)."""
        half = mesh["half"]
        scale = self.seg_scale(theta, half)
        reg = self.regions(half)
        e_s = mesh["grids"][0, 0] * scale[0]
        return eq.south_series(self.layout, south, theta, e_s, reg[0], sv)

    def start_north(self, north, theta, sv, mesh):
        """Start state of the north-pole segment (the series at s = L - eps)."""
        half = mesh["half"]
        scale = self.seg_scale(theta, half)
        reg = self.regions(half)
        T = 2.0 if self.layout.kind.split else 1.0
        e_n = (T - mesh["grids"][-1, 0]) * scale[-1]
        return eq.north_series(self.layout, north, theta, e_n, reg[-1], sv)

    def starts(self, z, sv, mesh):
        """Start state of every segment, (M, n)."""
        theta, south, north, Y = self.unpack(z)
        y_s = self.start_south(south, theta, sv, mesh)
        y_n = self.start_north(north, theta, sv, mesh)
        return jnp.concatenate([y_s[None], Y, y_n[None]], axis=0)

    def rhs_t(self, y, theta, scale, region, sv):
        return scale * eq.shape_rhs(self.layout, y, theta, region, sv)

    def flow_end(self, y0, theta, grid, half, sv):
        scale = self.seg_scale(theta, half)
        region = self.regions(half)
        return rk4_path(lambda y: self.rhs_t(y, theta, scale, region, sv), y0, grid)[-1]

    @staticmethod
    def _refine(grids):
        """Insert the midpoint of every step."""
        mid = 0.5 * (grids[:, 1:] + grids[:, :-1])
        out = jnp.stack([grids[:, :-1], mid], axis=-1).reshape(grids.shape[0], -1)
        return jnp.concatenate([out, grids[:, -1:]], axis=1)

    def map_segments(self, fn, starts, mesh, refined: int = 0):
        """Apply fn(y0, grid, half) to every segment (one vmap: every segment has n steps,
        the pole chunks included). `refined`: how many times every step is halved."""
        grids = mesh["grids"]
        for _ in range(int(refined)):
            grids = self._refine(grids)
        return jax.vmap(fn)(starts, grids, mesh["half"])

    def ends(self, starts, theta, sv, mesh, refined: int = 0):
        return self.map_segments(
            lambda y0, g, h: self.flow_end(y0, theta, g, h, sv), starts, mesh, refined
        )

    # ---- residual -----------------------------------------------------------------------
    def algebraic(self, z, E, sv):
        """Residual given the segment end states E (M, n): no integration here."""
        theta, _, _, Y = self.unpack(z)
        M = self.segments
        nxt = Y  # starts of segments 1..M-2
        prev = E[: M - 2]
        if self.layout.kind.split:
            k = self.split_node - 1  # segment k ends at the split node
            prev = prev.at[k].set(eq.jump_C(self.layout, prev[k], sv))
        parts = [(prev - nxt).reshape(-1), E[M - 2] - E[M - 1]]
        if self.layout.kind.split:
            s0_split = Y[self.split_node - 1, self.layout.i("s0")]
            parts.append(jnp.atleast_1d(s0_split - sv[IDX["la"]] * L0))
        return jnp.concatenate(parts)

    def residual(self, z, sv, mesh):
        theta = z[: self.p]
        E = self.ends(self.starts(z, sv, mesh), theta, sv, mesh)
        return self.algebraic(z, E, sv)

    def segment_flows(self, S, theta, sv, mesh, sv_dirs=None):
        """Every segment's end state E (M, n) and its derivatives with respect to the
        segment's own start, A (M, n, n), and to theta, B (M, n, p); with `sv_dirs`
        (e, len(sv)), also to the scene vector along those directions, Bs (M, n, e).
        One forward-mode pass a segment: E is its primal."""
        e = 0 if sv_dirs is None else sv_dirs.shape[0]

        def flow_jac(y0, grid, half):
            def f(a, b, c):
                end = self.flow_end(a, b, grid, half, sv if e == 0 else sv + c @ sv_dirs)
                return end, end

            c0 = jnp.zeros(e)
            argnums = (0, 1, 2) if e else (0, 1)
            jac, E = jax.jacfwd(f, argnums=argnums, has_aux=True)(y0, theta, c0)
            return (E, *jac)

        return self.map_segments(flow_jac, S, mesh)

    def linearise(self, z, sv, mesh):
        """Residual and its Jacobian, assembled from per-segment flow derivatives."""
        theta = z[: self.p]
        S = self.starts(z, sv, mesh)
        dS = jax.jacfwd(self.starts)(z, sv, mesh)  # (M, n, N): cheap, no integration

        E, A, B = self.segment_flows(S, theta, sv, mesh)
        dtheta = jnp.eye(self.p, self.size)
        dE = jnp.einsum("kij,kjN->kiN", A, dS) + jnp.einsum("kij,jN->kiN", B, dtheta)
        F = self.algebraic(z, E, sv)
        Gz, GE = jax.jacfwd(self.algebraic, argnums=(0, 1))(z, E, sv)
        J = Gz + jnp.einsum("rki,kiN->rN", GE, dE)
        return F, J, GE

    def block_shapes(self, extra: int = 0) -> BlockSystem:
        """The shapes and dtypes of `linearise_blocks`' Jacobian (`jax.ShapeDtypeStruct`
        leaves; `extra`: the number of `sv_dirs`), without tracing the integration:
        what the factors' structure needs."""
        M, n, p = self.segments, self.n, self.p
        q = p + extra
        f = lambda *shape: jax.ShapeDtypeStruct(shape, jnp.float64)
        split = self.layout.kind.split
        return BlockSystem(
            C0=f(n, len(self.layout.south_free)),
            A=f(M - 2, n, n),
            D=f(n, len(self.layout.north_free)),
            T=f(M - 1, n, q),
            split_u=f(n) if split else None,
            split_t=f(q) if split else None,
            ks=self.split_node if split else -1,
            p=p,
        )

    def linearise_blocks(self, z, sv, mesh, sv_dirs=None):
        """Residual, the Jacobian as a `BlockSystem` and the segment end states.

        `sv_dirs` (e, len(sv)): directions of the scene vector (e.g. the continuation
        parameter's unit vector) whose derivatives of the residual are further columns
        of the Jacobian, appended to theta's; they come with the segments' own
        derivatives, in the same forward-mode pass. Every segment's flow is
        differentiated with respect to its own start state and theta only; the pole
        series and the C jump are differentiated apart.
        """
        theta, south, north, Y = self.unpack(z)
        M, n, p = self.segments, self.n, self.p
        S = self.starts(z, sv, mesh)

        if sv_dirs is None:
            E, A, B = self.segment_flows(S, theta, sv, mesh)
            extra = None
        else:
            E, A, B, Bs = self.segment_flows(S, theta, sv, mesh, sv_dirs)
            extra = self._scene_columns(z, sv, mesh, sv_dirs, E, A, Bs)
        Ss_u, Ss_t = jax.jacfwd(self.start_south, argnums=(0, 1))(south, theta, sv, mesh)
        Sn_u, Sn_t = jax.jacfwd(self.start_north, argnums=(0, 1))(north, theta, sv, mesh)
        # d E_k / d theta, with the pole segments' starts depending on theta
        dE_t = B.at[0].add(A[0] @ Ss_t).at[-1].add(A[-1] @ Sn_t)
        C0 = A[0] @ Ss_u
        Ak = A[1:-1]
        T = dE_t[:-1]
        if self.layout.kind.split:
            k = self.split_node - 1  # the segment that ends at the split node
            Jj = jax.jacfwd(lambda y: eq.jump_C(self.layout, y, sv))(E[k])
            if k == 0:
                C0 = Jj @ C0
            else:
                Ak = Ak.at[k - 1].set(Jj @ Ak[k - 1])
            T = T.at[k].set(Jj @ T[k])
        # the meeting row block: E_{M-2} - E_{M-1}
        T = T.at[M - 2].add(-dE_t[-1])
        D = -(A[-1] @ Sn_u)
        split_u = split_t = None
        if self.layout.kind.split:
            split_u = jnp.zeros(n).at[self.layout.i("s0")].set(1.0)
            split_t = jnp.zeros(p)
        F = self.algebraic(z, E, sv)
        if extra is not None:
            e = extra.shape[1]
            T = jnp.concatenate([T, extra[: (M - 1) * n].reshape(M - 1, n, e)], axis=2)
            if self.layout.kind.split:
                split_t = jnp.concatenate([split_t, extra[-1]])
        bs = BlockSystem(
            C0=C0,
            A=Ak,
            D=D,
            T=T,
            split_u=split_u,
            split_t=split_t,
            ks=self.split_node if self.layout.kind.split else -1,
            p=p,
        )
        return F, bs, E

    def _scene_columns(self, z, sv, mesh, sv_dirs, E, A, Bs):
        """dR/dsv along `sv_dirs` (rows, e), from the flows' derivatives: the starts'
        and the algebraic rows' own dependence on sv (no integration) added."""
        e = sv_dirs.shape[0]
        at = lambda c: sv + c @ sv_dirs
        c0 = jnp.zeros(e)
        dS = jax.jacfwd(lambda c: self.starts(z, at(c), mesh))(c0)  # (M, n, e)
        dE = jnp.einsum("kij,kje->kie", A, dS) + Bs
        alg = lambda E_, c: self.algebraic(z, E_, at(c))
        col = lambda dE_j, dc: jax.jvp(alg, (E, c0), (dE_j, dc))[1]
        return jax.vmap(col, in_axes=(2, 0), out_axes=1)(dE, jnp.eye(e))

    def propagate_local(self, z, E, sv, local):
        """The residual change from the segment end-state changes `local` (M, n)."""
        return jax.jvp(lambda e: self.algebraic(z, e, sv), (E,), (local,))[1]

    def error_estimate(self, z, sv, mesh, op=None, E=None, refine: int = 0):
        """Global error estimate of z by step halving: delta z = J^-1 G_E (16/15)(E_h - E_h/2).

        The per-segment flow error of RK4 at step h is (Phi_h - Phi_h/2) 16 / 15; it is
        propagated to the unknowns through the linearised shooting system. (Halving, not
        doubling: the doubled steps of the geometric pole grids would leave RK4's
        stability region for the pole's singular modes.) z + delta z is the Richardson
        extrapolation of the discrete solution: the root of the shooting system whose
        flows are the extrapolated Phi_h - (16/15)(Phi_h - Phi_h/2), to first order.

        `op`: a factored Jacobian near z to use for J^-1 (Newton's last one); without it
        the Jacobian at z is assembled and factored here. `E`: the segment end states at
        z if already integrated (`dense_pass`). `refine`: chord iterations on the
        extrapolated system, F(z + dz) - G_E local = 0 (a residual and a solve each), which
        remove the error of a stale `op` (e.g. a warm start's chord steps) and of Newton's
        tolerance from delta z. Returns (delta z, local error (M, n)).
        """
        local, E = self.local_error(z, sv, mesh, E=E)
        if op is None:
            _, bs, _ = self.linearise_blocks(z, sv, mesh)
            op = factor(bs)
        b = self.propagate_local(z, E, sv, local)
        dz = op.solve(b)
        for _ in range(refine):
            dz = dz - op.solve(self.residual(z + dz, sv, mesh) - b)
        return dz, local

    def local_error(self, z, sv, mesh, E=None):
        """Per-segment RK4 error of the end states, (Phi_h - Phi_h/2) 16 / 15, (M, n), and
        the end states E = Phi_h (integrated here unless given)."""
        theta = z[: self.p]
        S = self.starts(z, sv, mesh)
        if E is None:
            E = self.ends(S, theta, sv, mesh)
        E_r = self.ends(S, theta, sv, mesh, refined=True)
        return (E - E_r) * (16.0 / 15.0), E

    # ---- dense output -------------------------------------------------------------------
    def dense_pass(self, z, sv, mesh, refined: int = 0):
        """One integration of every segment on its own grid, with the area and volume
        integrands 2 pi x and pi x^2 sin psi appended to the state (RK4 alongside the
        shape, so the y-part is the shooting flow itself). `refined`: every step halved
        that many times (the states are still returned at the segment grid's points).

        Returns (s (M, n+1), y (M, n+1, dim) at the segment grid's points ordered by
        increasing s, area, volume, E (M, n) the segment end states as `ends` gives them).
        """
        theta, south, north, _ = self.unpack(z)
        S = self.starts(z, sv, mesh)
        lay = self.layout
        ix, ipsi = lay.i("x"), lay.i("psi")

        def path(y0, grid, half):
            scale = self.seg_scale(theta, half)
            region = self.regions(half)

            def rhs(ya):
                y = ya[:-2]
                x, psi = y[ix], y[ipsi]
                extra = jnp.stack([2 * jnp.pi * x, jnp.pi * x**2 * jnp.sin(psi)])
                return jnp.concatenate([self.rhs_t(y, theta, scale, region, sv), scale * extra])

            return rk4_path(rhs, jnp.concatenate([y0, jnp.zeros(2)]), grid)

        P = self.map_segments(path, S, mesh, refined=refined)
        P = P[:, :: 2 ** int(refined)]  # (M, n+1, dim + 2)
        E, inc = P[:, -1, :-2], P[:, -1, -2:]
        ys = P[..., :-2]
        grids = mesh["grids"]
        # the last segment runs backward: flip it
        ys = ys.at[-1].set(ys[-1, ::-1])
        grids = grids.at[-1].set(grids[-1, ::-1])
        s = self.t_to_s(grids, theta)
        # the pole caps not covered by the segments (series: x ~ eps, C0 at the pole)
        scale = self.seg_scale(theta, mesh["half"])
        T = 2.0 if lay.kind.split else 1.0
        e_s = mesh["grids"][0, 0] * scale[0]
        e_n = (T - mesh["grids"][-1, 0]) * scale[-1]
        C0, CL = south[1], north[2]
        caps = jnp.stack([jnp.pi * (e_s**2 + e_n**2), jnp.pi * (C0 * e_s**4 + CL * e_n**4) / 8])
        total = inc[:-1].sum(axis=0) - inc[-1] + caps
        return s, ys, total[0], total[1], E

    def t_to_s(self, t, theta):
        L = theta[self.layout.p("L")]
        if not self.layout.kind.split:
            return L * t
        L1 = theta[self.layout.p("L1")]
        return jnp.where(t <= 1.0, L1 * t, L1 + (L - L1) * (t - 1.0))

    def pole_values(self, z, sv):
        """Full states at s = 0 and s = L."""
        theta, south, north, _ = self.unpack(z)
        lay = self.layout
        y0 = eq.south_series(lay, south, theta, 0.0, 1.0, sv)
        yL = eq.north_series(lay, north, theta, 0.0, 0.0 if lay.kind.split else 1.0, sv)
        return y0, yL
