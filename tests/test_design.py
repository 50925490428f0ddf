"""Inverse design (`es.design`): bad input, and the three problems of issue 5."""

import math

import numpy as np
import pytest

import epishell_jax as es

STEP = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")


@pytest.fixture
def no_compile(monkeypatch):
    import epishell_jax._steady.kernel as st

    def boom(*a, **k):  # any compilation would go through _kernel
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(st, "_kernel", boom)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((STEP, {"L": 3.0}, ()), {}, "params"),
        ((STEP, {"L": 3.0}, "la"), {}, "params"),
        ((STEP, {"L": 3.0}, ("la", "la")), {}, "duplicates"),
        ((STEP, {"L": 3.0}, ("eta_b",)), {}, "designable"),
        ((STEP, {"L": 3.0}, ("coefficients",)), {}, "sigmoids"),
        ((es.Scene(zeta_cn=-2.0), {"L": 3.0}, ("la",)), {}, "la = 1"),
        ((STEP, {"length": 3.0}, ("la",)), {}, "unknown observable"),
        ((STEP, {"L": math.nan}, ("la",)), {}, "finite"),
        ((STEP, {}, ("la",)), {}, "empty"),
        ((STEP, (np.ones(5), np.ones(4)), ("la",)), {}, "meridian"),
        ((STEP, [1.0, 2.0], ("la",)), {}, "target must be"),
        ((STEP, {"L": 3.0}, ("la",)), {"steps": 0}, "steps"),
        ((STEP, {"L": 3.0}, ("la",)), {"optimizer": "sgd"}, "optimizer"),
        ((STEP, {"L": 3.0}, ("la",)), {"loss": "l1"}, "loss"),
        ((STEP, {"L": 3.0}, ("la",)), {"loss": lambda s: s.L}, "target must be None"),
        ((STEP, {"L": 3.0}, ("la",)), {"n_points": 2}, "n_points"),
    ],
)
def test_bad_input_raises_before_compilation(args, kwargs, match, no_compile):
    with pytest.raises(ValueError, match=match):
        es.design(*args, **kwargs, progress=False)


def test_bad_optimizer_settings_raise():
    with pytest.raises(ValueError, match="damping"):
        es.LevenbergMarquardt(damping=-1.0)
    with pytest.raises(ValueError, match="increase"):
        es.LevenbergMarquardt(increase=1.0)


def test_zeta_c_is_recovered_from_the_shape_at_the_defaults():
    """The default run's design problem: the bending moment zeta_c = 6.1 of a fixed-volume
    la = 0.37 shape, from its meridian (the target solved independently at rtol 1e-9),
    starting at zeta_c = 4, every solve at the defaults (~35 s from an empty cache)."""
    known = es.Scene(la=0.37, zeta_c=6.1, volume="fixed")
    target = es.solve_steady(known, rtol=1e-9)
    res = es.design(known.replace(zeta_c=4.0), target, ("zeta_c",), steps=30, progress=False)
    assert res.converged, res.message
    assert abs(res.params[0] - 6.1) < 1e-5, res.params
    loss = res.history["loss"]
    # the floor: the target (rtol 1e-9) and the iterates (default rtol) differ by their
    # discretisation error, ~1e-9 in the meridian, so ~1e-17 in the loss
    assert loss[0] > 1e-6 and loss[-1] < 1e-10 * loss[0], loss
    assert np.all(np.diff(loss) <= 0), loss  # accepted steps only lower the loss


