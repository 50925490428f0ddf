"""Branch points along a branch and branch switching: the sign of det [dR/du; tangent]
(the augmented Jacobian) changes at a simple bifurcation point and not at a fold. The
homogeneous nematic tension branch (la = 1, free volume, up-down symmetric shapes) folds
at zeta_n = 1.38534 and, on its way back, crosses a branch point near zeta_n = 0.36440,
where its linear stability changes by one mode without a fold (the slow test, through
`es.stability`: an independent computation on the dynamics' velocity problem). The
branch that `switch_branch` follows from it is a symmetry-breaking pitchfork: its
shapes are not up-down symmetric, their asymmetry grows like the distance a from the
point and the control like a^2, and the two directions are mirror images."""

import numpy as np
import pytest

import epishell_jax as es

SCENE = es.Scene(la=1.0, volume="free")


@pytest.fixture(scope="module")
def tension_branch():
    return es.continue_branch(SCENE, "zeta_n", 3.0, max_steps=22)


def test_the_fold_is_no_branch_point_and_the_branch_point_is_located(tension_branch):
    br = tension_branch
    kinds = [e.kind for e in br.events]
    assert kinds == ["fold", "branch_point"], br.events
    fold, bp = br.events
    assert abs(fold.value - 1.385338) < 1e-5
    ctrl, dpds = np.asarray(br.control), np.asarray(br.dparam_ds)
    # the branch point's own row (the located point) lies next to it, where the branch
    # is a graph over zeta_n (no fold there), between the rows on either side
    i = bp.row
    assert abs(ctrl[i] - bp.value) < 1e-4
    assert abs(dpds[i]) > 0.3
    assert ctrl[i + 1] < bp.value < ctrl[i - 1]
    # measured: 0.3643953; straight lines through the test function at converged
    # points 3e-5 .. 3e-3 away put its zero at 0.364394-0.364396 (benchmarks/README.md)
    assert abs(bp.value - 0.36440) < 1e-4
    # its row is a full row of the branch (stored with the others), and meets rtol like
    # every row: near the singular point the search's own points take finer RK4 steps
    # (on the branch's 16 its estimate was 1.6e-6), the rows after it the branch's
    state = br.state(i)
    assert state.result == es.RESULTS.successful
    assert np.all(np.asarray(br.error_estimate) <= br.rtol)
    steps = np.asarray(br.mesh_steps)
    assert steps[i] > steps[i - 1] and steps[i + 1] == steps[i - 1]


@pytest.mark.slow
def test_stability_changes_by_one_mode_at_the_branch_point():
    """The spectrum (es.stability of every row) has one unstable mode after the fold
    and two past the branch point: a second eigenvalue crosses zero there."""
    br = es.continue_branch(SCENE, "zeta_n", 3.0, max_steps=22, stability=True)
    fold, bp = br.events
    n = np.asarray(br.n_unstable)
    rows = np.arange(len(br))
    between = (rows > fold.row) & (rows <= bp.row) & (n >= 0)
    after = (rows > bp.row) & (np.asarray(br.control) > 0.2) & (n >= 0)
    assert between.sum() >= 5 and after.sum() >= 1
    assert np.all(n[between] == 1) and np.all(n[after] == 2), n


def up_down_asymmetry(branch) -> np.ndarray:
    """max |x(s) - x(L - s)| of every row's meridian (0 for an up-down symmetric shape)."""
    m = np.asarray(branch.meridian)
    return np.max(np.abs(m[:, :, 0] - m[:, ::-1, 0]), axis=1)


def test_switch_branch_follows_the_symmetry_breaking_pitchfork(tension_branch):
    br = tension_branch
    bp = br.event("branch_point")
    # the followed branch is symmetric up to the point (past it, the rounding's
    # asymmetry is no longer damped: 1e-4 twenty rows on, measured)
    assert np.max(up_down_asymmetry(br)[: bp.row]) < 1e-8
    up = es.switch_branch(br, bp, 3.0, ds=0.02, max_steps=4)
    half = es.switch_branch(br, bp, 3.0, ds=0.01, max_steps=1)
    down = es.switch_branch(br, bp, 3.0, direction=-1, ds=0.02, max_steps=1)
    for b in (up, half, down):
        assert np.all(np.asarray(b.result) == es.RESULTS.successful._value)
    a_up, a_half, a_down = up_down_asymmetry(up), up_down_asymmetry(half), up_down_asymmetry(down)
    # off the symmetric branch, more so along the new one
    assert a_up[0] > 1e-2 and np.all(np.diff(a_up) > 0)
    # a pitchfork: asymmetry ~ a, control - value ~ a^2 (measured 1.98 and 3.88)
    assert 1.8 < a_up[0] / a_half[0] < 2.2
    dp_up, dp_half = float(up.control[0]) - bp.value, float(half.control[0]) - bp.value
    assert 0 < dp_half < dp_up < 1e-3 and 3.0 < dp_up / dp_half < 5.0
    # the other direction: the mirror image (up to the point's distance from the exact
    # branch point, ~5e-5 in the control)
    x_up, x_down = np.asarray(up.meridian[0])[:, 0], np.asarray(down.meridian[0])[:, 0]
    assert abs(a_down[0] - a_up[0]) < 0.1 * a_up[0]
    assert np.max(np.abs(x_down - x_up[::-1])) < 0.2 * np.max(np.abs(x_down - x_up))


def test_switch_branch_bad_input(tension_branch):
    br = tension_branch
    fold = br.event("fold")
    with pytest.raises(ValueError, match="branch_point"):
        es.switch_branch(br, fold, 3.0)
    with pytest.raises(ValueError, match="direction"):
        es.switch_branch(br, br.event("branch_point"), 3.0, direction=0)
    with pytest.raises(ValueError, match="event"):
        es.switch_branch(br, 7, 3.0)
    with pytest.raises(ValueError, match="branch"):
        es.switch_branch("not a branch", 0, 3.0)
