"""`switch_branch`: follow the branch that crosses a located branch point.

At a simple branch point the Jacobian [dR/dz, dR/dp] has a two-dimensional null space:
the tangent tau of the branch that was followed and one more direction phi. phi is the
null vector of the augmented matrix [dR/dz, dR/dp; (W tau)^T] (the branch-point test
function is its determinant), found by inverse iteration with that matrix factored at
the located point (the event's row, re-converged first). The new branch starts from the
point plus ds phi, converged on the plane through it normal to phi: the branch followed
so far is tangent to that plane, the bifurcating one crosses it at ~ ds, whether the
point is a pitchfork (symmetry breaking) or transcritical. This is the usual branch
switching of AUTO-07p and BifurcationKit.jl (a perturbation along the kernel).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._discretisation.shooting import ShootingProblem
from .._model.equations import Layout
from .._model.scene import Kind
from .._options import UNSET, merge
from .._results import SolverError
from .._solver.compile import kernel_jit
from .._stability.along import check_stability_request, with_stability
from .branch import Branch, Event
from .continue_branch import continuation_scene, lane_branch, make_options
from .corrector import linearise_augmented, param_index, weights
from .driver import Driver, tqdm_progress
from .options import ContinuationOptions

#: inverse iterations for the bifurcating direction (each one solve with the factors)
_INVERSE_ITERATIONS = 4
#: the default distance of the first point from the branch point (arclength norm):
#: at a pitchfork the control moves by ~ its square (1.7e-3 at 0.05, measured)
_FIRST_OFFSET = 0.05
#: Newton steps that re-converge the branch point's row (2 reach ~1e-14, measured)
_RECONVERGE = 4


@functools.lru_cache(maxsize=16)
def _direction_kernel(kind: Kind, M: int, n: int, pidx: int):
    """(u, sv, mesh) -> (u_bp, tau, phi, residual) at the branch point's row u = (z, p).

    The row holds the RK4 unknowns with the extrapolated control value (a residual of
    ~1e-6), and next to a branch point the plane normal to phi is nearly singular, so a
    residual that size sends the first corrector of the new branch far off (measured
    |du| ~ 29). So u is first re-converged on the plane normal to the old tangent
    (`_RECONVERGE` Newton steps, to a residual ~1e-14). Then tau, the null vector of
    [dR/dz, dR/dp] (W-normalised), and phi, the null vector of the augmented matrix
    [dR/dz, dR/dp; (W tau)^T] by inverse iteration (W-orthogonal to tau, W-normalised,
    its largest component positive), with |dR/du phi| / |dR/du x| for a fixed x (small
    at a branch point)."""
    prob = ShootingProblem(Layout(kind), M, n)
    N = prob.size
    W = jnp.asarray(weights(prob))
    x0 = jnp.cos(jnp.arange(N + 1.0) * 0.7 + 0.3)  # a fixed start, not along tau
    x0 = x0 / jnp.sqrt(jnp.sum(W * x0 * x0))

    def tangent(u, sv, mesh):
        F, fac = linearise_augmented(prob, pidx, u, sv, mesh)
        t = fac.null_and_particular(F)[1]
        return F, fac, t / jnp.sqrt(jnp.sum(W * t * t))

    def run(u, sv, mesh):
        _, _, t0 = tangent(u, sv, mesh)

        def newton(_, v):
            F, fac = linearise_augmented(prob, pidx, v, sv, mesh)
            dv = fac.solve_bordered(F, W * t0, jnp.sum(W * t0 * (v - u)))
            return jnp.where(jnp.all(jnp.isfinite(dv)), v - dv, v)

        u = jax.lax.fori_loop(0, _RECONVERGE, newton, u)
        _, fac, t = tangent(u, sv, mesh)
        c = W * t
        x = x0
        for _ in range(_INVERSE_ITERATIONS):
            x = fac.solve_bordered(x[:N], c, x[N])
            x = x / jnp.sqrt(jnp.sum(W * x * x))
        phi = x - jnp.sum(c * x) * t
        phi = phi / jnp.sqrt(jnp.sum(W * phi * phi))
        k = jnp.argmax(jnp.abs(jnp.sqrt(W) * phi))
        phi = jnp.where(phi[k] < 0, -phi, phi)

        def res(v):
            return prob.residual(v[:N], sv.at[pidx].set(v[N]), mesh)

        jphi = jax.jvp(res, (u,), (phi,))[1]
        jx = jax.jvp(res, (u,), (x0,))[1]
        return u, t, phi, jnp.linalg.norm(jphi) / jnp.linalg.norm(jx)

    return kernel_jit(run)


def switch_branch(
    branch: Branch,
    event: Event | int,
    to: float,
    *,
    direction: int = 1,
    options: ContinuationOptions | None = None,
    ds: float = UNSET,
    ds_min: float = UNSET,
    ds_max: float = UNSET,
    max_steps: int = UNSET,
    neck_stop: float = UNSET,
    rtol: float = UNSET,
    max_steps_per_segment: int = UNSET,
    max_folds: int | None = UNSET,
    stability: bool = False,
    progress: bool = False,
    throw: bool = True,
) -> Branch:
    """Follow the branch that bifurcates at a branch point of `branch`.

    **Arguments:**

    - `branch`: a `Branch` from `continue_branch` (or `phase_diagram`) with a located
      `Event(kind="branch_point")`.
    - `event`: that event, or its index in `branch.events`.
    - `to`: the end value of the control parameter on the new branch.
    - `direction`: +1 or -1, which side of the old branch to go (the two halves of a
      pitchfork are mirror images; for a transcritical point one side leads to larger
      control values).
    - the other keywords as in `continue_branch` (defaults from `ContinuationOptions`);
      `ds` is also the distance of the first point from the branch point, in the
      arclength norm (default 0.05 here). The new branch starts on the old branch's
      segments and mesh at the point (doubled further if its shapes need them).

    **Returns:** a `Branch` whose first row lies on the bifurcating branch, one `ds`
    from the branch point; its events and stop reason as in `continue_branch`.
    """
    if not isinstance(branch, Branch):
        raise ValueError(f"branch must be an epishell_jax.Branch, got {type(branch).__name__}")
    ev = _the_event(branch, event)
    if direction not in (1, -1) or isinstance(direction, bool):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    param = branch.param
    scene = branch.scene.replace(**{param: float(ev.value)})
    if ds is UNSET and (options is None or options.ds == ContinuationOptions().ds):
        ds = _FIRST_OFFSET
    copts = merge(
        ContinuationOptions,
        options,
        ds=ds,
        ds_min=ds_min,
        ds_max=ds_max,
        max_steps=max_steps,
        neck_stop=neck_stop,
        rtol=rtol,
        segments=None,
        eps=branch.eps,
        max_steps_per_segment=max_steps_per_segment,
        extrapolate=branch.extrapolate,
        max_folds=max_folds,
    )
    opts = make_options(scene, param, to, copts)
    check_stability_request(scene, stability)
    scene = continuation_scene(scene, param)
    # the branch point's own row (the located point)
    i = ev.row
    ctrl = np.asarray(branch.control)
    segments = int(branch.mesh_segments[i])
    steps = int(branch.mesh_steps[i])
    z = np.asarray(branch.z[i])
    nodes = np.asarray(branch.nodes[i])
    z, nodes = z[np.isfinite(z)], nodes[np.isfinite(nodes)]
    drv = Driver([scene], opts, steps=steps)
    drv.segments = drv.grow_to = segments
    drv._resize()
    u = np.concatenate([z, [float(ctrl[i])]])
    if len(u) != drv.N + 1:
        raise ValueError(f"event: row {i} of the branch does not hold a full point")
    lane = drv.lanes[0]
    lane.update(nodes=nodes, steps=steps)
    mesh = drv._mesh_np(0, steps)
    kern = _direction_kernel(drv.kind, drv.M, steps, param_index(param))
    u_bp, _, phi, _ = kern(
        jnp.asarray(u), jnp.asarray(drv.sv[0]), {k: jnp.asarray(v) for k, v in mesh.items()}
    )
    u_bp, phi = np.asarray(u_bp), direction * np.asarray(phi)
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(u_bp))):
        if throw:
            raise SolverError("switch_branch: no bifurcating direction at the branch point")
        phi = np.zeros_like(u)
    lane.update(u=u_bp + opts.ds * phi, tau=phi, phase="switch", natural=False, ds=opts.ds)
    drv.run(progress=tqdm_progress(opts.max_steps, f"switch {param}") if progress else None)
    new = lane_branch(drv, 0, scene, throw)
    return with_stability(new) if stability and len(new) else new


def _the_event(branch: Branch, event) -> Event:
    if isinstance(event, bool) or not isinstance(event, int | Event):
        raise ValueError(f"event must be an Event of branch.events or its index, got {event!r}")
    if isinstance(event, int):
        if not 0 <= event < len(branch.events):
            raise ValueError(f"event: index {event} out of range ({len(branch.events)} events)")
        event = branch.events[event]
    if event not in branch.events:
        raise ValueError("event is not one of branch.events")
    if event.kind != "branch_point":
        raise ValueError(f'event must be a "branch_point", got a "{event.kind}"')
    if not math.isfinite(event.value):
        raise ValueError("event: its control value is not finite")
    return event
