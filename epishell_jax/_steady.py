"""`solve_steady`: steady shapes by multiple shooting with damped Newton and error control."""

from __future__ import annotations

import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _equations as eq
from . import _exported
from ._blocksolve import factor
from ._equations import L0, V0, Layout
from ._mesh import MultipleShooting
from ._newton import last_factor, newton_solve
from ._observables import neck_radius_of, self_intersects_of
from ._results import RESULTS, SolverError
from ._scene import ACTIVITY_FIELDS, Kind, Scene
from ._segment_rule import MAX_SEGMENTS, segments_for_shape
from ._shooting import ShootingProblem


@functools.lru_cache(maxsize=64)
def _kernel(
    kind: Kind,
    M: int,
    n: int,
    newton_tol: float,
    max_steps: int,
    batched: bool,
    estimate: bool = True,
    full: bool = False,
):
    # `full` (static: it adds three integrations, h/4 the longest): return the
    # Richardson extrapolation (unknowns, dense shape, area, volume) with its own
    # three-level error estimate; `extrap` (an argument, so that a kernel serves both)
    # switches it off at run time. Without `full` everything is the RK4 solution's with
    # its step-halving estimate. `estimate=False` (solves under tracing, which refine
    # nothing) leaves out the error estimate and the extrapolation: two integrations
    # less to compile and to run per derivative evaluation.
    # `op0`, `reuse0`: a factored Jacobian to start Newton's chord steps with (a warm
    # start's own last one, same mesh), and whether there is one. Batched kernels choose
    # chord steps or a linearisation for the whole batch (DampedNewton's `axis_name`).
    prob = ShootingProblem(Layout(kind), M, n)

    def single(z0, sv, mesh, op0, reuse0, extrap):
        args = (sv, mesh)
        res = lambda z, a: prob.residual(z, *a)

        def lin(z, a):
            F, bs, _ = prob.linearise_blocks(z, *a)
            return F, factor(bs)

        # op0 and the returned "jac" are the factors' leaves (no custom pytree crosses
        # the kernel's boundary: it can be exported, see _exported)
        op_def = jax.tree.structure(jax.eval_shape(lambda: lin(z0, args)[1]))
        sol = newton_solve(
            res,
            lin,
            z0,
            args,
            rtol=newton_tol,
            atol=newton_tol,
            max_steps=max_steps,
            chord=True,
            axis_name="lanes" if batched else None,
            op0=jax.tree.unflatten(op_def, op0),
            reuse0=reuse0,
        )
        z = sol.value
        op = last_factor(sol)
        # the extrapolation is refined once: after chord steps the last factors may be
        # a few per cent off the Jacobian at z (a warm start's)
        obs = observe(
            prob,
            z,
            sv,
            mesh,
            with_error=estimate,
            op=op,
            refine=1,
            extrap=extrap if estimate and full else None,
        )
        obs.pop("ends")
        if estimate and full:
            z = obs.pop("z")
        elif estimate:
            obs.pop("z")
        else:
            obs.update(error_estimate=jnp.array(jnp.nan), seg_error=jnp.full((M,), jnp.nan))
        obs.pop("dz", None)
        nres = RESULTS.promote(sol.result)
        nres = RESULTS.where(
            (nres == RESULTS.nonlinear_divergence) & (sol.stats["lam"] == 0),
            RESULTS.line_search_failed,
            nres,
        )
        result = RESULTS.where(
            nres == RESULTS.successful,
            RESULTS.where(obs.pop("valid"), RESULTS.successful, RESULTS.invalid_shape),
            nres,
        )
        lay = prob.layout
        zero = jnp.zeros_like(z[0])
        named = dict(
            L=z[lay.p("L")],
            fc=z[lay.p("fc")],
            P=z[lay.p("P")] if kind.fixed_volume else zero,
            L1=z[lay.p("L1")] if kind.split else zero,
            W0=z[lay.p("W0")] if kind.nematic else zero,
            WL=z[lay.p("WL")] if kind.nematic else zero,
            pole_distance=z[len(lay.params) + 5],
        )
        return dict(
            z=z,
            result=result._value,
            steps=sol.stats["num_steps"],
            jac=jax.tree.leaves(op),
            **named,
            **obs,
        )

    fn = (
        jax.vmap(single, in_axes=(0, 0, None, None, None, None), axis_name="lanes")
        if batched
        else single
    )
    return jax.jit(fn)


@functools.lru_cache(maxsize=64)
def _zero_factors(kind: Kind, M: int, n: int, n_sv: int):
    """Zeros in the structure of the factored Jacobian (the kernels' `op0` when there is
    no Jacobian to reuse)."""
    prob = ShootingProblem(Layout(kind), M, n)
    mesh = {
        "grids": jax.ShapeDtypeStruct((M, n + 1), jnp.float64),
        "half": jax.ShapeDtypeStruct((M,), jnp.int32),
    }
    z = jax.ShapeDtypeStruct((prob.size,), jnp.float64)
    sv = jax.ShapeDtypeStruct((n_sv,), jnp.float64)
    st = jax.eval_shape(lambda z, sv, m: factor(prob.linearise_blocks(z, sv, m)[1]), z, sv, mesh)
    return [np.zeros(a.shape, a.dtype) for a in jax.tree.leaves(st)]


