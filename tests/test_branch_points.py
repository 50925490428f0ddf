"""Branch points along a branch: the sign of det [dR/du; tangent] (the augmented
Jacobian) changes at a simple bifurcation point and not at a fold. The homogeneous
nematic tension branch (la = 1, free volume) folds at zeta_n = 1.38534 and, on its way
back, crosses a branch point near zeta_n = 0.36440, where its linear stability changes
by one mode without a fold (the slow test, through `es.stability`: an independent
computation on the dynamics' velocity problem)."""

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
    # measured: 0.3643970; a straight line through the test function at regular points
    # of the bracket puts its zero at 0.364395 (benchmarks/README.md)
    assert abs(bp.value - 0.36440) < 1e-4
    # its row is a full row of the branch (stored with the others)
    state = br.state(i)
    assert state.result in (es.RESULTS.successful, es.RESULTS.tolerance_not_met)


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
