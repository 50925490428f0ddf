"""The nematic order q on a given shape (App. "Nematic order parameter on an axisymmetric
surface"): eq:ode_nematic_1/2,

    d_s q = w,    d_s w = q (q^2 - 1) / (2 lc^2) + (cos psi / x) (4 (cos psi / x) q - w),

with q = 0 at both poles (eq:ode_nematic_bc1), solved quasi-statically on a fixed shape
by 3-stage Gauss collocation (the scheme of `_velocity`) and Newton.

Newton on the collocation equations is quasilinearisation: at the current stage values
Y* the linear problem y' = A(s) y + g(s), A = df/dy(Y*), g = f(Y*) - A Y*, is collocated
exactly like the velocity BVP (stages eliminated per interval, vmapped), leaving the
nodal values in one banded system of size 2 (N+1), solved densely with row
equilibration (N <~ 500 here). The Gauss points are interior, so cos psi / x is never
evaluated at a pole. Only q = 0 is imposed at the poles: of the two local solutions
q ~ s^2 and q ~ s^-2 the collocation polynomial can only hold the regular one, and
w(0) = w(L) = 0 (eq:ode_nematic_bc2) then holds to discretisation error (tested).

The core `nematic_collocation` is a pure function of arrays (jit / vmap); `solve_nematic`
is the public wrapper for a `SteadyState` or a dynamics `Surface`.
"""

from __future__ import annotations

import math

import equinox as eqx
import interpax
import jax
import jax.numpy as jnp
import numpy as np

from .._discretisation.sampling import half_interpolants
from .._model.nematic_sphere import sphere_nematic
from .._model.scene import Scene
from .._results import RESULTS, SolverError
from .._solver.compile import kernel_jit
from .._steady.state import SteadyState
from .gauss import GAUSS_A, GAUSS_B, GAUSS_C
from .surface import SF, Surface

# Lagrange basis of the Gauss points evaluated at t = 0 and t = 1: extrapolates the
# stage derivatives to the interval ends (the pole curvatures W0 = q''(0), WL = q''(L))
_V = np.vander(GAUSS_C, 3, increasing=True)
_ELL0 = np.linalg.solve(_V.T, np.array([1.0, 0.0, 0.0]))
_ELL1 = np.linalg.solve(_V.T, np.array([1.0, 1.0, 1.0]))


class NematicField(eqx.Module):
    """q and w = d_s q on a shape.

    `s`: (N+1,) nodes; `q`, `w`: (N+1,) nodal values; `s_stages`, `q_stages`, `w_stages`:
    (N, 3) at the Gauss points (the collocation solution there, which the velocity BVP
    uses); `W0`, `WL`: d_s w at the poles; `result`: RESULTS code; `steps`: Newton
    iterations; `correction`: max |last Newton correction|.
    """

    s: jax.Array
    q: jax.Array
    w: jax.Array
    s_stages: jax.Array
    q_stages: jax.Array
    w_stages: jax.Array
    W0: jax.Array
    WL: jax.Array
    result: RESULTS
    steps: jax.Array
    correction: jax.Array

    @classmethod
    def zeros(cls, n_nodes: int) -> NematicField:
        """A zero field of the shapes a solve on `n_nodes` nodes returns (a placeholder in
        a loop's carried state)."""
        zero = jnp.zeros(())
        nodal, stages = jnp.zeros(n_nodes), jnp.zeros((n_nodes - 1, 3))
        return cls(
            s=nodal,
            q=nodal,
            w=nodal,
            s_stages=stages,
            q_stages=stages,
            w_stages=stages,
            W0=zero,
            WL=zero,
            result=RESULTS.successful,
            steps=jnp.zeros((), jnp.int64),
            correction=zero,
        )


def stage_points(s):
    """(N, 3) Gauss points of the intervals of the nodes `s` (N+1,)."""
    h = jnp.diff(s)
    return s[:-1, None] + h[:, None] * jnp.asarray(GAUSS_C)[None]


def cot_from_nodes(s, x, psi):
    """cos psi / x at the Gauss points from node values, with the splines of a `Surface`
    (x clamped to d_s x = +-1 at the poles, psi not-a-knot)."""
    sg = stage_points(s)
    with jax.numpy_dtype_promotion("standard"):
        sx = interpax.CubicSpline(s, x, bc_type=((1, 1.0), (1, -1.0)), check=False)
        sp = interpax.CubicSpline(s, psi, check=False)
        return jnp.cos(sp(sg)) / sx(sg)


