"""Error control: `error_estimate` bounds the error of what `solve_steady` returns, and
rtol means what it says.

The true error is measured in the estimate's own norm, max over all unknowns of
|z - z_ref| / (1 + |z_ref|), against a reference on the same shooting nodes with 8-16x
the RK4 steps (extrapolated, Newton to 1e-12)."""

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._discretisation.mesh import MultipleShooting
from epishell_jax._steady.defaults import default_density
from epishell_jax._steady.solve import solve_from_unknowns

BENDING = dict(la=0.3, zeta_c=4.0, volume="fixed")
NEMATIC_BENDING = dict(la=1.0, zeta_cn=-2.0, volume="free")

# 4 kinds x step and sigmoid profiles x both volume modes
SCENES = [
    dict(la=0.3, zeta=20.0, volume="free"),
    dict(la=0.5, zeta=10.0, volume="fixed", profile="sigmoid"),
    BENDING,
    dict(la=0.35, zeta_c=8.0, volume="free", profile="sigmoid"),
    dict(la=0.8, zeta_c=1.0, volume="fixed"),
    dict(la=0.6, zeta_c=3.0, volume="free"),
    dict(la=0.5, zeta_n=2.0, volume="fixed"),
    dict(la=0.5, zeta_n=2.0, volume="free", profile="sigmoid"),
    NEMATIC_BENDING,
    dict(la=0.5, zeta_cn=3.0, volume="fixed"),
    dict(la=0.5, zeta_cn=-3.0, volume="fixed", profile="sigmoid"),
    dict(la=0.4, zeta_cn=2.0, volume="free"),
]


def true_error(sol, ref_steps=None, upper=False) -> float:
    """Error of `sol`'s unknowns against a tight solve on the same nodes.

    `upper`: instead, a bound on it, |z - z_ref| + the reference's own error estimate
    (the triangle inequality), for solutions near the rounding floor (rtol 1e-10), where
    no reference on these nodes is 20x more accurate than the solution."""
    sc, k = sol.scene, sol.kind
    nodes = sol.mesh.build(
        k.split, default_density(k, np.asarray(sc.values())), fine_poles=k.nematic
    ).nodes
    steps = ref_steps or max(128, 8 * sol.mesh.steps)
    ref = solve_from_unknowns(
        sc,
        np.asarray(sol.z),
        MultipleShooting(segments=sol.mesh.segments, steps=steps, eps=sol.mesh.eps),
        1e-12,
        nodes=nodes,
    )
    assert ref.result in (es.RESULTS.successful, es.RESULTS.tolerance_not_met)
    z, zr = np.asarray(sol.z), np.asarray(ref.z)
    diff = float(np.max(np.abs(z - zr) / (1.0 + np.abs(zr))))
    if upper:
        return diff + float(ref.error_estimate)
    # the reference must be far more accurate than what it checks
    assert float(ref.error_estimate) < 0.05 * float(sol.error_estimate)
    return diff


def _check_bound(case, steps):
    sol = es.solve_steady(
        es.Scene(**case), steps=steps, max_steps_per_segment=steps, rtol=1e-12, throw=False
    )
    assert sol.result == es.RESULTS.tolerance_not_met  # converged, rtol = 1e-12 unmet
    est, true = float(sol.error_estimate), true_error(sol)
    assert true <= est <= 10 * true, (case, steps, true, est)
    return est


def test_estimate_bounds_the_true_error():
    """Nematic bending at 8 steps a segment: true error <= estimate <= 10 x true error
    (the ratio measured 1.6-2 on every scene; all 12 in the slow tests)."""
    _check_bound(NEMATIC_BENDING, 8)


def test_rtol_is_met_and_a_looser_rtol_is_no_finer():
    """Default solves at two rtols: the true error is below rtol, and the mesh of a
    looser rtol is never finer than a tighter one's."""
    steps = []
    # rtol 1e-6 shares its kernel with the next test; 1e-8 and 1e-10: the slow tests
    for rtol in (1e-4, 1e-6):
        sol = es.solve_steady(es.Scene(**BENDING), rtol=rtol)
        true = true_error(sol)
        assert true <= float(sol.error_estimate) <= rtol
        steps.append(sol.mesh.steps)
    assert steps == sorted(steps)


def test_default_bending_solve_is_one_kernel_on_8_steps():
    """At the default rtol 1e-6 the first mesh, 8 steps a segment, meets it: no
    refinement (and no second kernel)."""
    sol = es.solve_steady(es.Scene(**BENDING))
    assert sol.mesh.steps == 8 and float(sol.error_estimate) <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("case", SCENES, ids=[str(i) for i in range(len(SCENES))])
def test_estimate_bounds_the_true_error_on_every_kind(case):
    # at 16 steps only where its error stays well above the rounding floor that the
    # 128-step reference reaches (estimates of 0.5-3e-12 measured): an 8-step error
    # above 1e-8 leaves >= ~3e-10 at 16 (a factor ~32)
    if _check_bound(case, 8) > 1e-8:
        _check_bound(case, 16)


@pytest.mark.slow
@pytest.mark.parametrize("case", SCENES, ids=[str(i) for i in range(len(SCENES))])
def test_rtol_is_met_on_every_kind(case):
    steps = []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
        sol = es.solve_steady(es.Scene(**case), rtol=rtol)
        assert float(sol.error_estimate) <= rtol
        assert true_error(sol, upper=True) <= rtol, (case, rtol)
        steps.append(sol.mesh.steps)
    assert steps == sorted(steps)


def test_batch_marks_the_lanes_that_miss_rtol():
    """A stacked batch on a capped mesh: lanes whose estimate misses rtol are marked
    tolerance_not_met, the others stay successful (no exception)."""
    scenes = [es.Scene(la=0.3, zeta_c=z, volume="fixed") for z in (0.2, 4.0)]
    sols = es.solve_steady(es.stack_scenes(scenes), steps=8, max_steps_per_segment=8, rtol=1e-8)
    est = np.asarray(sols.error_estimate)
    assert est.min() <= 1e-8 < est.max()  # one lane of each (measured 5.6e-9, 1.3e-8)
    for i in range(2):
        want = es.RESULTS.successful if est[i] <= 1e-8 else es.RESULTS.tolerance_not_met
        assert sols[i].result == want
