"""Linear stability of steady shapes (`es.stability`): the breathing mode of the sphere
against its closed form, mesh convergence, the change of stability at a fold, bad input."""

import numpy as np
import pytest

import epishell_jax as es

ZETA = 10.0  # homogeneous isotropic tension of the sphere scene


@pytest.fixture(scope="module")
def sphere():
    # rtol 1e-10: the default solve of this scene from the unit sphere lands on a
    # spurious discrete root at 8 steps (L off by 1.1e-5, estimate 2.9e-8; open, see
    # benchmarks/README.md), and the breathing rate is checked to 1e-6
    return es.solve_steady(es.Scene(la=1.0, zeta=ZETA, volume="free"), rtol=1e-10)


def breathing_rate(scene) -> float:
    """The sphere's uniform radial mode R = R* + delta, derived from the paper's laws.

    Normal force balance of a sphere with v^s = t_n^s = 0 (eq:dyneq_tns): P = C t_s^s
    with C = 2 / R and t_s^s = 2 K u + zeta + eta_b C v_n (eq:tension_constitutive,
    isotropic dilation), u = R^2 - 1 (R0 = 1), v_n = d delta / dt, and the free-volume
    law P = -eta_V dV/dt = -eta_V 4 pi R^2 v_n. At the steady state 2 K u* + zeta = 0;
    to first order in delta: -eta_V 4 pi R^2 delta' = (2 / R) (4 K R delta + 2 eta_b
    delta' / R), so delta' = lambda delta with lambda = -2 K / (pi eta_V R^2 + eta_b / R^2).
    """
    K, eta_b, eta_V = float(scene.K), float(scene.eta_b), float(scene.eta_V)
    R2 = 1.0 - float(scene.zeta) / (2 * K)
    return -2 * K / (np.pi * eta_V * R2 + eta_b / R2)


def test_sphere_breathing_mode_matches_its_closed_form(sphere):
    """The uniform mode's rate to 1e-6 (measured: 1e-12), every rate negative, and the
    leading rates converge as the dynamics' nodes are refined."""
    lam = breathing_rate(sphere.scene)
    coarse = es.stability(sphere, n=16, nodes=65)
    fine = es.stability(sphere, n=16, nodes=129)
    for spec in (coarse, fine):
        k = np.argmin(np.abs(spec.eigenvalues - lam))
        assert abs(spec.eigenvalues[k] - lam) <= 1e-6 * abs(lam), (spec.eigenvalues[k], lam)
        # the uniform mode: h constant, no tangential motion
        h = spec.h[k]
        assert np.ptp(h) < 1e-6 and np.max(np.abs(spec.w[k])) < 1e-6
        assert spec.stable and spec.n_unstable == 0
        assert np.all(spec.eigenvalues.real < 0)
        # the translation was removed (no zero rate left)
        assert np.min(np.abs(spec.eigenvalues)) > 1.0
    # leading rates: the shape modes l = 2, 3, 4 (measured -11.313, -45.495, -92.498)
    a, b = coarse.eigenvalues[:3].real, fine.eigenvalues[:3].real
    assert np.all(np.abs(a - b) <= 1e-4 * np.abs(b)), (a, b)
    assert b[0] < -5.0
    # the nodes' steady residual is the discretisation level
    assert fine.residual < 1e-8


def test_spectrum_round_trips_through_netcdf(sphere, tmp_path):
    spec = es.stability(sphere, n=16, nodes=65)
    path = tmp_path / "spectrum.nc"
    spec.to_netcdf(path)
    back = es.load(path)
    assert isinstance(back, es.Spectrum)
    np.testing.assert_array_equal(back.eigenvalues, spec.eigenvalues)
    np.testing.assert_array_equal(back.h, spec.h)
    assert back.n_unstable == spec.n_unstable and back.scene == spec.scene
    png = tmp_path / "modes.png"
    es.plot.save(spec.plot(modes=3), str(png))
    assert png.stat().st_size > 1000


def test_stability_changes_by_one_mode_across_a_fold():
    """App. "Change of stability at a fold in a solution branch": along a free-volume
    bending branch (la = 0.35, sigmoid profile) one growth rate crosses zero at the fold,
    from stable rows before it to rows with exactly one unstable mode after it."""
    sc = es.Scene(la=0.35, zeta_c=0.0, volume="free", profile="sigmoid")
    br = es.continue_branch(sc, "zeta_c", 40.0, max_steps=300)
    fold = br.event("fold")
    assert fold is not None
    before, after = fold.row - 1, fold.row + 1
    s0 = es.stability(br.state(before), n=16)
    s1 = es.stability(br.state(after), n=16)
    assert s0.n_unstable == 0 and s1.n_unstable == 1, (s0.eigenvalues[:3], s1.eigenvalues[:3])
    # the rate that crosses is the leading one, small on both sides of the fold
    # (measured -13.2 and +13.0) against the next ones (-138.8, -132.3)
    assert abs(s0.leading.real) < 0.2 * abs(s0.eigenvalues[1].real)
    assert abs(s1.leading.real) < 0.2 * abs(s1.eigenvalues[1].real)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n=1), "n must be"),
        (dict(n=16, nodes=20), "nodes must be"),
        (dict(n=True), "n must be"),
    ],
)
def test_bad_arguments_raise_before_compiling(sphere, kwargs, match, monkeypatch):
    from epishell_jax._stability import spectrum

    def boom(*a, **k):
        raise AssertionError("compiled")

    monkeypatch.setattr(spectrum, "linearisation_kernel", boom)
    with pytest.raises(ValueError, match=match):
        es.stability(sphere, **kwargs)


def test_bad_states_raise(sphere):
    with pytest.raises(ValueError, match="state must be a SteadyState"):
        es.stability("sphere")
    step = es.solve_steady(es.Scene(la=0.5, zeta_c=1.0, volume="free"))
    with pytest.raises(ValueError, match="state.scene.profile"):
        es.stability(step)
    failed = es.solve_steady(
        es.Scene(la=1.0, zeta=ZETA, volume="free"), max_newton_steps=1, throw=False
    )
    assert not failed.success
    with pytest.raises(ValueError, match="successful steady state"):
        es.stability(failed)
