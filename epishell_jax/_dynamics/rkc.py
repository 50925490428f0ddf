"""The second-order Runge-Kutta-Chebyshev scheme (RKC; Sommeijer, Shampine & Verwer,
J. Comput. Appl. Math. 88, 1997) of the shape dynamics: its coefficients, the number of
stages a step needs, and its local error estimate.

Why: the explicit Euler pair of the paper is stable only for dt < 2 / lambda, lambda the
fastest relaxation rate (the area mode, 2K / eta_b ~ 2e3), so a run spends most of its
steps at that cap long after the shape has stopped changing fast. The spectrum of the
linearised dynamics is close to the negative real axis (`es.stability`: Fig. Bending h
from -42 down to -2064, |imaginary parts| <= 21, against lambda = 2200), which is what
RKC is made for: s stages (s velocity solves) are stable for dt lambda <= ~0.65 s^2, so
the number of solves grows like sqrt(dt lambda) instead of dt lambda, and the step is
then set by accuracy alone.

A step from Y_0 = y(t) of size h:
    Y_1 = Y_0 + mut_1 h F_0,
    Y_j = (1 - mu_j - nu_j) Y_0 + mu_j Y_{j-1} + nu_j Y_{j-2} + mut_j h F_{j-1}
          + gt_j h F_0                                         (j = 2 .. s),
F_j = F(t + c_j h, Y_j), and y(t + h) = Y_s. Its local error estimate (the same paper)
is 0.8 (Y_0 - Y_s) + 0.4 h (F_0 + F_s), with F_s the first evaluation of the next step,
so a step of s stages costs s velocity solves. Every stage is made a consistent shape
(`stepping.new_shape`: the conserved volume restored, the curvatures re-derived from psi)
before its velocity is solved, as every step's result is in the Euler pair.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._collocation.surface import Surface
from .._collocation.velocity import VF, solve_velocity
from .._model.scene import Kind
from .._results import RESULTS
from .stepping import (
    StepOptions,
    StepState,
    count_solve,
    fastest_rate,
    finish_step,
    like,
    nematic_at,
    new_shape,
    nodal_q,
    settled,
    still_stepping,
    where_tree,
)
from .update import curvature_from_shape, ramp, step_error, surface_rates

#: most stages of a step (dt lambda <= ~0.65 S_MAX^2 ~ 2700; longer steps are shortened)
S_MAX = 64
#: damping of the stability polynomial (the value of the RKC paper)
EPS = 2.0 / 13.0
#: the stage count uses this multiple of the estimated fastest rate (a margin for the
#: part of the spectrum the estimate leaves out)
RHO_SAFETY = 1.1


def _coefficients(s: int):
    """(mu, nu, mut, gt, c) of an s-stage step, each of length S_MAX + 1 (index j)."""
    w0 = 1.0 + EPS / s**2
    T, dT, ddT = [1.0, w0], [0.0, 1.0], [0.0, 0.0]
    for j in range(2, s + 1):
        T.append(2 * w0 * T[j - 1] - T[j - 2])
        dT.append(2 * T[j - 1] + 2 * w0 * dT[j - 1] - dT[j - 2])
        ddT.append(4 * dT[j - 1] + 2 * w0 * ddT[j - 1] - ddT[j - 2])
    w1 = dT[s] / ddT[s]
    b = np.zeros(S_MAX + 1)
    for j in range(2, s + 1):
        b[j] = ddT[j] / dT[j] ** 2
    b[0] = b[1] = b[2]
    out = np.zeros((5, S_MAX + 1))
    mu, nu, mut, gt, c = out
    mut[1] = b[1] * w1
    for j in range(2, s + 1):
        mu[j] = 2 * b[j] * w0 / b[j - 1]
        nu[j] = -b[j] / b[j - 2]
        mut[j] = 2 * b[j] * w1 / b[j - 1]
        gt[j] = -(1.0 - b[j - 1] * T[j - 1]) * mut[j]
        c[j] = w1 * ddT[j] / dT[j]
    c[1] = c[2] / dT[2]
    c[s] = 1.0
    return out


#: (5, S_MAX + 1, S_MAX + 1): the coefficients of every stage count s (axis 1; rows
#: below 2 unused), each indexed by the stage j (axis 2)
TABLE = np.stack(
    [np.zeros((5, S_MAX + 1))] * 2 + [_coefficients(s) for s in range(2, S_MAX + 1)], axis=1
)
#: the stability bound beta(s) of each s: the damped polynomial is bounded by 1 on
#: [-beta(s), 0] (2/3 (s^2 - 1) (1 - 2 EPS / 15), the paper's approximation)
BETA = np.array(
    [0.0, 0.0] + [2 / 3 * (s * s - 1) * (1 - 2 * EPS / 15) for s in range(2, S_MAX + 1)]
)


def stage_count(h, rho):
    """The stages of a step of size h for the fastest rate rho: 1 + floor(sqrt(1 +
    1.54 h rho)) (the RKC paper's rule; 2 for a step well inside the Euler limit)."""
    s = 1.0 + jnp.floor(jnp.sqrt(1.0 + 1.54 * h * RHO_SAFETY * rho))
    return jnp.clip(s, 2, S_MAX).astype(jnp.int32)


def longest_step(rho):
    """The longest step S_MAX stages keep stable."""
    return (BETA[S_MAX] / (RHO_SAFETY * rho)) * 0.99


def coefficient(name: str, s, j):
    """One coefficient of stage j of an s-stage step (traced s, j)."""
    k = ("mu", "nu", "mut", "gt", "c").index(name)
    return jnp.asarray(TABLE[k])[s, j]


def combine(terms) -> Surface:
    """sum of a * Y over (a, Y) pairs of surfaces (s and y alike)."""
    s = sum(a * Y.s for a, Y in terms)
    y = sum(a * Y.y for a, Y in terms)
    return Surface(s=s, y=y)


def error_estimate(y0: Surface, ys: Surface, f0: Surface, fs: Surface, h) -> Surface:
    """The local error estimate 0.8 (Y_0 - Y_s) + 0.4 h (F_0 + F_s) (a Surface of
    differences)."""
    return combine([(0.8, y0), (-0.8, ys), (0.4 * h, f0), (0.4 * h, fs)])


def growth_factor(err, tol, accepted):
    """The next step's factor for a step of error `err`: 0.8 (tol / err)^(1/3), within
    [0.1, 10] after an accepted step and at most 0.7 after a rejected one."""
    fac = 0.8 * jnp.cbrt(tol / jnp.maximum(err, 1e-300))
    return jnp.where(accepted, jnp.clip(fac, 0.1, 10.0), jnp.clip(fac, 0.1, 0.7))


def advance_rkc(
    state: StepState, t_target, kind: Kind, sv, opts: StepOptions, tol, batched: bool
) -> StepState:
    """`stepping.advance` by RKC steps. Each iteration makes one velocity solve (and for
    nematic scenes one nematic solve) on whichever shape needs it:
    - the state itself while its velocity is unknown (the run's start, a moved mesh);
    - else the next stage Y_j of the step in progress (a step starts from the state's
      rate F_0, which the previous step's last solve gave).
    After the last stage the step is accepted when its error estimate (the paper's
    eps_t measure between Y_s and Y_s + estimate) is <= tol_t, and the next step size
    follows from that error (third-order local error: factor 0.8 (tol / err)^(1/3)).

    `batched`: every running lane makes its own next solve in each iteration (all
    solves are of one kind here), so the lanes never wait for each other.

    One function (long by design): the nested functions are the traced body of one
    `lax.while_loop` and share its loop invariants (the scene values, options, volume).
    """

    def coef(name, r, j):
        return coefficient(name, r.ns, j)

    def lane_cond(st):
        return still_stepping(st, t_target)

    def start(st, sv):
        # a new step from the accepted shape, whose rate F_0 is known
        r = st.stages
        rho = fastest_rate(sv)
        h = jnp.minimum(jnp.minimum(st.dt, opts.dt_max), longest_step(rho))
        h = jnp.minimum(h, t_target - st.t)
        r = dataclasses.replace(r, ns=stage_count(h, rho), h=h, j=jnp.ones_like(r.j))
        y1 = combine([(1.0, st.surf), (coef("mut", r, 1) * h, r.rate)])
        r = dataclasses.replace(r, stage=new_shape(y1, st.V0, kind, opts), prev=st.surf)
        return dataclasses.replace(r, ok=jnp.asarray(True))

    def settle(st, sv, vel, nem, rate):
        # the solve was on the state: its velocity, q and rate F_0
        r = dataclasses.replace(st.stages, rate=rate, j=jnp.zeros_like(st.stages.j))
        return dataclasses.replace(settled(st, vel, nem), stages=r)

    def next_stage(st, sv, vel, nem, rate):
        # the solve was on Y_j (j < s): form Y_{j+1}
        r = st.stages
        j1 = r.j + 1
        mu, nu = coef("mu", r, j1), coef("nu", r, j1)
        y = combine(
            [
                (1.0 - mu - nu, st.surf),
                (mu, r.stage),
                (nu, r.prev),
                (coef("mut", r, j1) * r.h, rate),
                (coef("gt", r, j1) * r.h, r.rate),
            ]
        )
        ok, nem_guess = r.ok, st.nem
        if nem is not None:
            ok = ok & (nem.result == RESULTS.successful)
            nem_guess = nodal_q(nem)
        r = dataclasses.replace(r, stage=new_shape(y, st.V0, kind, opts), prev=r.stage, j=j1, ok=ok)
        return dataclasses.replace(st, stages=r, nem=nem_guess)

    def finish(st, sv, vel, nem, rate):
        # the solve was on Y_s: the error estimate, then accept or reject
        r = st.stages
        ys, h = r.stage, r.h
        est = error_estimate(st.surf, ys, r.rate, rate, h)
        perturbed = Surface(s=ys.s + est.s, y=ys.y + est.y)
        if opts.curvature == "geometric":
            perturbed = curvature_from_shape(perturbed)
        err = step_error(ys, perturbed)
        stage_ok = r.ok
        if nem is not None:
            stage_ok = stage_ok & (nem.result == RESULTS.successful)
        # a stage without a converged q: reject, as for a too large error
        err = jnp.where(stage_ok, err, jnp.inf)
        ok = err <= tol
        dt_new = h * growth_factor(err, tol, ok)
        # a step shortened to land on t_target does not shrink the next one
        dt_new = jnp.where(ok & (h < st.dt), jnp.maximum(dt_new, st.dt), dt_new)
        dt_new = jnp.minimum(dt_new, opts.dt_max)
        max_vn = jnp.max(jnp.abs(vel.y[:, VF["vn"]]))
        nem_n = None
        if nem is not None:
            nem_n = jnp.where(ok, nodal_q(nem), nodal_q(st.nem_field))
        fields, moved = finish_step(st, ys, ok, h, dt_new, max_vn, nem_n, kind, sv, opts)
        # Y_s's velocity (and q) is the new state's unless the nodes were moved
        keep = ok & ~moved
        stages = dataclasses.replace(r, rate=where_tree(ok, rate, r.rate), j=jnp.zeros_like(r.j))
        new = dataclasses.replace(
            st,
            **fields,
            vel=where_tree(ok, vel, st.vel),
            vel_ok=~(ok & moved),
            stages=stages,
        )
        if nem is not None:
            new = dataclasses.replace(new, nem_field=where_tree(keep, nem, st.nem_field))
        return new

    def lane_body(st, sv):
        starting = st.vel_ok & (st.stages.j == 0)
        st = dataclasses.replace(
            st,
            stages=jax.lax.cond(starting, like(start, st.stages), lambda st, sv: st.stages, st, sv),
        )
        r = st.stages
        at = where_tree(st.vel_ok, r.stage, st.surf)
        t_at = jnp.where(st.vel_ok, st.t + coef("c", r, r.j) * r.h, st.t)
        amp = ramp(t_at, opts.mu_t, opts.sigma_t)
        nem = None
        if kind.nematic:
            # q on every shape, from the last solved one; a step's first stage from
            # the state's own q
            first = st.vel_ok & (r.j == 1)
            nem = nematic_at(at, sv, jnp.where(first, nodal_q(st.nem_field), st.nem))
        vel = solve_velocity(at, kind, sv, amp, nematic=nem)
        rate = surface_rates(at, vel, kind, sv, amp, nem)
        branch = jnp.where(~st.vel_ok, 0, jnp.where(r.j < r.ns, 1, 2))
        args = (count_solve(st), sv, vel, nem, rate)
        return jax.lax.switch(
            branch, [like(settle, st), like(next_stage, st), like(finish, st)], *args
        )

    if not batched:
        return jax.lax.while_loop(lane_cond, lambda st: lane_body(st, sv), state)

    lanes_cond = jax.vmap(lane_cond)
    lanes_body = jax.vmap(lane_body)

    def body(st):
        active = lanes_cond(st)
        new = lanes_body(st, sv)
        return jax.tree.map(
            lambda a, b: jnp.where(active.reshape(active.shape + (1,) * (a.ndim - 1)), a, b),
            new,
            st,
        )

    return jax.lax.while_loop(lambda st: jnp.any(lanes_cond(st)), body, state)