@pytest.mark.slow  # the notebook test runs problem 2 too (with 4 iterations)
def test_problem2_recovers_la_and_zeta_c_from_the_shape():
    """From the meridian of la = 0.37, zeta_c = 6.1 (fixed volume, step), starting at
    (0.3, 4): Levenberg-Marquardt on 64 meridian points at equal s / L."""
    known = es.Scene(la=0.37, zeta_c=6.1, volume="fixed")
    target = es.solve_steady(known, rtol=1e-9, steps=128)
    res = es.design(
        known.replace(la=0.3, zeta_c=4.0),
        target,
        ("la", "zeta_c"),
        steps=30,
        solve_options=dict(steps=128),
        progress=False,
    )
    assert res.converged, res.message
    print("recovered", res.params, "loss", res.history["loss"])
    assert abs(res.params[0] - 0.37) < 1e-5 and abs(res.params[1] - 6.1) < 1e-5
    h = res.history
    assert h["loss"][0] > 1e-4 and h["loss"][-1] < 1e-20
    assert np.all(np.diff(h["loss"]) <= 0)  # accepted steps only lower the loss
    assert h["params"].shape == (len(h["loss"]), 2) and np.all(h["grad_norm"] >= 0)
    assert float(res.scene.la) == res.params[0]


@pytest.mark.slow  # a nematic kernel and its derivative (~1.5 min)
def test_problem1_zeta_cn_for_a_tube_length():
    """la = 1, free volume: the nematic bending moment zeta_cn that makes a tube of length
    (pole distance) 6, from zeta_cn = -4 (length 4.52). The paper's target 3.0 is below the
    tube regime (zeta_cn ~ -1.9 gives a rounded shape); 6 is a tube (see below)."""
    scene = es.Scene(la=1.0, zeta_cn=-4.0, volume="free")
    start = es.solve_steady(scene, rtol=1e-8, steps=128, max_steps_per_segment=128)
    res = es.design(
        scene,
        {"pole_distance": 6.0},
        ("zeta_cn",),
        steps=30,
        rtol=1e-8,
        guess=start,
        solve_options=dict(max_steps_per_segment=128),
        progress=False,
    )
    assert res.converged, res.message
    zcn = float(res.params[0])
    print("zeta_cn", zcn, "history", res.history["loss"])
    assert abs(float(res.state.pole_distance) - 6.0) < 1e-6
    # eq:cylinder_radius: the tube radius (x at the equator) is 2 kappa / |zeta_cn|
    x_mid = res.state.sample(401)["x"][200]
    assert abs(x_mid - (-2.0 / zcn)) < 1e-3 * (-2.0 / zcn)
    # eq:cylinder_length with la = L0 (1 - cos pi = 2): L_c = -zeta_cn R0^2 / kappa, the
    # area of a tube of radius R_c. The measured pole distance exceeds it by the rounded
    # end caps (11% at zeta_cn = -4, 5% at -6, 2% at -8): 6% here.
    Lc = -zcn * (1.0 - math.cos(math.pi)) / 2.0
    assert 0.0 < 6.0 - Lc < 0.06 * 6.0


@pytest.mark.slow  # ~1 min: a sigmoids kernel with 8 tangents
def test_problem3_smooth_profile_for_an_invaginated_shape():
    """8 coefficients of a smooth zeta_c(s0) (fixed volume) for a shape with pole distance
    1.5 and indentation depth 0.03, from a mildly indented start (1.65, 0.004)."""
    import jax.numpy as jnp

    c = np.array([1.0, 1.0, 0.6, 0.2, 0.0, 0.0, 0.0, 0.0])
    scene = es.Scene(profile="sigmoids", coefficients=c, zeta_c=8.0, volume="fixed")
    start = es.solve_steady(scene, rtol=1e-9, steps=128)
    assert float(es.indentation_depth(start)) > 0  # already invaginated

    def residual(st):
        return jnp.stack([st.pole_distance - 1.5, es.indentation_depth(st) - 0.03])

    res = es.design(
        scene, None, ("coefficients",), loss=residual, steps=30, guess=start, progress=False
    )
    h = res.history
    print("loss", h["loss"], "coefficients", res.params)
    assert res.converged, res.message
    assert h["loss"][-1] <= 1e-4 * h["loss"][0]
    assert abs(float(res.state.pole_distance) - 1.5) < 1e-6
    assert abs(float(es.indentation_depth(res.state)) - 0.03) < 1e-6
    assert len(res.params) == 8
