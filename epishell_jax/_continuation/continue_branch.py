"""`continue_branch`: one solution branch from the sphere, through folds, to an event."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .._model.scene import _NEMATIC_FIELDS, ACTIVITY_FIELDS, Scene
from .._options import UNSET, merge
from .._results import SolverError
from .._stability.along import check_stability_request, with_stability
from .._steady.defaults import default_segments
from .branch import Branch, empty_branch, rows_to_branch
from .driver import Driver, tqdm_progress
from .options import ContinuationOptions, Options

#: the parameters a branch can be continued in
CONTROL_PARAMS = (*ACTIVITY_FIELDS, "K", "lc")


def check_options(scene: Scene, param: str, to) -> float:
    """Validate what the options cannot check alone (before anything compiles); returns
    the start value of the control parameter (a single one, or the common one of a
    batch)."""
    if param not in CONTROL_PARAMS:
        raise ValueError(f"param must be one of {CONTROL_PARAMS}, got {param!r}")
    if (
        isinstance(to, bool)
        or not isinstance(to, int | float | np.floating)
        or not math.isfinite(to)
    ):
        raise ValueError(f"to must be a finite number, got {to!r}")
    start = np.asarray(getattr(scene, param), dtype=float)
    if start.size > 1 and not np.all(start == start.flat[0]):
        raise ValueError(f"the lanes of a diagram must start from one value of {param}")
    start = float(start.flat[0])
    if to == start:
        raise ValueError(f"to must differ from the start value {param} = {start}")
    if param in ("K", "lc") and to <= 0:
        raise ValueError(f"to: {param} must stay > 0, got {to}")
    return start


def make_options(scene: Scene, param: str, to, copts: ContinuationOptions) -> Options:
    """The driver's `Options` (one place for `continue_branch` and `phase_diagram`)."""
    check_options(scene, param, to)
    fields = {f.name: getattr(copts, f.name) for f in dataclasses.fields(copts)}
    adapt = copts.segments is None
    if adapt:
        fields["segments"] = default_segments(scene.kind, np.asarray(scene.values()))
    for k in ("ds", "ds_min", "ds_max", "neck_stop", "rtol", "eps"):
        fields[k] = float(fields[k])
    fields["extrapolate"] = bool(fields["extrapolate"])
    return Options(param=param, to=float(to), adapt_segments=adapt, **fields)


def continuation_scene(scene: Scene, param: str) -> Scene:
    """The scene with the terms the whole branch needs (a nematic field for a nematic
    control parameter even where it starts at zero)."""
    if param in _NEMATIC_FIELDS and not scene.kind.nematic:
        return scene.replace(nematic=True)
    return scene