def observe(
    prob: ShootingProblem,
    z,
    sv,
    mesh,
    with_error: bool = True,
    op=None,
    refine: int = 0,
    extrap=None,
) -> dict:
    """Everything a converged z gives (inside jit, vmappable): the error estimate, area,
    volume, the dense meridian, pole states, neck radius, self-intersection, max |C_k^k|
    and whether the shape is valid (x > 0 inside, all finite). `op`: Newton's last
    factored Jacobian, reused for the error estimates (else one is assembled at z);
    `refine`: chord iterations on the extrapolated system (see
    `ShootingProblem.error_estimate`).

    `extrap` (None: off; else a boolean, traced or not): return everything for the
    Richardson-extrapolated solution `z` = z + dz instead of the RK4 solution: the
    unknowns, the dense states, area and volume extrapolated (`ShootingProblem.richardson`
    at z + dz) and `error_estimate` the extrapolated solution's own, from a third level
    of steps. Only in the asymptotic range: where the RK4 estimate exceeds 1e-3 (the
    extrapolation can then be worse than the RK4 solution) everything stays RK4's.
    Without `extrap` the estimate is the RK4 solution's."""
    out = {}
    if with_error:
        if op is None:
            op = factor(prob.linearise_blocks(z, sv, mesh)[1])
        zs = jax.lax.stop_gradient(z)
        if extrap is None:
            s, ys, area, volume, E = prob.dense_pass(z, sv, mesh)
            dz, local = jax.lax.stop_gradient(
                prob.error_estimate(z, sv, mesh, op=op, E=E, refine=refine)
            )
        else:
            # chord iterations on the extrapolated system from the RK4 root: the first
            # correction is the RK4 solution's error estimate
            Fx, local = jax.lax.stop_gradient(prob.residual_x(zs, sv, mesh))
            dz = -op.solve(Fx)
        err = _rel_max(dz, zs)
        # a failed extrapolation (non-finite) is no correction, and no estimate
        ok = jnp.all(jnp.isfinite(dz))
        seg = jnp.max(jnp.abs(local), axis=-1)
        if extrap is not None:
            use = jnp.asarray(extrap) & ok & (err <= 1e-3)
            z = jnp.where(use, z + jnp.where(ok, dz, 0.0), z)
            # the extrapolated system is nonlinear in z through the flows: one chord
            # iteration from z + dz took a measured error from 1.4e-9 to 1.0e-10 (the
            # three-level estimate's value) on the tension scene at 8 steps
            for _ in range(refine):
                d = -op.solve(jax.lax.stop_gradient(prob.residual_x(z, sv, mesh)[0]))
                z = jnp.where(use & jnp.all(jnp.isfinite(d)), z + d, z)
            R = prob.richardson(z, sv, mesh)
            pick = lambda k: jnp.where(use, R[k], R[k + "_h"])
            s, ys, area, volume, E = R["s"], pick("y"), pick("area"), pick("volume"), R["E"]
            dzx = jax.lax.stop_gradient(op.solve(prob.propagate_local(z, E, sv, R["local"])))
            err = jnp.where(use, _rel_max(dzx, jax.lax.stop_gradient(z)), err)
            seg = jnp.where(use, jnp.max(jnp.abs(R["local"]), axis=-1), seg)
        out = dict(error_estimate=err, seg_error=seg, z=z, dz=jnp.where(ok, dz, 0.0))
    else:
        s, ys, area, volume, E = prob.dense_pass(z, sv, mesh)
    return dict(out, **shape_observables(prob, z, sv, s, ys), area=area, volume=volume, ends=E)


def _rel_max(dz, z):
    """max |dz| / (1 + |z|), inf where not finite."""
    err = jnp.max(jnp.abs(dz) / (1.0 + jnp.abs(z)))
    return jnp.where(jnp.isfinite(err), err, jnp.inf)


def shape_observables(prob: ShootingProblem, z, sv, s, ys) -> dict:
    """The pole states, neck radius, self-intersection, max |C_k^k| and validity of the
    dense meridian (s, ys) of the unknowns z."""
    lay = prob.layout
    y0, yL = prob.pole_values(z, sv)
    _, _, north, _ = prob.unpack(z)
    x = ys[..., lay.i("x")]
    valid = jnp.all(x > 0) & jnp.all(jnp.isfinite(ys))
    # meridian without the duplicated segment junctions
    flat_s = jnp.concatenate([s[0], s[1:, 1:].reshape(-1)])
    flat_y = jnp.concatenate([ys[0], ys[1:, 1:].reshape(-1, lay.n)])
    neck = neck_radius_of(flat_s, flat_y[:, lay.i("x")], flat_y[:, lay.i("psi")])
    inter = self_intersects_of(flat_y[:, lay.i("x")], flat_y[:, lay.i("z")], north[3])
    max_c = jnp.max(jnp.abs(flat_y[:, lay.i("C")]))
    return dict(
        s=s,
        y=ys,
        y0=y0,
        yL=yL,
        neck_radius=neck,
        self_intersects=inter,
        max_abs_C=max_c,
        valid=valid,
    )


