"""`es.fold_line`: a fold continued in a second parameter, against the folds that
one-parameter branches find at each la; where two folds meet the line turns; bad input;
the file form and the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import epishell_jax as es


def _first_fold(la: float) -> float:
    br = es.continue_branch(es.Scene(la=la, volume="free"), "zeta_c", 40.0, max_folds=1)
    assert br.stop_reason == "max_folds"
    return br.folds[0]


@pytest.fixture(scope="module")
def branch():
    """Isotropic bending, free volume, la = 0.5: the branch to its first fold (9.6443)."""
    return es.continue_branch(es.Scene(la=0.5, volume="free"), "zeta_c", 40.0, max_folds=1)


def test_fold_line_passes_through_the_branches_folds(branch):
    """The fold of the la = 0.5 branch continued in la, up to 0.6 and down to 0.45 (both
    lines in one call, the same as each on its own), against the first folds of
    branches at la = 0.45, 0.55 and 0.6. The line lives on the fold row's RK4 mesh, the
    branches' folds on their extrapolated rows: measured relative differences 4.4e-7
    (0.45), 3.4e-6 (0.55), 9.3e-7 (0.6); the issue asks 1e-4."""
    up, down = es.fold_line(branch, 0, "la", [0.6, 0.45])  # both lines in one call
    assert up.stop_reason == down.stop_reason == "reached"
    alone = es.fold_line(branch, 0, "la", 0.45)  # the same line on its own
    for f in ("along", "control", "z", "slopes"):
        np.testing.assert_array_equal(getattr(alone, f), getattr(down, f))
    assert up.along[-1] == 0.6 and down.along[-1] == 0.45
    assert up.control[0] == pytest.approx(branch.folds[0], rel=1e-5)
    for line, la in ((down, 0.45), (up, 0.55), (up, 0.6)):
        assert line.at(la) == pytest.approx(_first_fold(la), rel=1e-5)
    assert np.all(np.diff(up.along) > 0) and np.all(np.diff(down.along) < 0)


def test_fold_line_turns_where_two_folds_meet(branch):
    """Continued down from la = 0.5 the first fold meets the second one near la = 0.3987
    (zeta_c 18.4; measured): the line turns back in la and stops there. Branches on
    either side agree: la = 0.4 folds twice (18.13, then back at 17.85), la = 0.397
    has no such pair (its one fold is at 19.09, further on). At la = 0.4, next to the
    turn, the line's interpolated fold differs from the branch's by 3.0e-6 (measured)."""
    line = es.fold_line(branch, 0, "la", 0.2, max_steps=100)
    assert line.stop_reason == "turned"
    (turn,) = line.events
    assert turn.kind == "turn" and 0.397 < turn.value < 0.40
    br = es.continue_branch(es.Scene(la=0.4, volume="free"), "zeta_c", 40.0, max_folds=2)
    assert len(br.folds) == 2 and br.folds[1] < br.folds[0]
    assert line.at(0.4) == pytest.approx(br.folds[0], rel=2e-5)
    with pytest.raises(ValueError, match="value"):
        line.at(0.39)  # beyond the turn


def test_fold_line_round_trips_through_netcdf(branch, tmp_path):
    line = es.fold_line(branch, 0, "la", 0.52)
    line.to_netcdf(tmp_path / "fold.nc")
    back = es.load(tmp_path / "fold.nc")
    assert isinstance(back, es.FoldLine)
    for f in ("along", "control", "L", "z", "nodes"):
        np.testing.assert_array_equal(getattr(back, f), getattr(line, f))
    assert back.at(0.51) == line.at(0.51) and back.summary() == line.summary()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fold=1), "fold"),
        (dict(fold=True), "fold"),
        (dict(along="zeta_c"), "along"),
        (dict(along="eta_b"), "along"),
        (dict(to=0.5), "to"),
        (dict(to=1.0), "to"),
        (dict(to=float("nan")), "to"),
        (dict(along="K", to=-1.0), "to"),
        (dict(ds=0.0), "ds"),
        (dict(max_steps=0), "max_steps"),
        (dict(newton_tol=0.0), "newton_tol"),
        (dict(newton_tol="1e-9"), "newton_tol"),
        (dict(newton_tol=1.0), "newton_tol"),
        (dict(to=[0.6, 0.6, 0.45], fold=[0, 0]), "fold"),
        (dict(to=[]), "to"),
        (dict(to=[0.6, 0.5]), "to"),
    ],
)
def test_bad_input_is_a_value_error_naming_it(branch, kwargs, match):
    args = dict(fold=0, along="la", to=0.6) | kwargs
    with pytest.raises(ValueError, match=match):
        es.fold_line(branch, args.pop("fold"), args.pop("along"), args.pop("to"), **args)


def test_a_branch_without_folds_is_refused():
    br = es.continue_branch(es.Scene(la=0.5, volume="free"), "zeta_c", 2.0)
    with pytest.raises(ValueError, match="fold"):
        es.fold_line(br, 0, "la", 0.6)
    with pytest.raises(ValueError, match="branch"):
        es.fold_line("not a branch", 0, "la", 0.6)


def test_command_line_refuses_a_bad_second_parameter_before_computing():
    bad = subprocess.run(
        [sys.executable, "-m", "epishell_jax.cli", "fold-line", "--along", "nope"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "along" in bad.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "epishell_jax.cli", "fold-line", "--along-to", "0.4,x"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "--along-to" in bad.stderr


@pytest.mark.slow
def test_command_line_fold_line(tmp_path):
    """The default fold line from the command line (a fresh process: ~20 s of compile
    from an empty cache)."""
    out = subprocess.run(
        [sys.executable, "-m", "epishell_jax.cli", "fold-line", "--along-to", "0.55", "--json"]
        + ["--out", str(tmp_path / "f.nc"), "--plot", str(tmp_path / "f.png")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["stop_reason"] == "reached" and summary["along_range"] == [0.5, 0.55]
    assert (tmp_path / "f.png").stat().st_size > 5_000
    # two end values: two lines from the same fold, one NetCDF group each
    out = subprocess.run(
        [sys.executable, "-m", "epishell_jax.cli", "fold-line", "--along-to", "0.45,0.55"]
        + ["--json", "--out", str(tmp_path / "two.nc")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr
    summaries = json.loads(out.stdout.strip().splitlines()[-1])
    assert [s["along_range"] for s in summaries] == [[0.45, 0.5], [0.5, 0.55]]
    for i, (s, end) in enumerate(zip(summaries, (0.45, 0.55), strict=True)):
        line = es.FoldLine.from_xarray(xr.open_dataset(tmp_path / "two.nc", group=f"line{i}"))
        assert s["stop_reason"] == "reached" and float(line.along[-1]) == end


@pytest.mark.slow
def test_nematic_tension_fold_line_against_branches():
    """Nematic tension, free volume: the fold of the la = 0.5 branch (zeta_n 2.408)
    continued to la = 0.3 and 0.7, where branches fold at 7.3573 and 1.5261 (measured:
    the line 7.357280 and 1.526051; the folds move by a factor 4.8 over the range)."""
    br = es.continue_branch(es.Scene(la=0.5, volume="free"), "zeta_n", 10.0, max_folds=1)
    for la in (0.3, 0.7):
        line = es.fold_line(br, 0, "la", la)
        assert line.stop_reason == "reached"
        ref = es.continue_branch(es.Scene(la=la, volume="free"), "zeta_n", 10.0, max_folds=1)
        assert line.at(la) == pytest.approx(ref.folds[0], rel=1e-4)


@pytest.mark.parametrize(
    "sizes, converges",
    [
        ([1e-2, 1.5e-2, 1e-5, 1e-11], True),  # one growth up to 2x: allowed
        ([1e-2, 3e-2, 1e-5, 1e-11], False),  # beyond 2x: fails
        ([1e-2, 1.5e-2, 2e-2, 1e-11], False),  # two growths in a row: fail
    ],
)
def test_fold_line_newton_allows_one_growth_like_the_branch_corrector(sizes, converges):
    """The fold line's Newton has the branch corrector's divergence rule: one correction
    up to twice the last is allowed (near-singular Jacobians), two growths in a row or
    one beyond 2x fail. (A stand-in linearisation returns corrections of these sizes.)"""
    from epishell_jax._continuation import fold_system as fs

    n = 4
    calls = iter(sizes)

    def lin(X, tref, row, level, ref, gX, fresh):
        dX = np.full(n, next(calls)) * (1.0 + np.abs(X))
        return dX, np.ones(n), np.ones(n - 1), gX

    X0, w = np.zeros(n), np.ones(n)
    *_, ok, it = fs.correct(lin, X0, np.ones(n - 1), w[:-1], w, w, 0.0, w, tol=1e-9)
    assert ok is converges


def test_fold_line_newton_lags_the_test_functions_row_once_corrections_are_small():
    """dg/dX is computed at a point's first iterate and while the last correction was
    above LAG_BELOW; the later iterates get the row back (a stand-in linearisation
    records the flags and the rows it is handed)."""
    from epishell_jax._continuation import fold_system as fs

    n, seen = 4, []
    sizes = iter([5e-2, 2e-3, 1e-5, 1e-11])

    def lin(X, tref, row, level, ref, gX, fresh):
        seen.append((bool(fresh), gX.copy()))
        new = np.full(n, float(len(seen))) if fresh else gX
        return np.full(n, next(sizes)) * (1 + np.abs(X)), np.ones(n), np.ones(n - 1), new

    w = np.ones(n)
    *_, ok, it = fs.correct(lin, np.zeros(n), np.ones(n - 1), w[:-1], w, w, 0.0, w, tol=1e-9)
    assert ok and it == 4
    # 5e-2 > LAG_BELOW = 1e-2: the second iterate recomputes; after 2e-3 the row is kept
    assert [f for f, _ in seen] == [True, True, False, False]
    np.testing.assert_array_equal(seen[2][1], np.full(n, 2.0))
    np.testing.assert_array_equal(seen[3][1], np.full(n, 2.0))


def test_bordered_solves_equal_the_dense_fold_system():
    """The fold system's correction and the line's tangent from the bordered branch
    matrix's LU factors equal a dense solve of [dR/du, dR/dq; dg/dX; row] (random
    matrices: dR/du with its one-dimensional null space, as at a fold)."""
    import jax.numpy as jnp
    import jax.scipy.linalg as jsl

    from epishell_jax._continuation.fold_system import bordered_solves

    rng = np.random.default_rng(3)
    N = 12
    Ju = rng.normal(size=(N, N + 1))  # rank N: a one-dimensional null space
    Jq, gX, row = rng.normal(size=N), rng.normal(size=N + 2), rng.normal(size=N + 2)
    a = rng.normal(size=N + 1)
    F, b_g, b_row = rng.normal(size=N), 0.3, -0.7
    lu = jsl.lu_factor(jnp.asarray(np.vstack([Ju, a])))
    t = jsl.lu_solve(lu, jnp.zeros(N + 1).at[N].set(1.0))
    dX, v = bordered_solves(
        lu, t, jnp.asarray(Jq), jnp.asarray(gX), jnp.asarray(row), jnp.asarray(F), b_g, b_row
    )
    full = np.vstack([np.column_stack([Ju, Jq]), gX, row])
    np.testing.assert_allclose(
        dX, np.linalg.solve(full, np.r_[F, b_g, b_row]), rtol=1e-10, atol=1e-12
    )
    e_last = np.zeros(N + 2)
    e_last[-1] = 1.0
    np.testing.assert_allclose(v, np.linalg.solve(full, e_last), rtol=1e-10, atol=1e-12)


def test_the_lagged_row_lands_on_the_same_fold(branch, monkeypatch):
    """With dg/dX recomputed at every iterate (LAG_BELOW = 0) the line to la = 0.45
    ends at the same fold as with the default lagged row: both are converged to the
    Newton tolerance (1e-9), so the end points (both at la = 0.45 exactly) agree to it,
    though the points between move with the tangents (the lagged row's tangent is a
    first-order approximation)."""
    from epishell_jax._continuation import fold_system as fs

    lagged = es.fold_line(branch, 0, "la", 0.45)
    monkeypatch.setattr(fs, "LAG_BELOW", 0.0)
    fresh = es.fold_line(branch, 0, "la", 0.45)
    assert lagged.along[-1] == fresh.along[-1] == 0.45
    assert lagged.control[-1] == pytest.approx(fresh.control[-1], rel=1e-9)
    assert lagged.control[0] == pytest.approx(fresh.control[0], rel=1e-9)


@pytest.mark.parametrize(
    "tq, aq, dq, h",
    [
        (1.0, 0.0, 0.5, 0.5),  # a straight predictor: the tangent's own h
        (1.0, -0.24, 1.0, 1.0 / 0.6),  # two positive roots (1.667, 2.5): the nearer
        (1.0, -1.0, 1.0, 1.0),  # the parabola turns before `to`: the tangent's
        (1.0, 0.5, 1.0, (-1.0 + 3.0**0.5) / 1.0),  # bending towards `to`: sooner
        (1.0, -1e-20, 1e-6, 1e-6),  # a root that cancels in the textbook formula
        (-2.0, 0.1, -1.0, None),  # downwards in `along`
        (1.0, -0.2, 0.1, None),  # the root near dq / tq, the far one (4.9) beyond 2x
    ],
)
def test_the_landing_point_lies_on_the_predictor_at_the_end_value(tq, aq, dq, h):
    """`_landing`: the smallest positive h within twice the tangent's own at which the
    predictor's parabola X + h t + h^2 a reaches `to`; the tangent's point where none."""
    from epishell_jax._continuation.fold_line import _landing

    N, X = 2, np.array([0.3, -0.2, 0.1, 0.5])
    t, a = np.array([0.2, 0.1, 0.4, tq]), np.array([0.01, 0.02, -0.03, aq])
    to = X[N + 1] + dq
    point, got = _landing(X, t, a, to, N)
    np.testing.assert_array_equal(point, X + got * t + got * got * a)
    if h is not None:
        assert got == pytest.approx(h, rel=1e-12)
    if 4 * aq * dq + tq * tq >= 0 and got != dq / tq:
        assert point[N + 1] == pytest.approx(to, rel=1e-14, abs=1e-15)
    assert 0 < got <= 2 * abs(dq / tq)


def test_the_kernel_keeps_the_row_it_is_handed_unless_fresh(branch, monkeypatch):
    """The attempt kernel's `fresh` switch: False returns the row dg/dX it was handed
    and uses it (another correction than the fresh row's), True computes it."""
    import jax.numpy as jnp

    from epishell_jax._continuation import fold_system as fs

    seen = {}
    real = fs.kernel

    def spy(*key):
        kern = real(*key)
        seen.setdefault("key", key)

        def call(*args):
            seen.setdefault("args", args)
            return kern(*args)

        return call

    monkeypatch.setattr(fs, "kernel", spy)
    es.fold_line(branch, 0, "la", 0.49, max_steps=2)
    kern = real(*seen["key"])
    X, tref, row, h, ref, _, _, sv, mesh = seen["args"]
    marker = jnp.full(X.shape, 7.0)
    lagged = kern(X, tref, row, h, ref, marker, jnp.asarray(False), sv, mesh)
    fresh = kern(X, tref, row, h, ref, marker, jnp.asarray(True), sv, mesh)
    np.testing.assert_array_equal(lagged[3], marker)
    assert np.all(np.isfinite(fresh[3])) and not np.allclose(fresh[3], marker)
    assert not np.allclose(lagged[0], fresh[0])
    np.testing.assert_array_equal(lagged[2], fresh[2])  # the branch tangent: R's alone


def test_a_failed_landing_steps_short_of_the_end_instead_of_retrying_it(branch, monkeypatch):
    """The landing predictor does not depend on the step length, so after a failed
    landing the line steps to half its length and lands from there: a landing that
    fails from the first start (a stand-in corrector) is tried once, not again with
    every halving of a long first step (ds = 0.5 against 0.001 to go in la; the
    earlier rule, halving alone, failed here)."""
    from epishell_jax._continuation import fold_system as fs

    real, failed, end = fs.correct, [], 0.499

    def correct(lin, X, tref, Wb, W, row, level, ref, *, tol):
        if level == end and (not failed or np.array_equal(X, failed[0])):
            failed.append(np.array(X))
            return X, tref, None, False, 1
        return real(lin, X, tref, Wb, W, row, level, ref, tol=tol)

    monkeypatch.setattr(fs, "correct", correct)
    line = es.fold_line(branch, 0, "la", end, ds=0.5, ds_max=0.5)
    assert line.stop_reason == "reached" and line.along[-1] == end
    assert len(failed) == 1 and len(line.along) >= 3