def continue_branch(
    scene: Scene,
    param: str,
    to: float,
    *,
    options: ContinuationOptions | None = None,
    ds: float = UNSET,
    ds_min: float = UNSET,
    ds_max: float = UNSET,
    max_steps: int = UNSET,
    neck_stop: float = UNSET,
    rtol: float = UNSET,
    segments: int | None = UNSET,
    eps: float = UNSET,
    max_steps_per_segment: int = UNSET,
    extrapolate: bool = UNSET,
    max_folds: int | None = UNSET,
    stability: bool = False,
    progress: bool = False,
    callback=None,
    throw: bool = True,
) -> Branch:
    """Follow the branch of steady states from `scene` as `param` goes towards `to`.

    Natural-parameter steps first; once |d param / d arclength| < 1/2 pseudo-arclength
    steps with the tangent from the null space of the Jacobian, so the branch is followed
    through folds and loops. The step length adapts (halved on a failed corrector, grown
    by 1.5 after an easy one; the tangent may turn by at most ~25 degrees per step).

    **Arguments:**

    - `scene`: a single `Scene` at the start of the branch (usually the sphere, param = 0).
    - `param`: an activity field (`zeta`, `zeta_c`, `zeta_n`, `zeta_cn` or a background),
      or `K`, `lc`.
    - `to`: the end value of `param`.
    - `options`: a `ContinuationOptions` (every field below, and the corrector's
      `natural_threshold`, `max_iter`, `grow`, `cos_min`, `max_search`); the keywords
      below override its fields (defaults: those of `ContinuationOptions()`).
    - `ds`, `ds_min`, `ds_max`: initial, smallest and largest step, in the arclength
      |du|^2 = dparam^2 + mean(dz^2) over the N shooting unknowns z (so ~ the parameter
      step while the branch is a graph over it).
    - `max_steps`: most accepted steps. `neck_stop`: neck radius that ends the branch.
    - `rtol`: error-estimate target of every point (the mesh is refined to meet it).
    - `segments`: shooting segments. Default (None): 16 (more for a short nematic
      coherence length), doubled along the branch whenever an accepted shape needs
      them, segment length l against the smaller radius of curvature R kept below ~3
      (`_segment_rule`), or when the corrector fails again and again at small steps (its
      sign of too long segments); every live lane then moves to the new count at its
      last accepted point. An integer: that many, fixed along the branch (an expert
      override; a branch whose steps are mostly rejected by the corrector at small ds
      warns).
    - `max_folds`: None (the default) or the number of folds after which the branch
      ends (stop reason "max_folds").
    - `extrapolate`: every row is the Richardson extrapolation of its point (from the
      RK4 flows at steps h and h/2; order ~5-6 instead of 4), its error estimate the
      extrapolation's own (from a third level, h/4); the branch is followed on the RK4
      discretisation, and branches start at 8 RK4 steps a segment instead of 32 (16 for
      nematic kinds). `False`: RK4 rows and estimates.
    - `stability`: also the linear stability of every row (`es.stability` of its state,
      default resolution): `Branch.n_unstable` and `Branch.leading_rate`. Smooth
      profiles only (those the dynamics takes).
    - `progress`: a progress bar (accepted steps) on stderr.
    - `callback(driver)`: called after every iteration of the corrector's kernel (as in
      `phase_diagram`; `driver.lanes[0].rows` holds the rows accepted so far).
    - `throw`: raise `SolverError` if not a single point could be computed; with
      `throw=False` such a branch comes back empty (0 rows), its `stop_reason` says why.

    **Returns:** a `Branch`; `stop_reason` in {"reached", "neck", "self_contact",
    "newton_failed", "max_steps"}; `events` lists folds (non-terminal) and the terminal
    event, each at its located control value.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be an epishell_jax.Scene, got {type(scene).__name__}")
    if scene.batched:
        raise ValueError("scene: continue_branch takes one scene; use phase_diagram for batches")
    copts = merge(
        ContinuationOptions,
        options,
        ds=ds,
        ds_min=ds_min,
        ds_max=ds_max,
        max_steps=max_steps,
        neck_stop=neck_stop,
        rtol=rtol,
        segments=segments,
        eps=eps,
        max_steps_per_segment=max_steps_per_segment,
        extrapolate=extrapolate,
        max_folds=max_folds,
    )
    if callback is not None and not callable(callback):
        raise ValueError(f"callback must be callable, got {type(callback).__name__}")
    opts = make_options(scene, param, to, copts)
    check_stability_request(scene, stability)
    scene = continuation_scene(scene, param)
    drv = Driver([scene], opts)
    drv.run(
        progress=tqdm_progress(opts.max_steps, f"branch {param}") if progress else None,
        callback=callback,
    )
    branch = lane_branch(drv, 0, scene, throw)
    return with_stability(branch) if stability and len(branch) else branch


def lane_branch(drv: Driver, b: int, scene: Scene, throw: bool) -> Branch:
    lane = drv.lanes[b]
    o = drv.opts
    if not lane.rows:
        if throw:
            raise SolverError(f"continue_branch: no point of the branch converged ({lane.stop})")
        return empty_branch(
            scene, o.param, lane.stop, drv.kind, drv.segments, o.eps, o.rtol, o.extrapolate
        )
    rejected = lane.rejected.get("corrector", 0)
    if (
        lane.stop in ("max_steps", "newton_failed")
        and lane.ds < 0.05 * o.ds_max
        and rejected >= max(10, len(lane.rows) // 4)
    ):
        warnings.warn(
            f"continue_branch: {rejected} corrector failures in {len(lane.rows)} steps, "
            f"ds down to {lane.ds:.1e}: the {drv.segments} shooting segments are probably "
            "too long for this shape (e.g. a long thin tube); retry with segments=None "
            "(adapted) or more segments",
            RuntimeWarning,
            stacklevel=3,
        )
    return rows_to_branch(
        lane.rows,
        scene,
        o.param,
        lane.stop,
        lane.events,
        drv.kind,
        drv.segments,
        o.eps,
        o.rtol,
        o.extrapolate,
    )