def sphere_guess(prob: ShootingProblem, sv: np.ndarray, mesh) -> np.ndarray:
    """Unknowns of the unit sphere (the undeformed shell) on this mesh."""
    lay = prob.layout
    la = float(sv[eq.IDX["la"]])
    lc = float(sv[eq.IDX["lc"]])
    theta = {"L": L0, "fc": 0.0, "L1": la * L0, "P": 0.0}
    sphere_q = None
    if lay.kind.nematic:
        from ._nematic_sphere import sphere_nematic

        sphere_q = sphere_nematic(lc)
        if sphere_q is not None:
            theta["W0"], theta["WL"] = sphere_q[3], sphere_q[4]
        else:
            # q ~ 1 in the bulk, ~ s^2 at the poles (defect cores of size ~ lc)
            a = 1.0 / (2.0 * lc**2)
            theta["W0"] = theta["WL"] = 2 * a / 2.0
    t_nodes = mesh.nodes[1:-2]
    s = _t_to_s_np(t_nodes, lay.kind.split, L0, la * L0)
    Y = np.stack([_sphere_state(lay, si, lc, sphere_q) for si in s])
    return np.concatenate(
        [[theta[k] for k in lay.params], [0.0, 2.0], [0.0, 0.0, 2.0, 2.0], Y.reshape(-1)]
    )


def _t_to_s_np(t, split, L, L1):
    if not split:
        return L * t
    return np.where(t <= 1.0, L1 * t, L1 + (L - L1) * (t - 1.0))


def _nematic_guess(s, lc):
    """A smooth profile, 0 with zero slope at both poles, ~1 in the bulk."""
    a = 1.0 / (2.0 * lc**2)
    gs, gn = np.tanh(0.5 * a * s**2), np.tanh(0.5 * a * (L0 - s) ** 2)
    # d/ds tanh(a s^2 / 2) = a s sech^2 = a s (1 - tanh^2): no overflow for small lc
    q = gs * gn
    dq = a * s * (1 - gs**2) * gn - gs * a * (L0 - s) * (1 - gn**2)
    return q, dq


def _sphere_state(lay: Layout, s: float, lc: float, sphere_q=None) -> np.ndarray:
    vals = {
        "tss": 0.0,
        "tns": 0.0,
        "C": 2.0,
        "psi": s,
        "x": math.sin(s),
        "z": 1.0 - math.cos(s),
        "s0": s,
        "I": 0.0,
        "v": V0 * (2.0 + math.cos(s)) * math.sin(s / 2) ** 4,
    }
    if lay.kind.nematic:
        if sphere_q is not None:
            ss, qq, ww = sphere_q[:3]
            q, w = np.interp(s, ss, qq), np.interp(s, ss, ww)
        else:
            q, w = _nematic_guess(np.asarray(s), lc)
        vals["q"], vals["w"] = float(q), float(w)
    return np.array([vals[k] for k in lay.state])


# ---------------------------------------------------------------------------------------
# result


class SteadyState(eqx.Module):
    """A steady shape (a PyTree; batched when it comes from a stacked batch of scenes).

    Scalars are arrays of shape () or (batch,). `L1`, `W0`, `WL` are None when the scene
    has no split interval / no nematic field; `neck_radius` is NaN (None for a single
    state) when x has no interior local minimum.
    """

    result: RESULTS
    scene: Scene
    z: jax.Array
    L: jax.Array
    L1: jax.Array | None
    P: jax.Array
    fc: jax.Array
    W0: jax.Array | None
    WL: jax.Array | None
    volume: jax.Array
    area: jax.Array
    pole_distance: jax.Array
    neck_radius_array: jax.Array
    self_intersects: jax.Array
    error_estimate: jax.Array
    newton_steps: jax.Array
    jac: Any  # Newton's last factored Jacobian, as its leaves (a warm start on the same
    # mesh reuses it)
    t_grid: jax.Array  # (..., M, n+1) normalised coordinate of the dense points
    s_grid: jax.Array  # (..., M, n+1) arclength of the dense points
    y_grid: jax.Array  # (..., M, n+1, dim) states at the dense points
    y_south: jax.Array
    y_north: jax.Array
    kind: Kind = eqx.field(static=True)
    mesh: MultipleShooting = eqx.field(static=True)
    batched: bool = eqx.field(static=True, default=False)

    @property
    def success(self):
        return self.result == RESULTS.successful

    @property
    def layout(self) -> Layout:
        return Layout(self.kind)

    @property
    def message(self) -> str:
        if self.batched:
            raise TypeError("index a batched SteadyState first")
        return RESULTS[self.result] or "successful"

    @property
    def neck_radius(self):
        if self.batched:
            return self.neck_radius_array
        v = float(self.neck_radius_array)
        return None if math.isnan(v) else self.neck_radius_array

    def __len__(self) -> int:
        if not self.batched:
            raise TypeError("a single SteadyState has no length")
        return int(self.L.shape[0])

    def __getitem__(self, i: int) -> SteadyState:
        if not self.batched:
            raise TypeError("only a batched SteadyState can be indexed")
        arrays, static = eqx.partition(self, eqx.is_array)
        arrays = jax.tree.map(lambda a: a[i], arrays)
        out = eqx.combine(arrays, static)
        fields = {f: getattr(out, f) for f in SteadyState.__dataclass_fields__}
        fields.update(batched=False, scene=self.scene[i])
        return SteadyState(**fields)

    def summary(self) -> dict:
        """Observables as plain Python numbers (JSON-ready)."""
        if self.batched:
            raise TypeError("index a batched SteadyState first")
        f = lambda v: None if v is None else float(v)
        nr = self.neck_radius
        return {
            "result": self.message,
            "success": bool(self.success),
            "L": f(self.L),
            "L1": f(self.L1),
            "P": f(self.P),
            "fc": f(self.fc),
            "W0": f(self.W0),
            "WL": f(self.WL),
            "volume": f(self.volume),
            "area": f(self.area),
            "pole_distance": f(self.pole_distance),
            "neck_radius": f(nr),
            "self_intersects": bool(self.self_intersects),
            "error_estimate": f(self.error_estimate),
            "newton_steps": int(self.newton_steps),
            "segments": self.mesh.segments,
            "steps": self.mesh.steps,
        }

    def sample(self, n: int = 200) -> dict:
        """Profiles on n points uniform in s in [0, L] (numpy arrays):
        s, x, z, psi, C (= C_k^k), Css, Cpp, tss, tns, q, s0, u."""
        from ._sampling import sample_state

        if self.batched:
            raise TypeError("index a batched SteadyState first")
        return sample_state(self, n)


