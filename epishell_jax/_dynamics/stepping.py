"""Time update of the surface (App. "Time update of the surface"): explicit Euler on
material nodes, arclength reparametrisation, step doubling on dt, stop events.

The nodes are material points (Lagrangian): after a step they keep their identity, their
arclength becomes s' = s + dt r_s(s), and all fields are splines on the new s'. The
step-doubling error of the paper (x, z, d_s C_k^k compared between one full step and two
half steps on a grid of X(t) projected onto both results) is evaluated at the nodes,
which are exactly such a projected grid.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import interpax
import jax
import jax.numpy as jnp

from .._collocation.gauss import GAUSS_B, GAUSS_C
from .._collocation.nematic import NematicField, nematic_on_nodes
from .._collocation.surface import SF, Surface, at_nodes
from .._collocation.velocity import VF, Velocity, activity_at, solve_velocity
from .._model.equations import IDX, KAPPA
from .._model.observables import neck_radius_of, self_intersects_of
from .._model.scene import Kind
from .._results import RESULTS, TRAJECTORY_STOPS
from .nodes import equidistributed, mesh_imbalance, mesh_weights, redistribute

#: stop codes of a lane inside the kernels (index into STOP_CODES; `_results.STOP_REASONS`
#: says what each means)
STOP_CODES = ("running", *TRAJECTORY_STOPS)
STOP = {k: i for i, k in enumerate(STOP_CODES)}


def ramp(t, mu_t, sigma_t):
    """1 - f(t, mu_t, sigma_t) of eq:profile_smooth_zetac: the activity switches on."""
    return 0.5 * (1.0 + jnp.tanh(0.5 * (t - mu_t) / sigma_t))


def _node_geometry(surf: Surface):
    y = surf.y
    g = {k: y[:, i] for k, i in SF.items()}
    n = y.shape[0]
    pole = jnp.zeros(n, bool).at[0].set(True).at[-1].set(True)
    xs = jnp.where(pole, 1.0, g["x"])
    g["x_safe"] = xs
    g["pole"] = pole
    g["cot"] = jnp.where(pole, 0.0, jnp.cos(g["psi"]) / xs)
    return g


def node_activity(kind: Kind, sv, surf: Surface, amp):
    g = _node_geometry(surf)
    s0 = g["s0"]
    gg = {"s0": jnp.where(g["pole"], 1.0, s0), "x": g["x_safe"], "u": g["u"]}
    a = activity_at(kind, sv, gg, amp)
    full = activity_at(kind, sv, {"s0": s0, "x": g["x_safe"], "u": g["u"]}, amp)
    # the values at the poles from s0 itself; the derivatives vanish there (symmetry)
    out = {k: full[k] for k in ("zeta", "zeta_c", "zeta_n", "zeta_cn")}
    out.update({k: jnp.where(g["pole"], 0.0, v) for k, v in a.items() if k.startswith("d")})
    return out


def euler_update(surf: Surface, vel: Velocity, kind: Kind, sv, amp, dt, nem=None) -> Surface:
    """One explicit Euler step of the surface fields at the material nodes, then the
    arclength reparametrisation s' = s + dt r_s and d_s' C = (ds/ds') d_s C.

    `nem`: the `NematicField` on `surf` (nematic scenes): eq:bending_constitutive gives
    eta_cb D C_k^k / Dt = mbar_s^s - 2 kappa C_k^k - zeta_c + zeta_cn q, and its s-derivative
    (with d_s mbar_s^s = t_n^s + 2 zeta_cn q cos psi / x, eq:dyneq_mss) the update of
    d_s C_k^k (both only matter for curvature="carried")."""
    g = _node_geometry(surf)
    a = node_activity(kind, sv, surf, amp)
    v = {k: vel.y[:, i] for k, i in VF.items()}
    ecb = sv[IDX["eta_cb"]]
    x, psi, C, dC, Cp, u = g["x"], g["psi"], g["C"], g["dC"], g["Cp"], g["u"]
    sinp, cosp = jnp.sin(psi), jnp.cos(psi)
    Css = C - Cp
    cot, pole = g["cot"], g["pole"]
    vs, dvs, tns, mss, vn, dvn = (v[k] for k in ("vs", "dvs", "tns", "mss", "vn", "dvn"))
    # cot v^s -> d_s v^s at the poles (v^s = 0 there)
    cot_vs = jnp.where(pole, dvs, cot * vs)
    if nem is not None:
        q, w = nem.q, nem.w
        m_n = a["zeta_cn"] * q
        dm_n = 2 * a["zeta_cn"] * q * cot + a["dzeta_cn"] * q + a["zeta_cn"] * w
    else:
        m_n = dm_n = 0.0
    new = {
        "x": x + dt * (vn * sinp + vs * cosp),
        "z": g["z"] + dt * (vs * sinp - vn * cosp),
        "psi": psi + dt * (-dvn + vs * Css),
        "C": C + dt * (mss - 2 * KAPPA * C - a["zeta_c"] + m_n) / ecb,
        "dC": dC + dt * (tns - 2 * KAPPA * dC - a["dzeta_c"] + dm_n) / ecb,
        "Cp": Cp + dt * (-dvn * cot - vn * Cp**2 + vs * cot * (Css - Cp)),
        "u": u + dt * (1.0 + u) * (dvs + cot_vs + C * vn),
        "s0": g["s0"],
    }
    stretch = 1.0 + dt * (vn * Css + dvs)
    new["dC"] = new["dC"] / stretch
    # exact pole values: on the axis, normal along -+e_z, isotropic curvature
    new["x"] = jnp.where(pole, 0.0, new["x"])
    new["psi"] = new["psi"].at[0].set(0.0).at[-1].set(jnp.pi)
    new["Cp"] = jnp.where(pole, 0.5 * new["C"], new["Cp"])
    y = jnp.stack([new[k] for k in SF], axis=-1)
    s = surf.s + dt * vel.rs
    return Surface(s=s, y=y)


def curvature_from_shape(surf: Surface) -> Surface:
    """Reset C_k^k, d_s C_k^k and C_phi^phi from the meridian angle: C_s^s = d_s psi,
    C_phi^phi = sin psi / x (C_s^s at the poles), d_s C from the spline of C.

    The paper carries C_k^k and its derivative by their own updates. Those drift away
    from d_s psi + sin psi / x at O(dt h^p) per step and nothing pulls them back: a run
    then creeps on with max |v_n| ~ 1e-3 instead of relaxing (measured, zeta_c = 10,
    la = 0.3, 65 nodes). Re-deriving them from psi after each step keeps the velocity
    problem on a consistent geometry, whose fixed points are exactly the steady shapes.
    """
    s, y = surf.s, surf.y
    with jax.numpy_dtype_promotion("standard"):
        sp_psi = interpax.CubicSpline(s, y[:, SF["psi"]], check=False)
        Css = at_nodes(sp_psi, nu=1)
    n = y.shape[0]
    pole = jnp.zeros(n, bool).at[0].set(True).at[-1].set(True)
    x = jnp.where(pole, 1.0, y[:, SF["x"]])
    Cp = jnp.where(pole, Css, jnp.sin(y[:, SF["psi"]]) / x)
    C = Css + Cp
    with jax.numpy_dtype_promotion("standard"):
        dC = at_nodes(interpax.CubicSpline(s, C, check=False), nu=1)
    dC = jnp.where(pole, 0.0, dC)
    y = y.at[:, SF["C"]].set(C).at[:, SF["Cp"]].set(Cp).at[:, SF["dC"]].set(dC)
    return Surface(s=s, y=y)


def volume_area(surf: Surface):
    """Enclosed volume pi int x^2 sin psi ds and area 2 pi int x ds (Gauss quadrature of
    the splines, 3 points per interval)."""
    s = surf.s
    h = jnp.diff(s)
    vals = surf.spline().on_intervals(GAUSS_C)
    x, psi = vals[..., SF["x"]], vals[..., SF["psi"]]
    wq = h[:, None] * jnp.asarray(GAUSS_B)[None]
    return jnp.pi * jnp.sum(wq * x**2 * jnp.sin(psi)), 2 * jnp.pi * jnp.sum(wq * x)


def project_volume(surf: Surface, V0) -> Surface:
    """Restore V = V0 by a uniform normal displacement delta = (V0 - V) / A.

    The Lagrangian Euler update conserves the volume only to O(dt^2) per step (dV/dt = 0
    holds for the velocity, not for the secant step); delta is of that order. Fields are
    moved consistently to first order in delta (eq:var_Cij with a uniform v_n)."""
    V, A = volume_area(surf)
    d = (V0 - V) / A
    g = _node_geometry(surf)
    psi, C, Cp, u = g["psi"], g["C"], g["Cp"], g["u"]
    Css = C - Cp
    new = {
        "x": jnp.where(g["pole"], 0.0, g["x"] + d * jnp.sin(psi)),
        "z": g["z"] - d * jnp.cos(psi),
        "psi": psi,
        "C": C - d * (Css**2 + Cp**2),
        "dC": g["dC"],
        "Cp": jnp.where(g["pole"], 0.5 * (C - d * (Css**2 + Cp**2)), Cp - d * Cp**2),
        "u": u + d * (1.0 + u) * C,
        "s0": g["s0"],
    }
    # arclength: d_s s' = 1 + delta C_s^s (trapezoid between nodes)
    f = 1.0 + d * Css
    s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (f[1:] + f[:-1]) * jnp.diff(surf.s))])
    return Surface(s=s, y=jnp.stack([new[k] for k in SF], axis=-1))


def step_error(a: Surface, b: Surface):
    """The relative step-doubling error eps_t of App. "Time update of the surface":
    max over interior nodes of |x1 - x2| / |x1|, |z1 - z2| / |z1| and the same for
    d_s C_k^k, leaving out values below 1e-3."""
    ya, yb = a.y[1:-1], b.y[1:-1]

    def rel(i):
        ref = ya[:, i]
        ok = jnp.abs(ref) > 1e-3
        return jnp.max(
            jnp.where(ok, jnp.abs(ref - yb[:, i]) / jnp.where(ok, jnp.abs(ref), 1.0), 0.0)
        )

    e = jnp.maximum(jnp.maximum(rel(SF["x"]), rel(SF["z"])), rel(SF["dC"]))
    return jnp.where(jnp.isfinite(e), e, jnp.inf)


class StepOptions(eqx.Module):
    """Run options of the time stepping (static under jit)."""

    tol_t: float = eqx.field(static=True, default=1e-3)
    mu_t: float = eqx.field(static=True, default=0.01)
    sigma_t: float = eqx.field(static=True, default=0.002)
    relax_tol: float = eqx.field(static=True, default=1e-4)
    neck_threshold: float = eqx.field(static=True, default=1e-2)
    stops: tuple = eqx.field(static=True, default=("relaxed", "neck", "self_contact"))
    dt_min: float = eqx.field(static=True, default=1e-12)
    dt_max: float = eqx.field(static=True, default=0.05)
    max_steps: int = eqx.field(static=True, default=200000)
    project_volume: bool = eqx.field(static=True, default=True)
    curvature: str = eqx.field(static=True, default="geometric")
    extrapolate: bool = eqx.field(static=True, default=True)
    #: redistribute the nodes when `mesh_imbalance` exceeds this (0: material nodes only)
    remesh: float = eqx.field(static=True, default=0.0)


class StepState(eqx.Module):
    surf: Surface
    t: jax.Array
    dt: jax.Array
    steps: jax.Array
    rejected: jax.Array
    stop: jax.Array
    max_vn: jax.Array
    V0: jax.Array
    #: the velocity on `surf` at `t`, valid while `vel_ok` (a state `advance` returns
    #: always has it; after a rejected step the state is unchanged, and so is its velocity)
    vel: Velocity
    vel_ok: jax.Array
    nem: jax.Array | None = None  # (N+1, 2) nodal (q, w): the next nematic solve's start
    #: q on `surf` (nematic scenes), valid while `vel_ok`
    nem_field: NematicField | None = None
    remeshes: jax.Array | None = None  # number of node redistributions so far


def _where(c, a, b):
    return jax.tree.map(lambda x, y: jnp.where(c, x, y), a, b)


def advance(
    state: StepState,
    t_target,
    kind: Kind,
    sv,
    opts: StepOptions,
    tol_t=None,
    *,
    batched: bool = False,
) -> StepState:
    """Step until t reaches `t_target` or a stop event (then freeze the lane), and return
    the state with its velocity (and q) solved (`vel_ok`).

    Each iteration of the loop makes exactly one velocity solve (and, for nematic
    scenes, one nematic solve): on the state itself when its velocity is not known yet
    (the first solve of a step, or the velocity of the state a step produced), else on
    the half step, which completes the step (full step against two half steps). The
    solves are thus written once in the kernel (each costs seconds of compilation), the
    velocity of a rejected step's unchanged state is never solved again, and the final
    state's velocity is what `evolve` records. Under vmap every lane makes its own next
    solve in every iteration, whichever of the two it is.

    `batched`: `state` and `sv` are stacked lanes (a leading axis). Each iteration then
    makes the solves of one kind for the lanes that need that kind (the kind most lanes
    need), so the choice between completing a step and keeping a velocity stays a real
    branch instead of both being computed for every lane (what `vmap` of the single-lane
    loop does).

    `tol_t` (a traced scalar, so that one compiled kernel serves every tolerance)
    overrides `opts.tol_t`."""
    tol = opts.tol_t if tol_t is None else tol_t

    def post(surf, V0):
        if kind.fixed_volume and opts.project_volume:
            surf = project_volume(surf, V0)
        if opts.curvature == "geometric":
            surf = curvature_from_shape(surf)
        return surf

    def lane_cond(st):
        return ((st.stop == STOP["running"]) & (st.t < t_target)) | ~st.vel_ok

    # Explicit Euler is stable only for dt * lambda < 2, lambda the fastest relaxation
    # rate: the area mode (2K / eta_b, from t_s^s = 2K u + 2 eta_b v_n and Du/Dt = 2 v_n
    # on a sphere) plus bending (2 kappa / eta_cb). The step-doubling error does not see
    # an instability until it has grown (roundoff grows x|1 - dt lambda| per step), so dt
    # is capped at 1 / lambda.
    def cap(sv):
        lam = 2 * sv[IDX["K"]] / sv[IDX["eta_b"]] + 2 * KAPPA / sv[IDX["eta_cb"]]
        return jnp.minimum(opts.dt_max, 1.0 / lam)

    def settle(st, sv, dt, half, vel, nem):
        # the solve was on the state: keep its velocity (and q) for the step
        stop = st.stop
        nem_guess = st.nem
        if nem is not None:
            # a nematic Newton that did not converge (lost the q ~ 1 branch) ends the lane
            bad = nem.result != RESULTS.successful
            stop = jnp.where((stop == STOP["running"]) & bad, STOP["failed"], stop)
            nem_guess = jnp.stack([nem.q, nem.w], -1)
        return dataclasses.replace(
            st, vel=vel, vel_ok=jnp.asarray(True), nem=nem_guess, nem_field=nem, stop=stop
        )

    def complete(st, sv, dt, half, vh, nemh):
        # the solve was on the half step: compare the full step with the two half steps
        surf, t, v0, nem0 = st.surf, st.t, st.vel, st.nem_field
        amp0 = ramp(t, opts.mu_t, opts.sigma_t)
        full = euler_update(surf, v0, kind, sv, amp0, dt, nem0)
        two = euler_update(
            half, vh, kind, sv, ramp(t + 0.5 * dt, opts.mu_t, opts.sigma_t), 0.5 * dt, nemh
        )
        err = step_error(full, two)
        if nemh is not None:
            # no converged q on the half-step shape: reject, as for a too large error
            err = jnp.where(nemh.result == RESULTS.successful, err, jnp.inf)
        ok = err <= tol
        fac = 0.9 * jnp.sqrt(tol / jnp.maximum(err, 1e-300))
        dt_new = jnp.where(ok, dt * jnp.clip(fac, 0.3, 2.0), dt * jnp.clip(fac, 0.1, 0.7))
        # a step shortened to land on t_target does not shrink the next one
        dt_new = jnp.where(ok & (dt < st.dt), jnp.maximum(dt_new, st.dt), dt_new)
        dt_new = jnp.minimum(dt_new, cap(sv))
        if opts.extrapolate:
            nxt = Surface(s=2 * two.s - full.s, y=2 * two.y - full.y)
        else:
            nxt = two
        nxt = post(nxt, st.V0)
        surf_n = _where(ok, nxt, surf)
        t_n = jnp.where(ok, t + dt, t)
        max_vn = jnp.max(jnp.abs(v0.y[:, VF["vn"]]))
        finite = jnp.all(jnp.isfinite(surf_n.y)) & jnp.all(jnp.isfinite(surf_n.s))
        nem_n = None
        if nemh is not None:
            nem_n = jnp.where(ok, jnp.stack([nemh.q, nemh.w], -1), st.nem)
        remeshes = st.remeshes
        if opts.remesh > 0:
            # the nodes stop being material where the shape concentrates curvature (a
            # neck, a tube): move them back to an equidistribution of `node_density`
            sf, W = mesh_weights(kind, sv, surf_n)
            need = ok & finite & (mesh_imbalance(W, surf_n.s.shape[0] - 1) > opts.remesh)

            def move(args):
                sn, nm = args
                sn, nm = redistribute(sn, equidistributed(sf, W, sn.s.shape[0]), nm)
                return post(sn, st.V0), nm

            surf_n, nem_n = jax.lax.cond(need, move, lambda a: a, (surf_n, nem_n))
            remeshes = remeshes + need.astype(remeshes.dtype)
        # the stop events, on the accepted state
        x, z, psi = surf_n.y[:, SF["x"]], surf_n.y[:, SF["z"]], surf_n.y[:, SF["psi"]]
        stop = jnp.where(finite, STOP["running"], STOP["failed"])
        stop = jnp.where(dt_new < opts.dt_min, STOP["failed"], stop)
        ramp_done = t > opts.mu_t + 10 * opts.sigma_t
        if "relaxed" in opts.stops:
            stop = jnp.where(
                (stop == 0) & ok & ramp_done & (max_vn < opts.relax_tol), STOP["relaxed"], stop
            )
        if "neck" in opts.stops:
            neck = neck_radius_of(surf_n.s, x, psi)
            stop = jnp.where((stop == 0) & (neck < opts.neck_threshold), STOP["neck"], stop)
        if "self_contact" in opts.stops:
            inter = self_intersects_of(x, z, z[-1] - z[0])
            stop = jnp.where((stop == 0) & inter, STOP["self_contact"], stop)
        steps = st.steps + ok.astype(st.steps.dtype)
        stop = jnp.where((stop == 0) & (steps >= opts.max_steps), STOP["max_steps"], stop)
        return dataclasses.replace(
            st,
            surf=surf_n,
            t=t_n,
            dt=dt_new,
            steps=steps,
            rejected=st.rejected + (~ok).astype(st.rejected.dtype),
            stop=stop,
            max_vn=max_vn,
            nem=nem_n,
            remeshes=remeshes,
            vel_ok=~ok,
        )

    def lane_body(st, sv, on_half):
        surf, t = st.surf, st.t
        dt = jnp.minimum(jnp.minimum(st.dt, cap(sv)), t_target - t)
        # the half step (meaningless, and not used, while the state's velocity is unknown)
        amp0 = ramp(t, opts.mu_t, opts.sigma_t)
        half = euler_update(surf, st.vel, kind, sv, amp0, 0.5 * dt, st.nem_field)
        at = _where(on_half, half, surf)
        t_at = jnp.where(on_half, t + 0.5 * dt, t)
        nem = None
        if kind.nematic:
            # q is re-solved on every shape (quasi-static, App. "Force and torque balance
            # equations"), warm-started from the last one: the nodes are material, so the
            # previous nodal q is within O(dt) of the new one and Newton takes 2-3 steps
            q_last = jnp.stack([st.nem_field.q, st.nem_field.w], -1)
            guess = jnp.where(on_half, q_last, st.nem)
            nem = nematic_on_nodes(
                at.s, at.y[:, SF["x"]], at.y[:, SF["psi"]], sv[IDX["lc"]], guess[:, 0], guess[:, 1]
            )
        vel = solve_velocity(at, kind, sv, ramp(t_at, opts.mu_t, opts.sigma_t), nematic=nem)
        args = (st, sv, dt, half, vel, nem)
        return jax.lax.cond(on_half, like(complete, st), like(settle, st), *args)

    state = strongly_typed(state)
    if not batched:
        return jax.lax.while_loop(lane_cond, lambda st: lane_body(st, sv, st.vel_ok), state)

    lanes_cond = jax.vmap(lane_cond)
    # on_half not mapped: one branch for all lanes (those needing the other kind wait)
    lanes_body = jax.vmap(lane_body, in_axes=(0, 0, None))

    def body(st):
        active = lanes_cond(st)
        n_half = jnp.sum(active & st.vel_ok)
        on_half = n_half >= jnp.sum(active & ~st.vel_ok)
        new = lanes_body(st, sv, on_half)
        take = active & (st.vel_ok == on_half)
        return jax.tree.map(
            lambda a, b: jnp.where(take.reshape(take.shape + (1,) * (a.ndim - 1)), a, b), new, st
        )

    return jax.lax.while_loop(lambda st: jnp.any(lanes_cond(st)), body, state)


def like(branch, st):
    """`branch` with its returned state cast to the dtypes of `st`: the carry keeps its
    dtypes and is never weakly typed. (A weak scalar, a Python int in jnp.where, would
    make the returned state's types differ from the initial one's, and the next call of
    the kernel compile it a second time.)"""

    def f(*args):
        return jax.tree.map(lambda new, old: new.astype(old.dtype), branch(*args), st)

    return f


def strongly_typed(tree):
    """`tree` with no weakly typed leaves (same dtypes)."""
    return jax.tree.map(lambda a: jnp.asarray(a).astype(jnp.asarray(a).dtype), tree)