def hermite_stages(s, q, w):
    """Stage values of (q, w) from nodal values by cubic Hermite interpolation: the
    Newton start from a nodal guess. Returns (N, 3, 2)."""
    h = jnp.diff(s)[:, None]
    t = jnp.asarray(GAUSS_C)[None]
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    d00, d10 = (6 * t**2 - 6 * t) / h, 3 * t**2 - 4 * t + 1
    d01, d11 = (-6 * t**2 + 6 * t) / h, 3 * t**2 - 2 * t
    qa, qb, wa, wb = q[:-1, None], q[1:, None], w[:-1, None], w[1:, None]
    qs = h00 * qa + h10 * h * wa + h01 * qb + h11 * h * wb
    ws = d00 * qa + d10 * wa + d01 * qb + d11 * wb
    return jnp.stack([qs, ws], axis=-1)


def _rhs(cot, y, lc):
    q, w = y[..., 0], y[..., 1]
    return jnp.stack([w, q * (q * q - 1.0) / (2.0 * lc**2) + cot * (4.0 * cot * q - w)], axis=-1)


def _jac(cot, y, lc):
    q = y[..., 0]
    one, zero = jnp.ones_like(q), jnp.zeros_like(q)
    row0 = jnp.stack([zero, one], axis=-1)
    row1 = jnp.stack([(3.0 * q * q - 1.0) / (2.0 * lc**2) + 4.0 * cot**2, -cot], axis=-1)
    return jnp.stack([row0, row1], axis=-2)


def _interval_maps(h, A, g):
    """y_b = Phi y_a + c and stage values Y = Sy y_a + Sc of one interval of the linear
    collocation K_j = A_j (y_a + h sum_k a_jk K_k) + g_j (2 components, 3 stages)."""
    a, b = jnp.asarray(GAUSS_A), jnp.asarray(GAUSS_B)
    M = jnp.eye(6) - (jnp.einsum("jpq,jk->jpkq", A, a) * h).reshape(6, 6)
    sol = jnp.linalg.solve(M, jnp.concatenate([A.reshape(6, 2), g.reshape(6, 1)], axis=1))
    sol = sol.reshape(3, 2, 3)
    Ky, Kc = sol[..., :2], sol[..., 2]
    Phi = jnp.eye(2) + h * jnp.einsum("j,jpq->pq", b, Ky)
    c = h * jnp.einsum("j,jp->p", b, Kc)
    Sy = jnp.eye(2)[None] + h * jnp.einsum("jk,kpq->jpq", a, Ky)
    Sc = h * jnp.einsum("jk,kp->jp", a, Kc)
    return Phi, c, Sy, Sc


def _linear_solve(h, A, g):
    """Nodal values (N+1, 2) and stages (N, 3, 2) of the collocated linear problem with
    q(0) = q(L) = 0.

    The pole values q_0 = q_N = 0 are eliminated rather than imposed by extra rows: the
    pole intervals' maps act on q_0 with O(1 / (h s_1)) entries (the 4 cot^2 q term), and
    keeping that column in the LU leaves ~1e-8 noise on the first interval (measured,
    513 nodes); without it the noise is at roundoff.
    """
    n = h.shape[0]
    Phi, c, Sy, Sc = jax.vmap(_interval_maps)(h, A, g)
    nu = 2 * (n + 1)
    i = jnp.arange(n)
    r = 2 * i[:, None] + jnp.arange(2)[None]  # (N,2): rows of interval i = cols of y_i
    M = jnp.zeros((2 * n, nu))
    M = M.at[r[:, :, None], r[:, None, :]].set(-Phi)
    M = M.at[r[:, :, None], r[:, None, :] + 2].set(jnp.broadcast_to(jnp.eye(2), Phi.shape))
    rhs = c.reshape(-1)
    keep = jnp.array([1, *range(2, 2 * n), 2 * n + 1])  # all but q_0 and q_N
    M = M[:, keep]
    scale = 1.0 / jnp.max(jnp.abs(M), axis=1)
    x = jnp.linalg.solve(M * scale[:, None], rhs * scale)
    Y = jnp.zeros(nu).at[keep].set(x).reshape(n + 1, 2)
    stages = jnp.einsum("ijpq,iq->ijp", Sy, Y[:-1]) + Sc
    return Y, stages