# ---------------------------------------------------------------------------------------
# solve


def _default_segments(kind: Kind, sv: np.ndarray) -> int:
    """Initial shooting segments: 16, or more where the nematic coherence length is short:
    the q equation's modes grow like exp(l / lc) along a segment of length l, and with
    16 segments at lc = 0.02 (l ~ 11 lc) Newton from the sphere guess failed (graded
    pole chunks, session 11) or needed 29 damped steps (before); 24 or 32 segments
    converged in 11 and 7 (measured). Keeps l <= ~5 lc."""
    if not kind.nematic:
        return 16
    lc = float(np.min(np.asarray(sv[..., eq.IDX["lc"]])))
    need = math.ceil(math.pi / (5.0 * lc)) + 2
    return max(16, need + need % 2)


# The estimated error of the extrapolated solution at 8 RK4 steps a segment (16 segments,
# lc = 0.1) on the benchmark scenes (bending 5.6e-9, nematic 7e-6 with the factor 2),
# and its order (the three-level estimate falls 30-40x per halving of the steps): the
# first mesh is the coarsest this model says meets rtol, so that a default solve compiles
# and runs one kernel. Sharper shapes (measured: a sigmoid bending scene at zeta_c = 8,
# 1.4e-4 at 8 steps) miss it and are refined, at the cost of a second kernel.
_EXTRAP_ERR8 = {False: 1e-8, True: 7e-6}  # keyed by kind.nematic
_EXTRAP_ORDER = 5.0


def _default_steps(
    kind: Kind, sv: np.ndarray, segments: int, rtol: float | None = None, extrapolate: bool = True
) -> int:
    """Initial RK4 steps per segment, a power of two.

    Where the nematic coherence length is short, a step of the undeformed sphere's
    arclength (pi / (segments steps)) above ~0.4 lc makes Newton's first iterations from
    the sphere guess diverge (lc = 0.02: 16 steps fail, 32 converge; measured): at least
    that many.

    With `rtol` (solve_steady's first mesh): the coarsest mesh where the error model says
    the returned solution meets rtol. Extrapolated (the default): 8 steps and the model
    `_EXTRAP_ERR8` (8 / steps)^5. RK4 (`extrapolate=False`): at least 16 steps, and for
    the nematic kinds the RK4 error ~2e-5 at 16 steps falling like steps^-4."""
    lo = 8 if extrapolate else 16
    need = float(lo)
    if kind.nematic:
        lc = float(np.min(np.asarray(sv[..., eq.IDX["lc"]])))
        need = max(need, math.pi / (segments * 0.4 * lc))
    if rtol is not None:
        if extrapolate:
            need = max(need, 8.0 * (_EXTRAP_ERR8[kind.nematic] / rtol) ** (1 / _EXTRAP_ORDER))
        elif kind.nematic:
            need = max(need, 16.0 * (2e-5 / rtol) ** 0.25)
    return max(lo, min(256, 2 ** math.ceil(math.log2(need - 1e-9))))


def _default_density(kind: Kind, sv: np.ndarray):
    """Initial node density: concentrate nodes at a sigmoid's transition."""
    if kind.profile != "sigmoid":
        return None
    la = float(np.asarray(sv[..., eq.IDX["la"]]).mean())
    w = float(np.asarray(sv[..., eq.IDX["width"]]).mean())
    return _sigmoid_density(la, w)


