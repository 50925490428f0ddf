"""`solve_steady`: steady shapes by multiple shooting with damped Newton and error control."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._discretisation.mesh import MultipleShooting
from .._discretisation.segment_rule import MAX_SEGMENTS, segments_for_shape
from .._discretisation.shooting import ShootingProblem
from .._distributed.chunks import check_chunk_size
from .._distributed.client import check_client
from .._distributed.steady import solve_chunked
from .._model.equations import Layout
from .._model.scene import ACTIVITY_FIELDS, Scene
from .._options import positive, positive_int
from .._results import RESULTS, SolverError
from .._solver.newton import newton_tolerance
from .defaults import EXTRAP_ORDER, default_density, default_segments, default_steps
from .guesses import guess_vector
from .kernel import mesh_arrays, result_item, run_kernel
from .state import SteadyState, assemble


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
    client=None,
    chunk_size: int | None = None,
) -> SteadyState:
    """Steady shape of `scene` by multiple shooting and damped Newton.

    **Arguments:**

    - `scene`: a `Scene`, or a stacked batch (`stack_scenes`), solved as one compiled
      computation (on a CPU the lanes one after the other, on a GPU vmapped) where
      failed lanes are marked by their result code (never raised).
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
    - `client`: a `dask.distributed.Client` (stacked batches only): the lanes are cut
      into chunks of `chunk_size` lanes (default: four chunks per worker thread, at most
      16), each solved as one batch on a worker, and joined in order into one
      batched `SteadyState` on the finest mesh any chunk needed (the chunks on coarser
      meshes are solved again on it; a chunk's refinement can stop short of where the
      whole batch's would go, so the mesh can be coarser than the whole batch's).
      `chunk_size` without a client runs the chunks one after the other in this
      process. On the same mesh equal to the unchunked batch to Newton's convergence,
      except for smooth profiles, whose node density follows each chunk's mean la.

    Under tracing (e.g. `jax.grad`) no refinement happens: pass `guess=` a solution
    from a concrete solve so that its (adequate) mesh is reused; `error_estimate` is then
    NaN (not computed: check the guess's), and the values are the RK4 solution's (no
    extrapolation: they differ from a concrete solve's by about its error estimate).

    **Returns:** a `SteadyState`.

    Long by design: every argument is validated before anything is compiled, then the
    mesh is chosen and refined in one loop; each part is a few lines in order.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be an epishell_jax.Scene, got {type(scene).__name__}")
    positive("rtol", rtol)
    positive("eps", eps)
    positive_int("max_newton_steps", max_newton_steps)
    if not (isinstance(extrapolate, bool | np.bool_) or extrapolate == "full"):
        raise ValueError(f'extrapolate must be True, False or "full", got {extrapolate!r}')
    check_client(client)
    check_chunk_size(chunk_size)
    chunked = client is not None or chunk_size is not None
    if chunked and not scene.batched:
        raise ValueError("client, chunk_size: only for a stacked batch of scenes (stack_scenes)")
    kind = scene.kind
    batch = scene.batch_size
    traced = scene.is_traced()
    if chunked and traced:
        raise ValueError("client, chunk_size: not under tracing (jax.grad, jit)")
    if chunked and guess is not None:
        if not isinstance(guess, SteadyState) or guess.kind != scene.kind:
            raise ValueError("guess must be a SteadyState of the scene's kind")
        if guess.batched and len(guess) != scene.batch_size:
            raise ValueError(f"guess: {len(guess)} lanes for a batch of {scene.batch_size}")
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
            else default_segments(kind, sv_np)
            if sv_np is not None
            else 16
        )
    if steps is None:
        steps = (
            guess.mesh.steps
            if guess is not None
            else min(
                default_steps(kind, sv_np, segments, rtol, bool(extrapolate)),
                max_steps_per_segment,
            )
            if sv_np is not None
            else 16
        )
    # the settings a chunk or the nematic pre-solve starts from: this batch's mesh
    same = dict(
        rtol=rtol,
        segments=segments,
        steps=steps,
        eps=eps,
        max_newton_steps=max_newton_steps,
        max_steps_per_segment=max_steps_per_segment,
        extrapolate=extrapolate,
    )
    if chunked:
        return solve_chunked(scene, guess, same, client=client, chunk_size=chunk_size)
    mcfg = MultipleShooting(segments=segments, steps=steps, eps=eps)
    newton_tol = newton_tolerance(rtol)
    if traced and guess is None:
        raise ValueError("solve_steady under tracing needs guess= (a concrete solution)")
    # under tracing the node density is the guess's (its mesh is reused, so z matches)
    density = default_density(
        kind, sv_np if not traced else np.asarray(jax.lax.stop_gradient(guess.scene.values()))
    )
    cur_guess = guess
    if guess is None and kind.nematic and not traced and has_activity(scene):
        # Newton from a crude q falls onto q = 0 or q = -1 or diverges: solve the nematic
        # field on the undeformed sphere first (same kind, same compiled kernel).
        quiet = {
            f: np.zeros_like(np.asarray(getattr(scene, f), dtype=float)) for f in ACTIVITY_FIELDS
        }
        pre = solve_steady(scene.replace(**quiet, nematic=True), throw=False, **same)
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
    state = assemble(out, scene, kind, mcfg, mesh, batch)
    if not traced:
        # `ok` and `err` (numpy) are the last kernel call's
        bad_tol = ok & (err > rtol)
        if np.any(bad_tol):
            # per lane (RESULTS.where takes a scalar predicate only)
            res = result_item(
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
        z0 = guess_vector(
            prob,
            mesh,
            mcfg,
            sv_np if sv_np is not None else np.asarray(jax.lax.stop_gradient(guess.scene.values())),
            guess,
            batch,
        )
        out = run_kernel(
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
        order = EXTRAP_ORDER if extrapolate else 4.0
        shortfall = float(np.max((err[need] / rtol) ** (1.0 / order))) * 1.3
        grow = 2 ** max(1, math.ceil(math.log2(shortfall)))
        new_steps = min(max_steps_per_segment, mcfg.steps * grow)
        guess = assemble(out, scene, kind, mcfg, mesh, batch)
        mcfg = MultipleShooting(segments=mcfg.segments, steps=new_steps, eps=mcfg.eps)


def has_activity(scene: Scene) -> bool:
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
    newton_tol = newton_tolerance(rtol)
    sv = scene.values()
    mesh = mcfg.build(
        kind.split, default_density(kind, np.asarray(sv)), fine_poles=kind.nematic, nodes=nodes
    )
    out = run_kernel(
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
    state = assemble(out, scene, kind, mcfg, mesh, None)
    if bool(state.success) and float(state.error_estimate) > rtol:
        state = eqx.tree_at(
            lambda s: s.result, state, RESULTS.where(True, RESULTS.tolerance_not_met, state.result)
        )
    return state
