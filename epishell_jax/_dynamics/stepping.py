"""What the step loops of the dynamics share: their options and carried state, the
stability cap of the explicit update, the processing of a new shape (volume projection,
curvature reset), and what happens once a step is accepted (node redistribution, stop
events). The loops: `doubling.py` (the paper's Euler pair) and `rkc.py` (the default);
`advance` runs either."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from .._collocation.nematic import NematicField, nematic_on_nodes
from .._collocation.surface import SF, Surface
from .._collocation.velocity import Velocity
from .._model.equations import IDX, KAPPA
from .._model.observables import neck_radius_of, self_intersects_of
from .._model.scene import Kind
from .._results import RESULTS, TRAJECTORY_STOPS
from .nodes import equidistributed, mesh_imbalance, mesh_weights, redistribute
from .update import curvature_from_shape, project_volume, volume_area

#: stop codes of a lane inside the kernels (index into STOP_CODES; `_results.STOP_REASONS`
#: says what each means)
STOP_CODES = ("running", *TRAJECTORY_STOPS)
STOP = {k: i for i, k in enumerate(STOP_CODES)}


class StepOptions(eqx.Module):
    """Run options of the time stepping (static under jit)."""

    #: "rkc" (Runge-Kutta-Chebyshev, `rkc.py`) or "doubling" (the paper's Euler pair)
    scheme: str = eqx.field(static=True, default="rkc")
    tol_t: float = eqx.field(static=True, default=3e-4)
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


class Stages(eqx.Module):
    """The step in progress of the RKC scheme (`rkc.py`): `rate` F_0, the rate of change
    of the accepted shape; `stage` Y_j, the stage whose velocity the next solve gives
    (j >= 1), and `prev` Y_{j-1}; `ns` stages in a step of size `h`; `j` = 0 while no
    step is in progress. `ok`: no stage of this step lost the nematic solution."""

    rate: Surface
    stage: Surface
    prev: Surface
    j: jax.Array
    ns: jax.Array
    h: jax.Array
    ok: jax.Array

    @classmethod
    def idle(cls, surf: Surface, dt) -> Stages:
        zero = Surface(s=jnp.zeros_like(surf.s), y=jnp.zeros_like(surf.y))
        return cls(
            rate=zero,
            stage=surf,
            prev=surf,
            j=jnp.zeros((), jnp.int32),
            ns=jnp.full((), 2, jnp.int32),
            h=jnp.asarray(float(dt)),
            ok=jnp.asarray(True),
        )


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
    solves: jax.Array | None = None  # velocity solves so far
    #: the step in progress of the RKC scheme (unused by the Euler pair)
    stages: Stages | None = None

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
            solves=jnp.zeros((), jnp.int64),
            stages=Stages.idle(surf, dt),
            V0=volume_area(surf)[0] if V0 is None else V0,
            vel=Velocity.zeros(n),
            vel_ok=jnp.asarray(False),
            nem_field=nem_field,
        )


def fastest_rate(sv):
    """lambda, the fastest relaxation rate of the shape: the area mode (2K / eta_b, from
    t_s^s = 2K u + 2 eta_b v_n and Du/Dt = 2 v_n on a sphere) plus bending
    (2 kappa / eta_cb). (`es.stability` of Fig. Bending h: its fastest mode -2064
    against lambda = 2200.)"""
    return 2 * sv[IDX["K"]] / sv[IDX["eta_b"]] + 2 * KAPPA / sv[IDX["eta_cb"]]


def dt_cap(sv, dt_max):
    """The largest step of a scene's values `sv`.

    Explicit Euler is stable only for dt * lambda < 2 (`fastest_rate`). The
    step-doubling error does not see an instability until it has grown (roundoff grows
    x|1 - dt lambda| per step), so dt is capped at 1 / lambda (and at `dt_max`)."""
    return jnp.minimum(dt_max, 1.0 / fastest_rate(sv))


def where_tree(c, a, b):
    """`a` where `c`, else `b`, leaf by leaf."""
    return jax.tree.map(lambda x, y: jnp.where(c, x, y), a, b)


def new_shape(surf: Surface, V0, kind: Kind, opts: StepOptions) -> Surface:
    """A shape the update produced, made consistent: V = V0 restored (conserved volume)
    and the curvatures re-derived from psi (`curvature="geometric"`)."""
    if kind.fixed_volume and opts.project_volume:
        surf = project_volume(surf, V0)
    if opts.curvature == "geometric":
        surf = curvature_from_shape(surf)
    return surf


def finish_step(st: StepState, nxt: Surface, ok, dt, dt_new, max_vn, nem_n, kind, sv, opts):
    """What follows a step of size `dt` to `nxt` (already a `new_shape`), accepted where
    `ok`: the node redistribution and the stop events on the accepted shape.

    Returns (a dict of the StepState fields it sets, `moved`: the nodes were
    redistributed, so a velocity solved on `nxt` is not the new shape's)."""
    surf_n = where_tree(ok, nxt, st.surf)
    finite = jnp.all(jnp.isfinite(surf_n.y)) & jnp.all(jnp.isfinite(surf_n.s))
    remeshes = st.remeshes
    moved = jnp.asarray(False)
    if opts.remesh > 0:
        # the nodes stop being material where the shape concentrates curvature (a
        # neck, a tube): move them back to an equidistribution of `node_density`
        sf, W = mesh_weights(kind, sv, surf_n)
        moved = ok & finite & (mesh_imbalance(W, surf_n.s.shape[0] - 1) > opts.remesh)

        def move(args):
            sn, nm = args
            sn, nm = redistribute(sn, equidistributed(sf, W, sn.s.shape[0]), nm)
            return new_shape(sn, st.V0, kind, opts), nm

        surf_n, nem_n = jax.lax.cond(moved, move, lambda a: a, (surf_n, nem_n))
        remeshes = remeshes + moved.astype(remeshes.dtype)
    # the stop events, on the accepted state
    x, z, psi = surf_n.y[:, SF["x"]], surf_n.y[:, SF["z"]], surf_n.y[:, SF["psi"]]
    stop = jnp.where(finite, STOP["running"], STOP["failed"])
    stop = jnp.where(dt_new < opts.dt_min, STOP["failed"], stop)
    ramp_done = st.t > opts.mu_t + 10 * opts.sigma_t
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
    fields = dict(
        surf=surf_n,
        t=jnp.where(ok, st.t + dt, st.t),
        dt=dt_new,
        steps=steps,
        rejected=st.rejected + (~ok).astype(st.rejected.dtype),
        stop=stop,
        max_vn=max_vn,
        nem=nem_n,
        remeshes=remeshes,
    )
    return fields, moved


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
    the state with its velocity (and q) solved (`vel_ok`), by the scheme of
    `opts.scheme`. Each iteration of a loop makes one velocity solve (written once in
    the kernel: each costs seconds of compilation).

    `batched`: `state` and `sv` are stacked lanes (a leading axis). `tol_t` (a traced
    scalar, so that one compiled kernel serves every tolerance) overrides `opts.tol_t`.
    """
    from . import doubling, rkc  # the loops import this module's shared parts

    tol = opts.tol_t if tol_t is None else tol_t
    loop = rkc.advance_rkc if opts.scheme == "rkc" else doubling.advance_doubling
    return loop(strongly_typed(state), t_target, kind, sv, opts, tol, batched)


def count_solve(st: StepState) -> StepState:
    return dataclasses.replace(st, solves=st.solves + 1)


def still_stepping(st: StepState, t_target):
    """A lane goes on while it runs short of t_target, or its state's velocity is
    unknown (every state `advance` returns has it)."""
    return ((st.stop == STOP["running"]) & (st.t < t_target)) | ~st.vel_ok


def nodal_q(nem: NematicField):
    """(N+1, 2) nodal (q, w): the start of the next nematic solve."""
    return jnp.stack([nem.q, nem.w], -1)


def nematic_at(surf: Surface, sv, guess) -> NematicField:
    """q re-solved on `surf` (quasi-static, App. "Force and torque balance equations"),
    from the nodal `guess`: the nodes are material, so the last solved q is within
    O(dt) of the new one and Newton takes 2-3 steps."""
    x, psi = surf.y[:, SF["x"]], surf.y[:, SF["psi"]]
    return nematic_on_nodes(surf.s, x, psi, sv[IDX["lc"]], guess[:, 0], guess[:, 1])


def settled(st: StepState, vel: Velocity, nem) -> StepState:
    """`st` with its solved velocity (and q) kept. A nematic Newton that did not
    converge (lost the q ~ 1 branch) ends the lane."""
    stop, nem_guess = st.stop, st.nem
    if nem is not None:
        bad = nem.result != RESULTS.successful
        stop = jnp.where((stop == STOP["running"]) & bad, STOP["failed"], stop)
        nem_guess = nodal_q(nem)
    return dataclasses.replace(
        st, vel=vel, vel_ok=jnp.asarray(True), nem=nem_guess, nem_field=nem, stop=stop
    )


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