@functools.lru_cache(maxsize=256)
def _sigmoid_density(la: float, w: float):
    # one function object per (la, width): the mesh cache keys on it
    return lambda t: 1.0 + 6.0 / np.cosh((t - la) / (4.0 * w)) ** 2


def _guess_vector(prob, mesh, mcfg, sv, guess, batch):
    """Initial unknowns (batch, N) or (N,) from a previous solution or the sphere."""
    if guess is None:
        if batch is None:
            return sphere_guess(prob, np.asarray(sv), mesh)
        # the sphere depends on la and lc only: lanes that share them share it (a batch
        # over an activity: 64 Python sphere guesses were ~2.5 % of a 64-lane solve)
        sv = np.asarray(sv)
        keys = [(float(sv[b, eq.IDX["la"]]), float(sv[b, eq.IDX["lc"]])) for b in range(batch)]
        made = {}
        for b, k in enumerate(keys):
            if k not in made:
                made[k] = sphere_guess(prob, sv[b], mesh)
        return np.stack([made[k] for k in keys])
    if not isinstance(guess, SteadyState):
        raise ValueError("guess must be a SteadyState (a previous solution) or None")
    if guess.kind != prob.layout.kind:
        raise ValueError(f"guess is of another kind of scene ({guess.kind}) than the scene")
    if guess.batched and batch is None:
        raise ValueError("guess is batched but the scene is not")
    if batch is not None and not guess.batched:
        return np.stack([_guess_vector(prob, mesh, mcfg, sv[b], guess, None) for b in range(batch)])
    if guess.mesh == mcfg:
        # numpy, like a sphere guess: a kernel's (committed) output array as input would
        # make jit lower and compile the kernel a second time
        return np.asarray(guess.z)
    if guess.batched:
        return np.stack(
            [_guess_vector(prob, mesh, mcfg, sv[b], guess[b], None) for b in range(batch)]
        )
    return _remesh_guess(prob, mesh, guess)


