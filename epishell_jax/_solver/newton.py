"""A damped Newton root finder for optimistix with a user-supplied structured Jacobian.

optimistix's own `Newton` materialises the Jacobian of the whole residual and takes full
steps. Multiple shooting wants (i) the Jacobian assembled from per-segment flow
derivatives, and (ii) damping: far from the solution full Newton steps throw the shape
out of the domain of the equations (x < 0). We use Deuflhard's natural monotonicity test:
a step of length lam is accepted if the simplified Newton correction J^-1 F(y - lam dy)
is smaller than (1 - lam/4) |dy|, otherwise lam is halved. With `chord=True` a factored
Jacobian is kept while it contracts well (Deuflhard's Jacobian reuse: after a full step
whose contraction |J^-1 F(y - dy)| / |dy| is <= `reuse_theta`, the next steps are chord
steps with the same factors, a residual and a solve instead of a linearisation); a chord
step that does not contract by `reuse_theta` is not taken and the Jacobian is refreshed.
The first factors may come from outside (a warm start's own last Jacobian). Being an
`optimistix.AbstractRootFinder`, it runs inside `optimistix.root_find` and so gets its
result codes and `max_steps`; derivatives of the root come from the implicit function
theorem with the structured Jacobian (`newton_solve`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, PyTree


def newton_tolerance(rtol: float) -> float:
    """Newton's termination tolerance for a solve at error tolerance `rtol`: three digits
    below it, so that the iteration error is negligible against the discretisation
    error, clipped to [1e-12, 1e-9] (below 1e-12 the correction reaches the rounding
    floor of the shooting residual; above 1e-9 a loose rtol would leave a visible
    iteration error in continued branches)."""
    return float(np.clip(1e-3 * rtol, 1e-12, 1e-9))


class _DampedNewtonState(eqx.Module):
    step: Array
    diffsize: Array
    lam: Array
    fnorm: Array
    result: optx.RESULTS
    op: Any  # the last factored Jacobian (zeros before the first step)
    reuse: Array  # whether the next step is a chord step with `op`
    F: Array  # the residual at the current iterate, when `F_valid` (the last trial's)
    F_valid: Array
    dnext: Array  # op.solve(F), when `F_valid`: the next chord step's correction


class DampedNewton(optx.AbstractRootFinder):
    """Damped Newton with a structured Jacobian.

    **Arguments:**

    - `rtol`, `atol`: termination when the last full Newton correction satisfies
      |dy_i| <= atol + rtol |y_i| for every component.
    - `linearise`: `(y, args) -> (F, op)`, the residual and its factored Jacobian: an
      object whose `op.solve(b)` returns J^-1 b (e.g. `_blocksolve.BlockFactors`).
    - `max_halvings`: damping factors tried: 1, 1/2, ..., 2^-max_halvings.
    - `chord`: reuse factored Jacobians while they contract by `reuse_theta` or better.
      `options={"op0": op, "reuse0": flag}` (through `optimistix.root_find`) starts with
      chord steps on the given factors.
    - `stall`: relative size of a full Newton correction at which the iteration counts
      as stalled at the rounding floor and ends as converged (about 1e6 machine
      epsilons; see `step`).
    - `axis_name`: under `vmap(..., axis_name=...)`, the name of the batch axis: the
      choice between a chord step and a linearisation is then made for the whole batch
      (linearise if any lane still iterating needs it), since a per-lane `lax.switch`
      under vmap becomes a select that runs the linearisation for every lane anyway.
    """

    rtol: float
    atol: float
    linearise: Callable = eqx.field(static=True)
    norm: Callable[[PyTree], Array] = optx.max_norm
    max_halvings: int = 12
    chord: bool = eqx.field(static=True, default=False)
    reuse_theta: float = 0.25
    axis_name: str | None = eqx.field(static=True, default=None)
    stall: float = 1e-10

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        del fn, aux_struct, tags
        inf = jnp.array(jnp.inf, dtype=y.dtype)
        options = options or {}
        if options.get("op0") is not None:
            op = options["op0"]
            reuse = jnp.asarray(options["reuse0"], bool) & self.chord
        else:
            op_struct = jax.eval_shape(lambda: self.linearise(y, args)[1])
            op = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), op_struct)
            reuse = jnp.array(False)
        F = jnp.zeros(f_struct.shape, f_struct.dtype)
        return _DampedNewtonState(
            step=jnp.array(0),
            diffsize=inf,
            lam=jnp.array(1.0),
            fnorm=inf,
            result=optx.RESULTS.successful,
            op=op,
            reuse=reuse,
            F=F,
            F_valid=jnp.array(False),
            dnext=jnp.zeros_like(y),
        )

    def step(self, fn, y, args, options, state, tags):
        """One damped Newton step (optimistix's root-finder protocol).

        Long by design: one traced step in which the chord test, the damped line search
        and the stall test share their intermediate values."""
        del options, tags
        if self.chord:
            # a chord step needs the residual only, and the last trial often has it
            chord = state.reuse
            branch = jnp.where(chord, jnp.where(state.F_valid, 0, 1), 2)
            if self.axis_name is not None:
                # under vmap (axis `axis_name`): one branch for the whole batch, the
                # costliest one a lane still iterating needs. (A per-lane index would turn
                # the switch into a select that runs every branch, the linearisation
                # included.) A lane that wanted a chord step and gets fresh factors takes
                # a full, damped Newton step.
                branch = jax.lax.pmax(jnp.where(_finished(state), 0, branch), self.axis_name)
                chord = chord & (branch != 2)

            # a chord step at the last trial point has its correction already: the
            # monotonicity test solved op dy = F there (one block solve fewer a step)
            def fresh(F, op):
                return F, op, op.solve(F)

            F, op, dy = jax.lax.switch(
                branch,
                [
                    lambda: (state.F, state.op, state.dnext),
                    lambda: fresh(fn(y, args)[0], state.op),
                    lambda: fresh(*self.linearise(y, args)),
                ],
            )
        else:
            chord = jnp.array(False)
            F, op = self.linearise(y, args)
            dy = op.solve(F)
        w = 1.0 + jnp.abs(y)
        n0 = jnp.sqrt(jnp.mean((dy / w) ** 2))
        # a full step already at the termination level is taken without a test
        tiny = self.norm(dy / (self.atol + self.rtol * jnp.abs(y))) <= 1.0
        finite0 = jnp.all(jnp.isfinite(dy))

        # a chord step must contract by reuse_theta and is never damped: otherwise the
        # Jacobian is refreshed (the step is not taken). A full correction at the
        # rounding floor (below `stall`, see `stalled`) is not damped either: whatever the
        # test says, the iteration ends there, so halving it only cost residuals (up to
        # max_halvings + 1 of them, for a whole batch when one lane stalls)
        floor = self.norm(dy / (self.stall * (1.0 + jnp.abs(y)))) <= 1.0
        max_h = jnp.where(chord | floor, 0, self.max_halvings)

        def trial(lam):
            yt = y - lam * dy
            Ft, _ = fn(yt, args)
            dbar = op.solve(Ft)
            n1 = jnp.sqrt(jnp.mean((dbar / w) ** 2))
            thr = jnp.where(chord, self.reuse_theta, 1.0 - 0.25 * lam)
            ok = jnp.isfinite(n1) & ((n1 <= thr * n0) | (n1 < 1e-14))
            return ok, dbar, n1, Ft

        def cond(c):
            lam, ok, it = c[:3]
            return (~ok) & (it <= max_h)

        def body(c):
            lam, _, it = c[:3]
            ok, dbar, n1, Ft = trial(lam)
            return jnp.where(ok, lam, 0.5 * lam), ok, it + 1, dbar, n1, Ft

        lam0 = jnp.array(1.0, dtype=y.dtype)
        lam, ok, it, dbar, n1, Ft = jax.lax.while_loop(
            cond,
            body,
            (
                lam0,
                tiny,
                jnp.array(0),
                jnp.full_like(y, jnp.inf),
                jnp.array(jnp.inf, dtype=y.dtype),
                jnp.zeros_like(F),
            ),
        )
        ok = ok & finite0
        refresh = chord & ~ok  # a chord step that failed: linearise at y next
        # rounding floor: a full Newton correction below `stall` relative is noise (the
        # residual's rounding error through J^-1), where the monotonicity test compares
        # noise with noise and may fail or accept only tiny steps; the iterate is then
        # as accurate as the arithmetic allows and the iteration ends as converged (a
        # tolerance below the floor, e.g. 1e-12 on a 16 x 64 mesh, would otherwise end
        # in `line_search_failed` or run to max_steps)
        stalled = ~chord & finite0 & ((~ok) | (lam < 1.0)) & floor
        lam = jnp.where(ok, lam, 0.0)
        new_y = y - lam * dy
        scale = self.atol + self.rtol * jnp.abs(new_y)
        diffsize = jnp.where(lam == 1.0, self.norm(dy / scale), jnp.inf)
        diffsize = jnp.where(stalled, 0.0, diffsize)
        ok = ok | stalled
        # simplified Newton: after a full step the monotonicity test's correction dbar =
        # J^-1 F(y - dy) (old Jacobian) is the next correction to within O(|dy| |dbar|);
        # once it is at the termination level, take it and stop without linearising again
        # (one linearisation fewer per solve)
        dsize = self.norm(dbar / scale)
        simplified = ok & (lam == 1.0) & (it > 0) & jnp.all(jnp.isfinite(dbar)) & (dsize <= 1.0)
        new_y = jnp.where(simplified, new_y - dbar, new_y)
        diffsize = jnp.where(simplified, dsize, diffsize)
        result = optx.RESULTS.where(
            ok | refresh, optx.RESULTS.successful, optx.RESULTS.nonlinear_divergence
        )
        reuse = self.chord & ok & (lam == 1.0) & (it > 0) & (n1 <= self.reuse_theta * n0)
        # the accepted trial point is the new iterate: its residual is known
        F_valid = ok & (it > 0) & ~simplified & ~stalled
        new_state = _DampedNewtonState(
            step=state.step + 1,
            diffsize=diffsize,
            lam=jnp.where(refresh, 1.0, lam),
            fnorm=self.norm(F),
            result=result,
            op=op,
            reuse=reuse,
            F=Ft,
            F_valid=F_valid,
            dnext=dbar,
        )
        return new_y, new_state, None

    def terminate(self, fn, y, args, options, state, tags):
        del fn, y, args, options, tags
        return _finished(state), state.result

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        return y, aux, {"lam": state.lam, "diffsize": state.diffsize}


def _finished(state: _DampedNewtonState):
    """Converged (the last full correction at the termination level) or failed."""
    converged = (state.step > 0) & (state.diffsize <= 1.0)
    return converged | (state.result != optx.RESULTS.successful)


def last_factor(sol):
    """The factored Jacobian of the last Newton step of a `newton_solve` solution (at the
    iterate before the root, so within the last correction of J at the root)."""
    return sol.state.op


def newton_solve(
    residual: Callable,
    linearise: Callable,
    y0,
    args,
    *,
    rtol: float,
    atol: float,
    max_steps: int,
    chord: bool = False,
    op0=None,
    reuse0=False,
    axis_name: str | None = None,
) -> Any:
    """Run `DampedNewton` through `optimistix.root_find` (throw=False) and attach the
    implicit-function-theorem derivative of the root.

    The derivative is dy = -J^-1 (dF/dargs . dargs) with the *structured* Jacobian J of
    `linearise` (per-segment flow derivatives), not optimistix's `ImplicitAdjoint`: that
    one materialises J by forward-mode differentiation of the whole residual (one tangent
    per unknown through every segment), which made one gradient cost ~5x a warm solve
    (measured: 0.21 s against 0.043 s, 16 x 128 mesh) and compiled slowly. The rule is a
    `jax.custom_jvp` that is linear in the tangents, so `jax.jacfwd`, `jax.grad` (JAX
    transposes the linear solve) and `vmap` all work; the Newton iterations themselves are
    never differentiated.

    `chord`: Jacobian reuse (see `DampedNewton`); `op0`, `reuse0`: factors to start with
    and whether to use them (e.g. a warm start's last Jacobian); `axis_name`: the vmap
    axis of a batched solve (one chord/linearise choice for the batch).
    """
    solver = DampedNewton(
        rtol=rtol, atol=atol, linearise=linearise, chord=chord, axis_name=axis_name
    )
    options = None if op0 is None else {"op0": jax.lax.stop_gradient(op0), "reuse0": reuse0}
    sol = optx.root_find(
        residual,
        solver,
        jax.lax.stop_gradient(y0),
        jax.lax.stop_gradient(args),
        options=options,
        max_steps=max_steps,
        throw=False,
    )
    value = _implicit_root(residual, linearise, jax.lax.stop_gradient(sol.value), args)
    return eqx.tree_at(lambda s: s.value, sol, value)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _implicit_root(residual, linearise, root, args):
    del residual, linearise, args
    return root


@_implicit_root.defjvp
def _implicit_root_jvp(residual, linearise, primals, tangents):
    # `root` enters stop-gradiented: its tangent is zero and only `args` carries one.
    root, args = primals
    _, t_args = tangents
    _, op = linearise(root, args)
    _, dF = jax.jvp(lambda a: residual(root, a), (args,), (t_args,))
    return root, -op.solve(dF)