def nematic_collocation(
    s, cot, lc, q0, w0, *, tol: float = 1e-10, max_steps: int = 30
) -> NematicField:
    """Solve eq:ode_nematic_1/2 with q(0) = q(L) = 0 by collocation and Newton.

    `s`: (N+1,) nodes (s[0] = 0, s[-1] = L); `cot`: (N, 3) cos psi / x at the Gauss
    points `stage_points(s)`; `lc`: nematic length; `q0`, `w0`: (N+1,) nodal guess
    (Newton converges to the branch nearest to it: start from the sphere profile or the
    previous shape's q). Newton stops when the largest correction is below `tol`
    (absolute; q is O(1)). Pure and traceable: jit and vmap it.
    """
    s = jnp.asarray(s, dtype=jnp.float64)
    h = jnp.diff(s)
    lc = jnp.asarray(lc, dtype=jnp.float64)

    def newton(Ys):
        A = _jac(cot, Ys, lc)
        g = _rhs(cot, Ys, lc) - jnp.einsum("ijpq,ijq->ijp", A, Ys)
        return _linear_solve(h, A, g)

    def cond(st):
        _, _, k, corr = st
        return (k < max_steps) & (corr > tol)

    def body(st):
        _, Ys, k, _ = st
        Y, Ys_new = newton(Ys)
        corr = jnp.max(jnp.abs(Ys_new - Ys))
        corr = jnp.where(jnp.isfinite(corr), corr, jnp.inf)
        return Y, Ys_new, k + 1, corr

    Ys0 = hermite_stages(s, jnp.asarray(q0, jnp.float64), jnp.asarray(w0, jnp.float64))
    Y0 = jnp.stack([q0, w0], axis=-1).astype(jnp.float64)
    init = (Y0, Ys0, jnp.zeros((), jnp.int64), jnp.asarray(jnp.inf))
    Y, Ys, k, corr = jax.lax.while_loop(cond, body, init)
    F = _rhs(cot, Ys, lc)  # stage derivatives
    W0 = jnp.asarray(_ELL0) @ F[0, :, 1]
    WL = jnp.asarray(_ELL1) @ F[-1, :, 1]
    ok = (corr <= tol) & jnp.all(jnp.isfinite(Y))
    result = RESULTS.where(ok, RESULTS.successful, RESULTS.nonlinear_divergence)
    return NematicField(
        s=s,
        q=Y[:, 0],
        w=Y[:, 1],
        s_stages=stage_points(s),
        q_stages=Ys[..., 0],
        w_stages=Ys[..., 1],
        W0=W0,
        WL=WL,
        result=result,
        steps=k,
        correction=corr,
    )


def nematic_on_nodes(
    s, x, psi, lc, q0, w0, *, tol: float = 1e-10, max_steps: int = 30
) -> NematicField:
    """`nematic_collocation` on a shape given by node values (s, x, psi), interpolated
    as a `Surface` is (pure; jit / vmap)."""
    return nematic_collocation(
        s, cot_from_nodes(s, x, psi), lc, q0, w0, tol=tol, max_steps=max_steps
    )


def sphere_guess(s, lc):
    """Nodal (q, w) of the unit-sphere solution (`_nematic_sphere`), stretched to
    [0, L] = [0, s[-1]]: the default Newton start. numpy."""

    s = np.asarray(s, dtype=float)
    ref = sphere_nematic(float(lc))
    if ref is None:
        raise ValueError(
            f"scene.lc = {lc}: no ordered nematic state on the sphere (lc >= 1/2 has only q = 0)"
        )
    ss, qq, ww = ref[0], ref[1], ref[2]
    f = math.pi / s[-1]
    return np.interp(s * f, ss, qq), np.interp(s * f, ss, ww) * f


# --------------------------------------------------------------------------------------
# public wrapper


def _steady_nodes(state, n: int) -> np.ndarray:
    """n nodes uniform in s; for a split state, uniform on each side of L1 with a node at
    L1 (where C_s^s jumps and cos psi / x has a kink)."""
    L = float(state.L)
    if not state.kind.split:
        return np.linspace(0.0, L, n)
    L1 = float(state.L1)
    n1 = min(max(int(round((n - 1) * L1 / L)), 1), n - 2)
    return np.concatenate([np.linspace(0.0, L1, n1 + 1), np.linspace(L1, L, n - n1)[1:]])


def _steady_cot(state, sg: np.ndarray) -> np.ndarray:
    """cos psi / x of a SteadyState at the points `sg` (the Hermite interpolant of its
    dense output, one per side of L1: `_sampling.half_interpolants`)."""

    lay = state.layout
    ix, ip = lay.i("x"), lay.i("psi")
    out = np.empty_like(sg)
    L1 = float(state.L1) if state.kind.split else None
    for k, (interp, _, _) in enumerate(half_interpolants(state)):
        sel = np.ones(sg.shape, bool) if L1 is None else (sg < L1 if k == 0 else sg >= L1)
        Y = interp(sg[sel])
        out[sel] = np.cos(Y[:, ip]) / Y[:, ix]
    return out


