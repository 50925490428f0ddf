"""`fold_line`: a fold of a branch continued in a second parameter.

At a fold of a branch R(z; p) = 0 (z the shooting unknowns, p the control) the Jacobian
J = dR/dz is singular. Its fold line is the curve of points X = (z, p, q) where R = 0 and
J is singular, q a second Scene field (e.g. la); each point is one Newton solve of the
fold system (`fold_system`: the test function, its derivative, the corrector).

The curve is followed by pseudo-arclength steps (the norm of the branches, with q
weighted like p), so it is not bound to be a graph over q: where it turns back in q (two
folds of the branch meet and vanish, a cusp of the diagram) the line stops with
`stop_reason` "turned" and an `Event(kind="turn")`. The shooting mesh is the fold row's
for the whole line (the points carry its RK4 error, ~1e-6 relative at the defaults).
The steps are predicted on the parabola through the last two points (`_curvature`).
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import jax.numpy as jnp
import numpy as np

from .._config import usable_cores
from .._discretisation.mesh import MultipleShooting
from .._discretisation.shooting import ShootingProblem
from .._model import equations as eq
from .._model.equations import Layout
from .._model.scene import Scene
from .._options import positive, positive_int
from .._results import SolverError
from .._solver.newton import newton_tolerance
from .._steady.defaults import default_density
from .._steady.kernel import mesh_arrays
from . import fold_system
from .branch import Branch, Event
from .corrector import weights
from .fold_line_result import FoldLine

#: a progress bar shared by concurrent lines is updated under this lock
_BAR_LOCK = threading.Lock()
#: scene fields a fold can be continued in (numeric, not the kind's switches)
ALONG_FIELDS = tuple(f for f in eq.IDX if f not in ("eta_b", "eta_cb", "eta_V"))


def fold_line(
    branch: Branch | Sequence[Branch],
    fold: int | Sequence[int] = 0,
    along: str = "la",
    to: float | Sequence[float] | None = None,
    *,
    ds: float = 0.1,
    ds_min: float = 1e-5,
    ds_max: float = 0.5,
    max_steps: int = 200,
    newton_tol: float | None = None,
    progress: bool = False,
    throw: bool = True,
) -> FoldLine | list[FoldLine]:
    """Continue fold number `fold` of `branch` in a second parameter.

    **Arguments:**

    - `branch`: a `Branch` (`continue_branch`, or a lane of `phase_diagram`) with at
      least `fold + 1` located folds.
    - `fold`: which fold (0: the first along the branch).
    - `along`: the second parameter, a numeric Scene field other than the branch's
      control (`la`, an activity, `K`, `lc`, `width`).
    - `to`: the end value of `along`; it must keep the scene's kind (for `la` with a
      step profile: 0 < to < 1).
    - `ds`, `ds_min`, `ds_max`: initial, smallest and largest step in the arclength of
      (z, control, along) (|dz|^2 / N + dcontrol^2 + dalong^2).
    - `max_steps`: most points. `newton_tol`: the corrector's tolerance on the largest
      relative change of the unknowns; by default the branches' own for the branch's
      rtol (`newton_tolerance`: 1e-9 at rtol 1e-6, three digits below the RK4 error
      the line's points carry), so a line is as accurate as the branches it replaces.
    - `progress`: a progress bar (tqdm) on stderr.
    - `throw`: raise `SolverError` if the first point does not converge (else return
      a line with `stop_reason` "newton_failed" and no points).

    **Several lines at once:** `branch`, `fold` and `to` may each be a list or tuple
    (of one length; a single value serves every line), e.g. `to=[0.4, 0.7]` for both
    directions from one fold, or `branch=[b1, b2]` for the folds of two activity
    profiles. Every line is checked before any is computed; they run concurrently, one
    thread a line up to the number of CPU cores (a line's Newton steps are compiled
    kernels that release Python's lock), so on a multi-core CPU the lines take about as
    long as the longest one.

    **Returns:** a `FoldLine`; its first point is the fold of `branch` (converged on the
    fold row's mesh), its last one at `along = to` when `stop_reason` is "reached". For
    several lines, a list of them in their order.
    """
    batched = any(isinstance(a, list | tuple) for a in (branch, fold, to))
    starts = _starts(branch, fold, to)
    checked = [_check(b, f, along, t) for b, f, t in starts]
    for name, v in (("ds", ds), ("ds_min", ds_min), ("ds_max", ds_max)):
        positive(name, v)
    if not ds_min <= ds <= ds_max:
        raise ValueError(f"ds must lie in [ds_min, ds_max], got {ds} not in [{ds_min}, {ds_max}]")
    positive_int("max_steps", max_steps)
    if newton_tol is not None:
        positive("newton_tol", newton_tol)
        if not newton_tol < 1:
            raise ValueError(f"newton_tol must be below 1 (or None), got {newton_tol!r}")
    opts = dict(ds=ds, ds_min=ds_min, ds_max=ds_max, max_steps=max_steps, newton_tol=newton_tol)
    bar = _bar(progress, max_steps * len(starts), checked[0][1])
    jobs = [
        functools.partial(_trace, b, ev, a, t, bar=bar, throw=throw, **opts)
        for (b, _, _), (ev, a, t) in zip(starts, checked, strict=True)
    ]
    try:
        if not batched:
            return jobs[0]()
        with ThreadPoolExecutor(max_workers=min(len(jobs), usable_cores())) as pool:
            return list(pool.map(lambda job: job(), jobs))
    finally:
        if bar is not None:
            bar.close()


def _starts(branch, fold, to) -> list[tuple]:
    """(branch, fold, to) of every line: the sequences among the three zipped, a single
    value repeated."""
    given = {"branch": branch, "fold": fold, "to": to}
    lengths = {k: len(v) for k, v in given.items() if isinstance(v, list | tuple)}
    if not lengths:
        return [(branch, fold, to)]
    n = max(lengths.values())
    for k, m in lengths.items():
        if m == 0 or m != n:
            raise ValueError(f"{k}: {m} values where the other sequences give {n} lines")
    cols = [list(v) if k in lengths else [v] * n for k, v in given.items()]
    return list(zip(*cols, strict=True))


def _trace(branch, ev, along, to, *, ds, ds_min, ds_max, max_steps, newton_tol, bar, throw):
    """One fold line (the arguments checked)."""

    i = ev.row
    kind, param = branch.kind, branch.param
    if newton_tol is None:
        newton_tol = newton_tolerance(float(branch.rtol))
    segments, steps = int(branch.mesh_segments[i]), int(branch.mesh_steps[i])
    z, nodes = np.asarray(branch.z[i]), np.asarray(branch.nodes[i])
    z, nodes = z[np.isfinite(z)], nodes[np.isfinite(nodes)]
    scene = branch.scene_at(i)
    sv = np.asarray(scene.values())
    mcfg = MultipleShooting(segments=segments, steps=steps, eps=branch.eps)
    mesh = mcfg.build(kind.split, default_density(kind, sv), fine_poles=kind.nematic, nodes=nodes)
    mesh = {k: jnp.asarray(v) for k, v in mesh_arrays(mesh).items()}
    pidx, qidx = eq.IDX[param], eq.IDX[along]
    M = mcfg.total(kind.nematic, kind.split)
    kern = fold_system.kernel(kind, M, steps, pidx, qidx)
    N = len(z)
    Wb = weights(ShootingProblem(Layout(kind), M, steps))  # the branches' norm, on (z, p)
    W = np.append(Wb, 1.0)  # and `along` weighted like the control
    q0 = float(sv[qidx])
    svj = jnp.asarray(sv)

    def lin(X, tref, row, h, ref, gX, fresh):
        args = (X, tref, row, h, ref, gX, fresh)
        out = kern(*(jnp.asarray(a) for a in args), svj, mesh)
        return [np.asarray(a) for a in out]

    X = np.concatenate([z, [float(branch.control[i]), q0]])
    # the reference for the branch tangent's normalisation: the secant to the fold's far
    # point (the next row), which the tangent at the fold is close to
    tref = _secant(branch, i, N)
    tref = tref / math.sqrt(float(np.sum(Wb * tref * tref)))
    # the fold at q0: Newton on (R, g) in (z, p), q fixed
    sign = 1.0 if to > q0 else -1.0
    e_q = np.zeros(N + 2)
    e_q[N + 1] = 1.0
    X, tref, t, ok, _ = fold_system.correct(
        lin, X, tref, Wb, W, e_q, q0, sign * e_q, tol=newton_tol
    )
    if not ok:
        if throw:
            raise SolverError(f"fold_line: the fold of row {i} did not converge")
        return _result(branch, [], [], W, along, nodes, segments, steps, "newton_failed", (), N)

    points, tangents, events = [X], [t], []
    stop, h = "max_steps", float(ds)
    for _ in range(max_steps - 1):
        a = _curvature(points, t, W)
        X_pred = X + h * t + h * h * a
        landing = sign * (X_pred[N + 1] - to) >= 0  # this step would pass `to`
        if landing:  # the last point: at `along` = to, on the same parabola
            X_pred, h_land = _landing(X, t, a, to, N)
            row, level = e_q, to
        else:  # on the plane normal to the tangent, h from X
            row, level = W * t, float(W * t @ X + h)
        Xn, tn_ref, tn, ok, iters = fold_system.correct(
            lin, X_pred, tref, Wb, W, row, level, W * t, tol=newton_tol
        )
        if ok and not landing and sign * (Xn[N + 1] - to) > 0:
            # the corrected point went past `to` (the predictor did not): land instead
            landing = True
            X_pred, h_land = _landing(X, t, a, to, N)
            Xn, tn_ref, tn, ok, iters = fold_system.correct(
                lin, X_pred, tref, Wb, W, e_q, to, W * t, tol=newton_tol
            )
        if not ok:
            # a failed landing does not depend on h: step to half its length instead
            h = 0.5 * (min(h, h_land) if landing else h)
            if h < ds_min:
                stop = "newton_failed"
                break
            continue
        if tn[N + 1] * sign < 0 and not landing:
            # the line turns back in `along`: the turn lies near the vertex of the
            # parabola through the last three points' (s, along)
            events.append(Event("turn", _turn_value(points, Xn, N), len(points) - 1, True))
            points.append(Xn)
            tangents.append(tn)
            stop = "turned"
            break
        X, tref, t = Xn, tn_ref, tn
        points.append(X)
        tangents.append(t)
        if bar is not None:
            with _BAR_LOCK:
                bar.update(1)
        if landing:
            stop = "reached"
            break
        # <= 3 iterations (to newton_tol, from the tangent predictor; the confirming
        # iteration not counted) is easy: grow; 4-5 keep; more: shrink
        h = min(ds_max, 1.5 * h) if iters <= 3 else (h if iters <= 5 else max(ds_min, 0.7 * h))
    return _result(branch, points, tangents, W, along, nodes, segments, steps, stop, events, N)


def _curvature(points, t, W) -> np.ndarray:
    """The second-order term a of the predictor X + h t + h^2 a: the parabola through
    the last point X (tangent t) and the one before it, d back along the line (W-norm),
    X_prev = X - d t + d^2 a; zero at the first point. (From the tangent alone a
    point's first correction is ~ curvature h^2; with this term the bending lines of
    `benchmarks/stability.py` converge mostly in two Newton iterations, the nematic
    ones still in three.)"""
    if len(points) < 2:
        return np.zeros_like(t)
    X, X_prev = points[-1], points[-2]
    d = math.sqrt(float(np.sum(W * (X - X_prev) ** 2)))
    if not d > 0:
        return np.zeros_like(t)
    return (X_prev - X + d * t) / (d * d)


def _landing(X, t, a, to, N) -> tuple[np.ndarray, float]:
    """(the predictor's point X + h t + h^2 a at which `along`, component N + 1, equals
    `to`; h). h is the smallest positive root of aq h^2 + tq h - dq = 0, taken where it
    is within twice the tangent's own h = dq / tq; else (the parabola does not reach
    `to`, bends back before it, or is too far out to trust) the tangent's point."""
    dq, tq, aq = float(to - X[N + 1]), float(t[N + 1]), float(a[N + 1])
    h_line = dq / tq if tq != 0.0 else math.inf
    disc = tq * tq + 4.0 * aq * dq
    h = h_line if math.isfinite(h_line) else 0.0  # (0: Newton from X onto along = to)
    if aq != 0.0 and disc >= 0.0:
        # the roots without cancellation: s / aq and -dq / s
        s = -0.5 * (tq + math.copysign(math.sqrt(disc), tq))
        roots = [s / aq] + ([-dq / s] if s != 0.0 else [])
        positive_roots = [r for r in roots if 0.0 < r <= 2.0 * abs(h_line)]
        if positive_roots:
            h = min(positive_roots)
    return X + h * t + h * h * a, h


def _secant(branch, i: int, N: int) -> np.ndarray:
    """(z, p) of row i + 1 minus row i (or a fixed vector where they differ in size)."""
    rows = [np.asarray(branch.z[k]) for k in (i, min(i + 1, len(branch) - 1))]
    if all(np.isfinite(r).sum() == N for r in rows) and i + 1 < len(branch):
        dz = rows[1][np.isfinite(rows[1])] - rows[0][np.isfinite(rows[0])]
        dp = float(branch.control[i + 1] - branch.control[i])
        d = np.concatenate([dz, [dp]])
        if np.any(d != 0):
            return d
    return np.ones(N + 1)


def _turn_value(points, Xn, N) -> float:
    """The extreme value of `along` near a turn: the vertex of the parabola through the
    last three points, as a function of their distance along the line."""
    P = [*points[-2:], Xn]
    if len(P) < 3:
        return float(max(p[N + 1] for p in P))
    s = np.concatenate([[0.0], np.cumsum([np.linalg.norm(P[k + 1] - P[k]) for k in range(2)])])
    a, b_, c_ = np.polyfit(s, [p[N + 1] for p in P], 2)
    if a == 0:
        return float(P[-1][N + 1])
    vertex = np.clip(-b_ / (2 * a), s[0], s[-1])
    return float(np.polyval([a, b_, c_], vertex))


def _result(branch, points, tangents, W, along, nodes, segments, steps, stop, events, N):
    P = np.asarray(points, dtype=float).reshape(-1, N + 2)
    T = np.asarray(tangents, dtype=float).reshape(-1, N + 2)
    lidx = ShootingProblem(Layout(branch.kind), segments, steps).layout.p("L")
    # the arclength of the line in the norm of its steps, in which T is the unit tangent
    steps_s = np.sqrt(np.sum(W * np.diff(P, axis=0) ** 2, axis=1))
    return FoldLine(
        along=P[:, N + 1],
        control=P[:, N],
        arclength=np.concatenate([[0.0], np.cumsum(steps_s)]),
        slopes=T[:, [N + 1, N]],
        L=P[:, lidx],
        z=P[:, :N],
        nodes=np.asarray(nodes, dtype=float),
        scene=branch.scene,
        param=branch.param,
        along_param=along,
        segments=segments,
        steps=steps,
        eps=float(branch.eps),
        rtol=float(branch.rtol),
        stop_reason=stop,
        events=tuple(events),
    )


def _bar(progress: bool, total: int, along: str):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"fold line in {along}", leave=False)


def _check(branch, fold, along, to):
    """Validate the arguments (before anything compiles)."""
    if not isinstance(branch, Branch):
        raise ValueError(f"branch must be an epishell_jax.Branch, got {type(branch).__name__}")
    folds = [e for e in branch.events if e.kind == "fold"]
    if isinstance(fold, bool) or not isinstance(fold, int):
        raise ValueError(f"fold must be an integer index of the branch's folds, got {fold!r}")
    if not 0 <= fold < len(folds):
        raise ValueError(f"fold: the branch has {len(folds)} folds, no fold {fold}")
    return folds[fold], *check_along(branch.scene, branch.param, along, to)


def check_along(scene: Scene, param: str, along, to) -> tuple[str, float]:
    """Validate the second parameter and its end value for a fold line of a `param`
    branch of `scene` (also used by the command line before the branch is computed)."""
    if not isinstance(along, str) or along not in ALONG_FIELDS:
        raise ValueError(f"along must be one of {ALONG_FIELDS}, got {along!r}")
    if along == param:
        raise ValueError(f"along must differ from the branch's control {param!r}")
    number = isinstance(to, int | float | np.floating) and not isinstance(to, bool)
    if not number or not math.isfinite(to):
        raise ValueError(f"to must be a finite number, got {to!r}")
    start = float(np.asarray(getattr(scene, along)))
    if to == start:
        raise ValueError(f"to must differ from the start value {along} = {start}")
    if along in ("K", "lc", "width") and to <= 0:
        raise ValueError(f"to: {along} must stay > 0, got {to}")
    try:
        end = scene.replace(**{along: float(to)})
    except ValueError as e:
        raise ValueError(f"to: {along} = {to} is not a valid scene value ({e})") from None
    if end.kind != scene.kind:
        raise ValueError(f"to: {along} = {to} changes the kind of scene")
    return along, float(to)
