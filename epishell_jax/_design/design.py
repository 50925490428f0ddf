"""`design`: gradient-based inverse design of scenes from a wanted steady shape.

The loss is 0.5 |r(p)|^2 of a residual vector r between the steady state of the scene
with parameters p and a target. Derivatives dr/dp are exact derivatives of the discrete
steady state (implicit function theorem through the Newton solve, `_newton.newton_solve`).
Every iterate is solved concretely first, warm-started from the previous iterate's
solution (mesh refinement allowed there), and then differentiated with that solution as
`guess=` (same mesh, Newton converges in one step).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._model.scene import NUMERIC_FIELDS, Scene
from .._results import SolverError
from .._steady.solve import solve_steady
from .._steady.state import SteadyState
from .result import DesignResult
from .targets import check_target, residual_fn

_NOT_DESIGNABLE = ("width", "eta_b", "eta_cb", "eta_V")


@dataclasses.dataclass(frozen=True)
class LevenbergMarquardt:
    """Levenberg-Marquardt (Gauss-Newton with Marquardt's scaled damping) on the residual.

    The Jacobian dr/dp comes from `jax.jacfwd` (one implicit tangent per parameter, all
    sharing one structured linearisation). `damping` is the initial mu of
    (J^T J + mu diag J^T J) dp = -J^T r; it is divided by `decrease` after an accepted step
    and multiplied by `increase` after a rejected one (a higher loss, or a trial scene
    whose solve fails or which is invalid, e.g. la > 1).
    """

    damping: float = 1e-3
    increase: float = 10.0
    decrease: float = 3.0

    def __post_init__(self):
        if not (self.damping > 0 and math.isfinite(self.damping)):
            raise ValueError(f"LevenbergMarquardt.damping must be > 0, got {self.damping!r}")
        if not self.increase > 1 or not self.decrease > 1:
            raise ValueError("LevenbergMarquardt.increase and .decrease must be > 1")


# ---------------------------------------------------------------------------------------
# validation


def _expand(scene: Scene, params: Sequence[str]) -> tuple[tuple[str, ...], np.ndarray]:
    if isinstance(params, str) or not isinstance(params, Sequence) or len(params) == 0:
        raise ValueError(
            f"params must be a non-empty sequence of Scene field names, got {params!r}"
        )
    if len(set(params)) != len(params):
        raise ValueError(f"params has duplicates: {params!r}")
    names, p0 = [], []
    for name in params:
        if name == "coefficients":
            if scene.coefficients is None:
                raise ValueError("params: 'coefficients' needs profile='sigmoids'")
            c = np.asarray(scene.coefficients, dtype=float)
            names += [f"coefficients[{k}]" for k in range(c.size)]
            p0 += list(c)
            continue
        if name not in NUMERIC_FIELDS or name in _NOT_DESIGNABLE:
            ok = [f for f in NUMERIC_FIELDS if f not in _NOT_DESIGNABLE] + ["coefficients"]
            raise ValueError(f"params: {name!r} is not a designable Scene field ({ok})")
        if name == "la" and scene.kind.profile == "step" and not scene.kind.split:
            raise ValueError(
                "params: 'la' cannot vary from la = 1 with a step profile "
                "(la < 1 splits the interval: another kind of scene)"
            )
        names.append(name)
        p0.append(float(getattr(scene, name)))
    return tuple(names), np.asarray(p0)


# ---------------------------------------------------------------------------------------
# the iteration


def _with(scene: Scene, names, p) -> Scene:
    changes: dict[str, Any] = {}
    coef = []
    for n, v in zip(names, p, strict=True):
        if n.startswith("coefficients["):
            coef.append(v)
        else:
            changes[n] = v
    if coef:
        changes["coefficients"] = (
            jnp.stack(coef) if isinstance(coef[0], jax.Array) else np.asarray(coef)
        )
    return scene.replace(**changes)


def design(
    scene: Scene,
    target: dict | tuple | SteadyState | None,
    params: Sequence[str],
    *,
    loss: Literal["squares"] | Callable[[SteadyState], Any] = "squares",
    optimizer: LevenbergMarquardt | Literal["levenberg-marquardt"] = "levenberg-marquardt",
    steps: int = 50,
    rtol: float = 1e-9,
    xtol: float = 1e-10,
    ftol: float = 0.0,
    n_points: int = 64,
    guess: SteadyState | None = None,
    solve_options: dict | None = None,
    progress: bool = True,
) -> DesignResult:
    """Find the parameters `params` of `scene` whose steady state matches `target`.

    **Arguments:**

    - `scene`: the starting scene (single, not batched); its values of `params` start the
      iteration.
    - `target`: a dict {observable: value} over `OBSERVABLES` (residual: the differences),
      a target meridian `(x, z)` (two 1-D arrays from the south to the north pole), or a
      `SteadyState` (its meridian). Meridians are compared at `n_points` equal normalised
      arclengths s / L (`meridian_at`), a parametrisation-free distance.
    - `params`: Scene field names to vary (la, the activities, K, lc, and "coefficients"
      for all coefficients of a "sigmoids" profile).
    - `loss`: "squares" (0.5 |r|^2 of the target residual) or a function
      `state -> residual vector` (then `target=None`); the loss is 0.5 |r|^2.
    - `optimizer`: a `LevenbergMarquardt` (default settings by name).
    - `steps`: the most iterations; `xtol`: stop when |dp| <= xtol (1 + |p|) (each
      component); `ftol`: stop when the loss <= ftol.
    - `rtol`: `solve_steady` tolerance of every iterate (its Newton tolerance is
      `newton_tolerance(rtol)`: clip(1e-3 rtol, 1e-12, 1e-9)).
    - `guess`: a solution of `scene` to start from (else solved from the sphere).
    - `solve_options`: more keyword arguments of the concrete solves (`segments`,
      `steps`, `max_steps_per_segment`, `eps`, `max_newton_steps`), e.g. a starting mesh
      fine enough for `rtol` so that refinement compiles no intermediate kernels.
    - `progress`: show a tqdm progress bar.

    **Returns:** a `DesignResult` (final scene, state, parameters and the history).

    Long by design: every argument is validated before anything is compiled (a bad input
    fails in milliseconds), then one Levenberg-Marquardt loop; each part is a few lines
    in order.
    """
    if not isinstance(scene, Scene) or scene.batched:
        raise ValueError("scene must be a single (not batched) epishell_jax.Scene")
    if isinstance(optimizer, str):
        table = {"levenberg-marquardt": LevenbergMarquardt}
        if optimizer not in table:
            raise ValueError(
                f"optimizer must be one of {tuple(table)} or an optimizer object, got {optimizer!r}"
            )
        optimizer = table[optimizer]()
    if not isinstance(optimizer, LevenbergMarquardt):
        raise ValueError(f"optimizer must be a LevenbergMarquardt, got {optimizer!r}")
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if not isinstance(n_points, int) or n_points < 3:
        raise ValueError(f"n_points must be an integer >= 3, got {n_points!r}")
    for name, v in (("xtol", xtol), ("ftol", ftol)):
        if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    opts = dict(solve_options or {})
    allowed = ("segments", "steps", "max_steps_per_segment", "eps", "max_newton_steps")
    bad = [k for k in opts if k not in allowed]
    if bad:
        raise ValueError(f"solve_options: unknown {bad} (allowed: {allowed})")
    if guess is not None and (not isinstance(guess, SteadyState) or guess.batched):
        raise ValueError("guess must be a single SteadyState")
    # the structure must not depend on traced values
    scene = scene.replace(nematic=scene.kind.nematic)
    names, p = _expand(scene, params)
    check_target(scene, target, loss, n_points)
    residual = residual_fn(target, loss, n_points)[0]

    def solve(pv, g):
        # from a previous solution: its (refined) mesh, not the starting one
        o = opts if g is None else {k: v for k, v in opts.items() if k not in ("segments", "steps")}
        return solve_steady(_with(scene, names, pv), rtol=rtol, guess=g, **o)

    # the mesh of a traced solve is the guess's: only eps (part of the mesh) and the Newton
    # cap carry over
    traced_opts = {k: v for k, v in opts.items() if k in ("eps", "max_newton_steps")}

    def linear(pv, g):
        """(r, J) at pv: forward mode, one implicit tangent per parameter."""

        def r_of(q):
            st = solve_steady(
                _with(scene, names, [q[i] for i in range(len(names))]),
                rtol=rtol,
                guess=g,
                **traced_opts,
            )
            r = residual(st)
            return r, r

        J, r = jax.jacfwd(r_of, has_aux=True)(jnp.asarray(pv))
        return np.asarray(r), np.asarray(J)

    state = guess if guess is not None else solve(p, None)
    hist = {"loss": [], "params": [], "grad_norm": [], "accepted": []}
    r, J = linear(p, state)
    f = 0.5 * float(r @ r)
    g = J.T @ r
    hist["loss"].append(f), hist["params"].append(p.copy())
    hist["grad_norm"].append(float(np.linalg.norm(g))), hist["accepted"].append(True)

    bar = None
    if progress:
        bar = tqdm(total=steps, desc="design", leave=False)
    converged, message = False, f"no convergence in {steps} steps"
    mu = optimizer.damping
    try:
        for _ in range(steps):
            if f <= ftol:
                converged, message = True, "loss <= ftol"
                break
            A = J.T @ J
            dp = np.linalg.solve(A + mu * np.diag(np.maximum(np.diag(A), 1e-300)), -g)
            trial, ok = p + dp, False
            try:
                st = solve(trial, state)
                ok = bool(st.success)
            except (SolverError, ValueError):
                ok = False
            if ok:
                rt, Jt = linear(trial, st)
                ft = 0.5 * float(rt @ rt)
                ok = math.isfinite(ft) and ft <= f
            if ok:
                small = np.all(np.abs(dp) <= xtol * (1.0 + np.abs(p)))
                p, state, r, J, f = trial, st, rt, Jt, ft
                g = J.T @ r
                mu = max(mu / optimizer.decrease, 1e-12)
            else:
                small = False
                mu *= optimizer.increase
            hist["loss"].append(f), hist["params"].append(p.copy())
            hist["grad_norm"].append(float(np.linalg.norm(g))), hist["accepted"].append(ok)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{f:.3e}", grad=f"{np.linalg.norm(g):.2e}")
            if small:
                converged, message = True, "step <= xtol"
                break
            if mu > 1e12:
                message = "damping exhausted (no descent step)"
                break
    finally:
        if bar is not None:
            bar.close()
    history = {k: np.asarray(val) for k, val in hist.items()}
    final = _with(scene, names, p)
    return DesignResult(
        scene=final,
        state=state,
        params=p,
        names=names,
        history=history,
        converged=converged,
        message=message,
    )
