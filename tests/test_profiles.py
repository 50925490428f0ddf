"""The free-form smooth profile (profile="sigmoids"): validation, the derivative d chi/d s0
of eq:ode_C, an independent solver, and derivatives with respect to the coefficients."""

import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import agrees, central_differences
from scipy.special import expit

import epishell_jax as es
from epishell_jax._model import equations as eq
from epishell_jax._model.scene import NUMERIC_FIELDS

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
import scipy_baseline  # noqa: E402

COEF = np.array([1.0, 0.8, 1.3, 0.4, -0.2, 0.3, 0.1, 0.0])  # N = 8
SCENE = es.Scene(profile="sigmoids", coefficients=COEF, zeta_c=4.0, volume="fixed")


@pytest.fixture(scope="module")
def base():
    """One mesh (16 x 64) and Newton tolerance 1e-12 for the module: one compiled kernel."""
    sol = es.solve_steady(SCENE, rtol=1e-9, steps=64, max_steps_per_segment=64, throw=False)
    assert sol.result in (es.RESULTS.successful, es.RESULTS.tolerance_not_met), sol.message
    assert float(sol.error_estimate) < 1e-7
    return sol


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(profile="sigmoids"), "coefficients must be given"),
        (dict(profile="step", coefficients=np.ones(4)), "coefficients is only used"),
        (dict(profile="sigmoids", coefficients=np.ones((2, 4))), "coefficients must be a 1-D"),
        (dict(profile="sigmoids", coefficients=np.ones(0)), "coefficients"),
        (dict(profile="sigmoids", coefficients=np.ones(65)), "coefficients"),
        (dict(profile="sigmoids", coefficients=np.array([1.0, math.nan])), "coefficients"),
    ],
)
def test_bad_coefficients_raise_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        es.Scene(**kwargs)


def test_kind_batch_and_replace_carry_the_coefficients():
    a = es.Scene(profile="sigmoids", coefficients=COEF, zeta_c=1.0)
    assert a.kind.n_coefficients == 8 and not a.kind.split
    b = a.replace(coefficients=2 * COEF)
    batch = es.stack_scenes([a, b])
    assert batch.values().shape == (2, len(NUMERIC_FIELDS) + 8)
    np.testing.assert_array_equal(np.asarray(batch[1].coefficients), 2 * COEF)
    with pytest.raises(ValueError, match="different kinds"):
        es.stack_scenes([a, a.replace(coefficients=COEF[:4])])


def test_profile_derivative_is_the_derivative_of_the_profile():
    c = jnp.asarray(np.random.default_rng(0).normal(size=12))
    s0 = jnp.linspace(0.0, np.pi, 57)
    chi, dchi = eq.sigmoids_shape(s0, c)
    auto = jax.vmap(jax.grad(lambda s: eq.sigmoids_shape(s, c)[0]))(s0)
    np.testing.assert_allclose(np.asarray(dchi), np.asarray(auto), rtol=1e-12, atol=1e-12)
    # the sum of sigmoids of eq:sigmoidal, by an independent (numpy) formula
    mu = (np.arange(12) + 0.5) * np.pi / 12
    ref = (np.asarray(c) * expit(-(np.asarray(s0)[:, None] - mu) / (np.pi / 24))).sum(axis=1)
    np.testing.assert_allclose(np.asarray(chi), ref, rtol=1e-12, atol=1e-12)


def _scipy_sigmoids(coef, monkeypatch, **scene):
    """scipy solve_bvp on its own equations, with its activity indicator replaced by a
    numpy sum of sigmoids (it keeps its own d_s zeta terms)."""
    N = len(coef)
    mu = (np.arange(N) + 0.5) * np.pi / N
    sig = 0.5 * np.pi / N

    def chi(self, s0, seg):
        f = expit(-(np.asarray(s0)[..., None] - mu) / sig)
        return (coef * f).sum(-1), (coef * (-f * (1 - f) / sig)).sum(-1)

    monkeypatch.setattr(scipy_baseline._Problem, "chi", chi)
    return scipy_baseline.solve_scipy(profile="sigmoid", la=0.5, **scene, tol=1e-9, n_sample=101)


def test_matches_scipy_with_the_same_profile(monkeypatch, base):
    ref = _scipy_sigmoids(COEF, monkeypatch, zeta_c=4.0, volume="fixed")
    assert ref["success"], ref["message"]
    sol = base
    assert abs(float(sol.L) - ref["L"]) < 1e-5
    assert abs(float(sol.P) - ref["P"]) < 1e-5 * max(1.0, abs(ref["P"]))
    p = sol.sample(101)
    for k in ("x", "z", "psi", "s0"):
        assert np.max(np.abs(p[k] - ref[k])) < 1e-5, k
    # the profile does something: far from the sphere
    assert np.max(np.abs(p["x"] - np.sin(p["s"]))) > 1e-2


@pytest.mark.slow  # design problem 3 (notebook test) differentiates the same profile
def test_gradient_wrt_coefficients_matches_central_differences(base):
    def f(c):
        sol = es.solve_steady(
            SCENE.replace(coefficients=c),
            rtol=1e-9,
            guess=base,
            max_steps_per_segment=64,
            throw=False,
        )
        return jnp.stack([sol.L, sol.P, sol.pole_distance, sol.area])

    c0 = jnp.asarray(COEF)
    J = np.asarray(jax.jacfwd(f)(c0))
    assert np.all(np.abs(J[0]) > 1e-4)  # every coefficient moves the shape
    fd, H = central_differences(f, c0, sweep=(1e-3, 3e-4, 1e-4))
    ok, rel = agrees(J, fd, H, f(c0))
    print("max relative error", rel.max(axis=0))
    assert ok.all(), rel


def test_activity_profile_is_the_profile_of_the_equations():
    """`es.activity_profile`: a step is zeta_c in s0 <= la L0 and 0 beyond (plus the
    background); the sigmoids profile is zeta_c0 + zeta_c sum_k c_k f(s0, mu_k, L0/2N)."""
    step = es.Scene(la=0.3, zeta_c=4.0, zeta_c0=0.5, zeta=2.0)
    p = es.activity_profile(step, [0.1, 0.3 * math.pi - 1e-9, 0.3 * math.pi + 1e-9, 3.0])
    np.testing.assert_array_equal(p["zeta_c"], [4.5, 4.5, 0.5, 0.5])
    np.testing.assert_array_equal(p["zeta"], [2.0, 2.0, 0.0, 0.0])
    assert not np.any(p["zeta_n"]) and not np.any(p["zeta_cn"])
    smooth = es.Scene(profile="sigmoids", coefficients=COEF, zeta_c=8.0, zeta_c0=1.0)
    s0 = np.linspace(0.0, math.pi, 9)
    N = len(COEF)
    mu = (np.arange(N) + 0.5) * math.pi / N
    chi = (np.asarray(COEF) * expit(-(s0[:, None] - mu) / (0.5 * math.pi / N))).sum(-1)
    np.testing.assert_allclose(
        es.activity_profile(smooth, s0)["zeta_c"], 1.0 + 8.0 * chi, rtol=1e-13
    )