def _remesh_guess(prob, mesh, g: SteadyState) -> np.ndarray:
    """Interpolate a solution on another mesh onto this mesh's nodes (in t)."""
    lay = prob.layout
    t = np.asarray(g.t_grid)
    y = np.asarray(g.y_grid)
    M = t.shape[0]
    halves = [range(M)] if not lay.kind.split else [range(M // 2), range(M // 2, M)]
    tn = mesh.nodes[1:-2]
    Y = np.empty((len(tn), lay.n))
    for h, segs in enumerate(halves):
        tt = np.concatenate([t[k] for k in segs])
        yy = np.concatenate([y[k] for k in segs])
        order = np.argsort(tt, kind="stable")
        tt, yy = tt[order], yy[order]
        sel = (
            (tn < 1.0)
            if (lay.kind.split and h == 0)
            else (tn >= 1.0)
            if lay.kind.split
            else np.ones(len(tn), bool)
        )
        for c in range(lay.n):
            Y[sel, c] = np.interp(tn[sel], tt, yy[:, c])
    # the global parameters and pole unknowns lead z on every mesh
    head = np.asarray(g.z)[: prob.p + prob.n_pole]
    return np.concatenate([head, Y.reshape(-1)])


def _check_tolerance(name, v):
    if not isinstance(v, int | float | np.floating) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {v!r}")


def solve_steady(
    scene: Scene,
    *,
    rtol: float = 1e-6,
    guess: SteadyState | None = None,
    segments: int | None = None,
    steps: int | None = None,
    eps: float = 1e-5,
    max_newton_steps: int = 60,
    max_steps_per_segment: int = 256,
    extrapolate: bool | str = True,
    throw: bool = True,
) -> SteadyState:
    """Steady shape of `scene` by multiple shooting and damped Newton.

    **Arguments:**

    - `scene`: a `Scene`, or a stacked batch (`stack_scenes`), solved as one vmapped
      computation where failed lanes are marked by their result code (never raised).
    - `rtol`: target for the error of what is returned, max over unknowns of
      |error| / (1 + |value|). `error_estimate` estimates it (an upper bound within a
      few times the true error: `tests/test_error_control.py`) and the mesh (RK4 steps
      per segment, powers of two) is refined outside jit until it meets rtol, starting
      from the coarsest mesh expected to meet it.
    - `guess`: a previous `SteadyState` (continuation / warm start); default the sphere.
      On the same mesh its own last factored Jacobian is reused: Newton starts with
      chord steps (a residual and a solve each, no linearisation) and linearises again
      only when they contract by less than 1/4.
    - `segments`, `steps`: expert overrides of the initial mesh. Default segments: from
      the guess's shape (segment length l against the smaller radius of curvature R,
      l / R <= 3, `_segment_rule`; at least the guess's own), twice as many when a single
      warm start fails; without a guess 16, more for a nematic coherence length lc below
      ~0.05. Default steps: the guess's, else what the error model gives for rtol (8 at
      rtol = 1e-6, 16 for the nematic kinds). For the nematic kinds each pole region
      (one of the `segments`) is graded finer and cut into c more shooting segments of
      `steps` steps (c ~ 6; `MultipleShooting.total`).
    - `eps`: pole cut-off as a fraction of the interval length.
    - `extrapolate`: `True` (the default): everything returned is the Richardson
      extrapolation of the RK4 solution from steps h and h/2 (order >= 5 where RK4 is
      4): the unknowns (L, L1, P, fc, W0, WL, node states, pole_distance), refined by one
      chord iteration on the nonlinear extrapolated system, the dense shape (`sample`),
      `area` and `volume`; `error_estimate` is the extrapolation's own, from a third
      level of steps (h/4). Only in the asymptotic range (RK4 estimate <= 1e-3): on a
      coarser mesh the RK4 solution and its estimate are returned (and refined).
      `False`: the RK4 solution and its step-halving estimate (three integrations
      fewer a solve, ~4x more steps for the same error). `"full"` is the same as True.
    - `throw`: raise `SolverError` on failure (single, untraced solves only).

    Under tracing (e.g. `jax.grad`) no refinement happens: pass `guess=` a solution
    from a concrete solve so that its (adequate) mesh is reused; `error_estimate` is then
    NaN (not computed: check the guess's), and the values are the RK4 solution's (no
    extrapolation: they differ from a concrete solve's by about its error estimate).

    **Returns:** a `SteadyState`.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be an epishell_jax.Scene, got {type(scene).__name__}")
    _check_tolerance("rtol", rtol)
    _check_tolerance("eps", eps)
    if not isinstance(max_newton_steps, int) or max_newton_steps < 1:
        raise ValueError(f"max_newton_steps must be a positive integer, got {max_newton_steps}")
    if not (isinstance(extrapolate, bool | np.bool_) or extrapolate == "full"):
        raise ValueError(f'extrapolate must be True, False or "full", got {extrapolate!r}')
    kind = scene.kind
    batch = scene.batch_size
    traced = scene.is_traced()
    sv = scene.values()
    sv_np = None if traced else np.asarray(sv)
    # a warm start takes its segments from the guess's shape (segment length against
    # the radius of curvature, `_segment_rule`), and a single one that fails retries
    # with twice as many; `segments=` given, or under tracing, the count stays
    auto_segments = segments is None and guess is not None and not traced
    if segments is None:
        segments = (
            segments_for_shape(guess, at_least=guess.mesh.segments)
            if auto_segments
            else guess.mesh.segments
            if guess is not None
            else _default_segments(kind, sv_np)
            if sv_np is not None
            else 16
        )
    if steps is None:
        steps = (
            guess.mesh.steps
            if guess is not None
            else min(
                _default_steps(kind, sv_np, segments, rtol, bool(extrapolate)),
                max_steps_per_segment,
            )
            if sv_np is not None
            else 16
        )
    mcfg = MultipleShooting(segments=segments, steps=steps, eps=eps)
    newton_tol = float(np.clip(1e-3 * rtol, 1e-12, 1e-9))
    if traced and guess is None:
        raise ValueError("solve_steady under tracing needs guess= (a concrete solution)")
    # under tracing the node density is the guess's (its mesh is reused, so z matches)
    density = _default_density(
        kind, sv_np if not traced else np.asarray(jax.lax.stop_gradient(guess.scene.values()))
    )
    cur_guess = guess
    if guess is None and kind.nematic and not traced and _has_activity(scene):
        # Newton from a crude q falls onto q = 0 or q = -1 or diverges: solve the nematic
        # field on the undeformed sphere first (same kind, same compiled kernel).
        quiet = {
            f: np.zeros_like(np.asarray(getattr(scene, f), dtype=float)) for f in ACTIVITY_FIELDS
        }
        pre = solve_steady(
            scene.replace(**quiet, nematic=True),
            rtol=rtol,
            segments=segments,
            steps=steps,
            eps=eps,
            max_newton_steps=max_newton_steps,
            max_steps_per_segment=max_steps_per_segment,
            extrapolate=extrapolate,
            throw=False,
        )
        if bool(np.all(np.asarray(pre.success))):
            cur_guess = pre
            mcfg = pre.mesh
    while True:
        out, mcfg, mesh, ok, err = _solve_refining(
            scene,
            kind,
            batch,
            traced,
            sv,
            sv_np,
            mcfg,
            density,
            cur_guess,
            newton_tol,
            max_newton_steps,
            max_steps_per_segment,
            rtol,
            extrapolate,
        )
        if not auto_segments or batch is not None or bool(ok) or 2 * mcfg.segments > MAX_SEGMENTS:
            break
        # a warm start that failed: twice the segments, from the guess again
        cur_guess = guess
        mcfg = MultipleShooting(segments=2 * mcfg.segments, steps=guess.mesh.steps, eps=eps)
    state = _assemble(out, scene, kind, mcfg, mesh, batch)
    if not traced:
        # `ok` and `err` (numpy) are the last kernel call's
        bad_tol = ok & (err > rtol)
        if np.any(bad_tol):
            # per lane (RESULTS.where takes a scalar predicate only)
            res = _result_item(
                jnp.where(
                    jnp.asarray(bad_tol), RESULTS.tolerance_not_met._value, state.result._value
                )
            )
            state = eqx.tree_at(lambda s: s.result, state, res)
        if throw and batch is None and not bool(np.all(ok & ~bad_tol)):
            raise SolverError(f"solve_steady failed: {state.message}")
    return state


def _solve_refining(
    scene,
    kind,
    batch,
    traced,
    sv,
    sv_np,
    mcfg,
    density,
    guess,
    newton_tol,
    max_newton_steps,
    max_steps_per_segment,
    rtol,
    extrapolate,
):
    """Kernel calls on `mcfg`'s segments, the RK4 steps multiplied (by a power of two the
    estimate's order asks for) until every converged lane meets rtol. Returns the last
    call's (out, mcfg, mesh, ok, err); ok and err are None under tracing."""
    ok = err = None
    while True:
        prob = ShootingProblem(Layout(kind), mcfg.total(kind.nematic, kind.split), mcfg.steps)
        mesh = mcfg.build(kind.split, density, fine_poles=kind.nematic)
        if traced and guess is None:
            raise ValueError("solve_steady under tracing needs guess= (a concrete solution)")
        z0 = _guess_vector(
            prob,
            mesh,
            mcfg,
            sv_np if sv_np is not None else np.asarray(jax.lax.stop_gradient(guess.scene.values())),
            guess,
            batch,
        )
        out = _run_kernel(
            kind,
            mcfg,
            newton_tol,
            max_newton_steps,
            batch,
            not traced,
            jnp.asarray(z0) if traced else np.asarray(z0),
            sv,
            mesh_arrays(mesh),
            guess,
            extrapolate,
        )
        if traced:
            return out, mcfg, mesh, ok, err
        err = np.asarray(out["error_estimate"])
        ok = np.asarray(out["result"]) == RESULTS.successful._value
        need = ok & (err > rtol)
        if not np.any(need) or mcfg.steps >= max_steps_per_segment:
            return out, mcfg, mesh, ok, err
        # the estimate's order: ~5 extrapolated, 4 for RK4
        order = _EXTRAP_ORDER if extrapolate else 4.0
        shortfall = float(np.max((err[need] / rtol) ** (1.0 / order))) * 1.3
        grow = 2 ** max(1, math.ceil(math.log2(shortfall)))
        new_steps = min(max_steps_per_segment, mcfg.steps * grow)
        guess = _assemble(out, scene, kind, mcfg, mesh, batch)
        mcfg = MultipleShooting(segments=mcfg.segments, steps=new_steps, eps=mcfg.eps)


def _run_kernel(
    kind, mcfg, newton_tol, max_steps, batch, estimate, z0, sv, mesh, guess, extrapolate=True
):
    """One call of the solve kernel, through its stored export when concrete.

    Newton's first factors are the guess's own last Jacobian when it is a single
    solution on the same mesh (its chord steps then need no linearisation), else zeros
    (unused)."""
    M, n = mcfg.total(kind.nematic, kind.split), mcfg.steps
    # True and "full" are the same: the extrapolation with its own estimate
    full = bool(extrapolate)
    kern = _kernel(kind, M, n, newton_tol, max_steps, batch is not None, estimate, full)
    traced = any(isinstance(a, jax.core.Tracer) for a in (z0, sv))
    extrap = np.asarray(bool(extrapolate))
    if batch is not None and not traced:
        place, padded = lane_sharding(batch)
        if place is not None:
            # several devices (e.g. XLA_FLAGS=--xla_force_host_platform_device_count=2 on
            # a 2-core CPU): the lanes are sharded over them, padded with copies of lane 0
            # to a multiple of their number; jit, not the stored export (which is for one
            # device)
            z0, sv = place(z0), place(sv)
            out = kern(
                z0, sv, mesh, _zero_factors(kind, M, n, sv.shape[-1]), np.asarray(False), extrap
            )
            return jax.tree.map(lambda a: a[:batch], out)
    entry = None
    if not traced:
        tag = (
            f"steady|{kind}|{M}|{n}|{newton_tol!r}|{max_steps}|{batch is not None}|"
            f"{estimate}|{full}"
        )
        entry = _exported.load(
            tag,
            (z0, sv, mesh),
            lambda: (
                kern,
                (
                    z0,
                    sv,
                    mesh,
                    _zero_factors(kind, M, n, sv.shape[-1]),
                    np.asarray(False),
                    np.asarray(True),
                ),
            ),
        )
    if batch is None and guess is not None and not guess.batched and guess.mesh == mcfg:
        # numpy (uncommitted) like the zeros: see _guess_vector
        op0, reuse0 = [np.asarray(a) for a in guess.jac], np.asarray(True)
    else:
        op0 = entry.zeros(3) if entry is not None else _zero_factors(kind, M, n, sv.shape[-1])
        reuse0 = np.asarray(False)
    return (entry.call if entry is not None else kern)(z0, sv, mesh, op0, reuse0, extrap)


def lane_sharding(n_lanes: int):
    """(place, padded): `place` puts a lane-stacked array on all devices, sharded along
    its first axis, after padding it with copies of its lane 0 to `padded` lanes (n_lanes
    rounded up to a multiple of the device count); (None, n_lanes) with a single device."""
    devices = jax.devices()
    if len(devices) < 2:
        return None, n_lanes
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    sharding = NamedSharding(Mesh(np.array(devices), ("lanes",)), PartitionSpec("lanes"))
    padded = int(math.ceil(n_lanes / len(devices)) * len(devices))

    def place(a):
        a = np.asarray(a)
        a = np.concatenate([a, np.repeat(a[:1], padded - a.shape[0], 0)])
        return jax.device_put(a, sharding)

    return place, padded


def _result_item(value):
    """A RESULTS item from the kernels' integer code."""
    return jax.tree.unflatten(_RESULT_DEF, [value])


_RESULT_DEF = jax.tree.structure(RESULTS.successful)


def _assemble(out, scene, kind, mcfg, mesh, batch) -> SteadyState:
    # the named unknowns come out of the kernel: slicing z here cost ~2 ms of dispatch
    t_grid = _t_grid(mesh)
    if batch is not None:
        t_grid = jnp.broadcast_to(t_grid, (batch, *t_grid.shape))
    return _new_state(
        result=_result_item(out["result"]),
        scene=scene,
        z=out["z"],
        L=out["L"],
        L1=out["L1"] if kind.split else None,
        P=out["P"],
        fc=out["fc"],
        W0=out["W0"] if kind.nematic else None,
        WL=out["WL"] if kind.nematic else None,
        volume=out["volume"],
        area=out["area"],
        pole_distance=out["pole_distance"],
        neck_radius_array=out["neck_radius"],
        self_intersects=out["self_intersects"],
        error_estimate=out["error_estimate"],
        newton_steps=out["steps"],
        jac=out["jac"],
        t_grid=t_grid,
        s_grid=out["s"],
        y_grid=out["y"],
        y_south=out["y0"],
        y_north=out["yL"],
        kind=kind,
        mesh=mcfg,
        batched=batch is not None,
    )


@functools.cache
def _state_fields() -> frozenset:
    import dataclasses

    return frozenset(f.name for f in dataclasses.fields(SteadyState))


def _new_state(**fields) -> SteadyState:
    """A `SteadyState` built as its PyTree unflattening builds one (object.__new__ and
    the fields set directly): its constructor's field processing was ~0.4 ms of a warm
    solve. It has no __post_init__ or checks to skip; every field must be given."""
    if set(fields) != _state_fields():
        raise TypeError(f"SteadyState fields: {sorted(set(fields) ^ _state_fields())}")
    state = object.__new__(SteadyState)
    for k, v in fields.items():
        object.__setattr__(state, k, v)
    return state


def _has_activity(scene: Scene) -> bool:
    return any(np.any(np.asarray(getattr(scene, f), dtype=float) != 0) for f in ACTIVITY_FIELDS)


def solve_from_unknowns(
    scene: Scene,
    z: np.ndarray,
    mcfg: MultipleShooting,
    rtol: float,
    nodes=None,
    extrapolate: bool | str = "full",
) -> SteadyState:
    """One Newton solve on a given mesh (optionally with given node positions) from given
    unknowns (e.g. a stored branch row); no refinement. The result code says whether it
    converged and met `rtol`."""
    kind = scene.kind
    newton_tol = float(np.clip(1e-3 * rtol, 1e-12, 1e-9))
    sv = scene.values()
    mesh = mcfg.build(
        kind.split, _default_density(kind, np.asarray(sv)), fine_poles=kind.nematic, nodes=nodes
    )
    out = _run_kernel(
        kind,
        mcfg,
        newton_tol,
        60,
        None,
        True,
        jnp.asarray(z),
        sv,
        mesh_arrays(mesh),
        None,
        extrapolate,
    )
    state = _assemble(out, scene, kind, mcfg, mesh, None)
    if bool(state.success) and float(state.error_estimate) > rtol:
        state = eqx.tree_at(
            lambda s: s.result, state, RESULTS.where(True, RESULTS.tolerance_not_met, state.result)
        )
    return state


def _per_mesh(mesh, name: str, make):
    """`make()`, kept on a cached (read-only) mesh under `name` (computed once per mesh)."""
    got = mesh.__dict__.get(name)
    if got is None:
        got = make()
        if not mesh.grids.flags.writeable:  # a cached mesh (see _mesh._built)
            object.__setattr__(mesh, name, got)
    return got


def mesh_arrays(mesh) -> dict:
    """The traced part of a built mesh, as the kernels take it (on the device once per
    cached mesh)."""
    return _per_mesh(
        mesh, "_device", lambda: {"grids": jnp.asarray(mesh.grids), "half": jnp.asarray(mesh.half)}
    )


def _t_grid(mesh):
    """The normalised coordinate of the dense points, every segment in increasing s."""

    def make():
        t = np.array(mesh.grids)
        t[-1] = t[-1, ::-1]
        return jnp.asarray(t)

    return _per_mesh(mesh, "_t_grid", make)