def solve_nematic(
    shape,
    scene=None,
    *,
    nodes: int | None = None,
    guess: NematicField | None = None,
    tol: float = 1e-10,
    max_steps: int = 30,
    throw: bool = True,
) -> NematicField:
    """The nematic field q (and w = d_s q) minimising eq:nematic_freeEnergy_q on a given
    shape, q > 0 circumferential, q = 0 at the poles (eq:ode_nematic_1/2).

    **Arguments:**

    - `shape`: a `SteadyState` (single) or a dynamics `Surface`.
    - `scene`: gives lc (default: the SteadyState's own scene; required for a Surface).
    - `nodes`: collocation nodes, uniform in s (a node at L1 for split states; default
      129). For a Surface the surface's own nodes are used and `nodes` must be None.
    - `guess`: a previous `NematicField` on the same number of nodes (warm start);
      default the unit-sphere profile stretched to [0, L].
    - `tol`, `max_steps`: Newton stops when the largest correction is below `tol`.
    - `throw`: raise `SolverError` if Newton does not converge.

    **Returns:** a `NematicField`.
    """

    if isinstance(shape, SteadyState):
        if shape.batched:
            raise ValueError("shape: index a batched SteadyState first")
        if scene is None:
            scene = shape.scene
        if nodes is None:
            nodes = 129
        if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 5:
            raise ValueError(f"nodes must be an integer >= 5, got {nodes!r}")
        s = _steady_nodes(shape, nodes)
        cot = None
    elif isinstance(shape, Surface):
        if nodes is not None:
            raise ValueError("nodes: a Surface brings its own nodes; leave nodes=None")
        if scene is None:
            raise ValueError("scene: required with a Surface (it gives lc)")
        s = np.asarray(shape.s)
        if s.ndim != 1 or s.shape[0] < 5 or np.any(np.diff(s) <= 0) or s[0] != 0.0:
            raise ValueError("shape: a single Surface with >= 5 increasing nodes from s = 0")
    else:
        raise ValueError(f"shape must be a SteadyState or a Surface, got {type(shape).__name__}")
    if not isinstance(scene, Scene) or scene.batch_size is not None:
        raise ValueError("scene must be a single epishell_jax.Scene")
    if not (isinstance(tol, float) and 0 < tol < 1):
        raise ValueError(f"tol must be a float in (0, 1), got {tol!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    lc = float(scene.lc)
    if guess is not None:
        if not isinstance(guess, NematicField) or guess.q.shape != s.shape:
            raise ValueError(f"guess must be a NematicField on {s.shape[0]} nodes")
        q0, w0 = np.asarray(guess.q), np.asarray(guess.w)
    else:
        q0, w0 = sphere_guess(s, lc)
    if isinstance(shape, Surface):
        y = shape.y
        out = _jit_nodes(tol, max_steps)(
            jnp.asarray(s), y[:, SF["x"]], y[:, SF["psi"]], lc, jnp.asarray(q0), jnp.asarray(w0)
        )
    else:
        cot = _steady_cot(shape, np.asarray(stage_points(jnp.asarray(s))))
        out = _jit_core(tol, max_steps)(
            jnp.asarray(s), jnp.asarray(cot), lc, jnp.asarray(q0), jnp.asarray(w0)
        )
    if throw and out.result != RESULTS.successful:
        raise SolverError(
            f"solve_nematic: {RESULTS[out.result]} (last correction {float(out.correction):.2e})"
        )
    return out


_CACHE: dict = {}


def _jit_core(tol, max_steps):
    key = ("core", tol, max_steps)
    if key not in _CACHE:
        _CACHE[key] = kernel_jit(
            lambda s, c, lc, q, w: nematic_collocation(s, c, lc, q, w, tol=tol, max_steps=max_steps)
        )
    return _CACHE[key]


def _jit_nodes(tol, max_steps):
    key = ("nodes", tol, max_steps)
    if key not in _CACHE:
        _CACHE[key] = kernel_jit(
            lambda s, x, p, lc, q, w: nematic_on_nodes(
                s, x, p, lc, q, w, tol=tol, max_steps=max_steps
            )
        )
    return _CACHE[key]
