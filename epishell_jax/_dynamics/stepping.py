"""The step loop of the dynamics: step doubling on dt with the explicit update of
`update.py`, the stability cap, node redistribution and the stop events, one velocity
solve an iteration (`advance`)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from .._collocation.nematic import NematicField, nematic_on_nodes
from .._collocation.surface import SF, Surface
from .._collocation.velocity import VF, Velocity, solve_velocity
from .._model.equations import IDX, KAPPA
from .._model.observables import neck_radius_of, self_intersects_of
from .._model.scene import Kind
from .._results import RESULTS, TRAJECTORY_STOPS
from .nodes import equidistributed, mesh_imbalance, mesh_weights, redistribute
from .update import (
    curvature_from_shape,
    euler_update,
    project_volume,
    ramp,
    step_error,
    volume_area,
)

#: stop codes of a lane inside the kernels (index into STOP_CODES; `_results.STOP_REASONS`
#: says what each means)
STOP_CODES = ("running", *TRAJECTORY_STOPS)
STOP = {k: i for i, k in enumerate(STOP_CODES)}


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

    @classmethod
    def start(cls, surf: Surface, dt, t=0.0, V0=None, nem=None, nem_field=None) -> StepState:
        """A run's first state on `surf` at time `t` with first step `dt`; its velocity is
        still unknown (the kernel's first solve is on it). `V0`: the volume a
        fixed-volume run holds (default: `surf`'s)."""
        n = surf.s.shape[0]
        return cls(
            surf=surf,
            t=jnp.asarray(float(t)),
            dt=jnp.asarray(float(dt)),
            nem=nem,
            steps=jnp.zeros((), jnp.int64),
            rejected=jnp.zeros((), jnp.int64),
            stop=jnp.zeros((), jnp.int64),
            max_vn=jnp.asarray(jnp.inf),
            remeshes=jnp.zeros((), jnp.int64),
            V0=volume_area(surf)[0] if V0 is None else V0,
            vel=Velocity.zeros(n),
            vel_ok=jnp.asarray(False),
            nem_field=nem_field,
        )


def dt_cap(sv, dt_max):
    """The largest step of a scene's values `sv`.

    Explicit Euler is stable only for dt * lambda < 2, lambda the fastest relaxation
    rate: the area mode (2K / eta_b, from t_s^s = 2K u + 2 eta_b v_n and Du/Dt = 2 v_n on
    a sphere) plus bending (2 kappa / eta_cb). The step-doubling error does not see an
    instability until it has grown (roundoff grows x|1 - dt lambda| per step), so dt is
    capped at 1 / lambda (and at `dt_max`)."""
    lam = 2 * sv[IDX["K"]] / sv[IDX["eta_b"]] + 2 * KAPPA / sv[IDX["eta_cb"]]
    return jnp.minimum(dt_max, 1.0 / lam)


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
    state's velocity is what `evolve` records.

    `batched`: `state` and `sv` are stacked lanes (a leading axis). Each iteration then
    makes the solves of one kind for the lanes that need that kind (the kind most lanes
    need), so the choice between completing a step and keeping a velocity stays a real
    branch instead of both being computed for every lane (what `vmap` of the single-lane
    loop does).

    `tol_t` (a traced scalar, so that one compiled kernel serves every tolerance)
    overrides `opts.tol_t`.

    One function (long by design): the nested functions are the traced body of one
    `lax.while_loop` and share its loop invariants (the scene values, options, volume);
    split apart they would pass a dozen of them explicitly.
    """
    tol = opts.tol_t if tol_t is None else tol_t

    def post(surf, V0):
        if kind.fixed_volume and opts.project_volume:
            surf = project_volume(surf, V0)
        if opts.curvature == "geometric":
            surf = curvature_from_shape(surf)
        return surf

    def lane_cond(st):
        return ((st.stop == STOP["running"]) & (st.t < t_target)) | ~st.vel_ok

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
        dt_new = jnp.minimum(dt_new, dt_cap(sv, opts.dt_max))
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
        dt = jnp.minimum(jnp.minimum(st.dt, dt_cap(sv, opts.dt_max)), t_target - t)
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

    def strong(a):
        a = jnp.asarray(a)
        return a.astype(a.dtype)

    return jax.tree.map(strong, tree)
