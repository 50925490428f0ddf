"""The paper's time stepping (App. "Time update of the surface"): explicit Euler steps
with step doubling on dt (one full step against two half steps), Richardson-extrapolated
by default, capped at the Euler stability limit (`stepping.dt_cap`). `evolve(scheme=
"doubling")`; the default scheme is `rkc.py`."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from .._collocation.surface import Surface
from .._collocation.velocity import VF, solve_velocity
from .._model.scene import Kind
from .._results import RESULTS
from .stepping import (
    StepOptions,
    StepState,
    count_solve,
    dt_cap,
    finish_step,
    like,
    nematic_at,
    new_shape,
    nodal_q,
    settled,
    still_stepping,
    where_tree,
)
from .update import euler_update, ramp, step_error


def advance_doubling(
    state: StepState, t_target, kind: Kind, sv, opts: StepOptions, tol, batched: bool
) -> StepState:
    """`stepping.advance` by the Euler pair.

    Each iteration of the loop makes exactly one velocity solve (and, for nematic
    scenes, one nematic solve): on the state itself when its velocity is not known yet
    (the first solve of a step, or the velocity of the state a step produced), else on
    the half step, which completes the step (full step against two half steps). The
    velocity of a rejected step's unchanged state is thus never solved again, and the
    final state's velocity is what `evolve` records.

    `batched`: each iteration makes the solves of one kind for the lanes that need that
    kind (the kind most lanes need), so the choice between completing a step and keeping
    a velocity stays a real branch instead of both being computed for every lane (what
    `vmap` of the single-lane loop does).

    One function (long by design): the nested functions are the traced body of one
    `lax.while_loop` and share its loop invariants (the scene values, options, volume);
    split apart they would pass a dozen of them explicitly.
    """

    def lane_cond(st):
        return still_stepping(st, t_target)

    def settle(st, sv, dt, half, vel, nem):
        # the solve was on the state: keep its velocity (and q) for the step
        return settled(st, vel, nem)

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
        nxt = new_shape(nxt, st.V0, kind, opts)
        max_vn = jnp.max(jnp.abs(v0.y[:, VF["vn"]]))
        nem_n = None
        if nemh is not None:
            nem_n = jnp.where(ok, nodal_q(nemh), st.nem)
        fields, _ = finish_step(st, nxt, ok, dt, dt_new, max_vn, nem_n, kind, sv, opts)
        # an accepted step's new state has no velocity yet
        return dataclasses.replace(st, **fields, vel_ok=~ok)

    def lane_body(st, sv, on_half):
        surf, t = st.surf, st.t
        dt = jnp.minimum(jnp.minimum(st.dt, dt_cap(sv, opts.dt_max)), t_target - t)
        # the half step (meaningless, and not used, while the state's velocity is unknown)
        amp0 = ramp(t, opts.mu_t, opts.sigma_t)
        half = euler_update(surf, st.vel, kind, sv, amp0, 0.5 * dt, st.nem_field)
        at = where_tree(on_half, half, surf)
        t_at = jnp.where(on_half, t + 0.5 * dt, t)
        nem = None
        if kind.nematic:
            # q on every shape, from the last solved one
            nem = nematic_at(at, sv, jnp.where(on_half, nodal_q(st.nem_field), st.nem))
        vel = solve_velocity(at, kind, sv, ramp(t_at, opts.mu_t, opts.sigma_t), nematic=nem)
        args = (count_solve(st), sv, dt, half, vel, nem)
        return jax.lax.cond(on_half, like(complete, st), like(settle, st), *args)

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
