import math

import jax
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._discretisation.shooting import ShootingProblem
from epishell_jax._model.equations import Layout


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"la": 0.0}, "la"),
        ({"la": 1.5}, "la"),
        ({"la": -0.2}, "la"),
        ({"K": 0.0}, "K"),
        ({"K": -5.0}, "K"),
        ({"lc": 0.0}, "lc"),
        ({"lc": -0.1}, "lc"),
        ({"zeta_c": math.nan}, "zeta_c"),
        ({"zeta": math.inf}, "zeta"),
        ({"width": 0.0}, "width"),
        ({"profile": "tophat"}, "profile"),
        ({"volume": "conserved"}, "volume"),
        ({"eta_V": -1.0}, "eta_V"),
    ],
)
def test_bad_scene_raises_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name):
        es.Scene(**kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"rtol": -1e-6}, "rtol"),
        ({"rtol": 0.0}, "rtol"),
        ({"rtol": math.nan}, "rtol"),
        ({"rtol": True}, "rtol"),
        ({"eps": -1.0}, "eps"),
        ({"max_newton_steps": True}, "max_newton_steps"),
        ({"max_newton_steps": 0}, "max_newton_steps"),
        ({"extrapolate": "yes"}, "extrapolate"),
    ],
)
def test_bad_tolerance_raises_before_compilation(kwargs, name, monkeypatch):
    import epishell_jax._steady.kernel as st

    def boom(*a, **k):  # any compilation would go through _kernel
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(st, "_kernel", boom)
    with pytest.raises(ValueError, match=name):
        es.solve_steady(es.Scene(), **kwargs)


def test_stack_rejects_mixed_kinds():
    with pytest.raises(ValueError, match="kinds"):
        es.stack_scenes([es.Scene(la=0.3, zeta_c=1.0), es.Scene(la=0.3, zeta_n=1.0)])


@pytest.mark.parametrize(
    "kwargs, n_state, params",
    [
        ({}, 8, ("L", "fc")),
        ({"volume": "fixed"}, 9, ("L", "fc", "P")),
        ({"la": 0.3, "zeta_c": 1.0}, 8, ("L", "fc", "L1")),
        ({"la": 0.3, "zeta_c": 1.0, "volume": "fixed"}, 9, ("L", "fc", "L1", "P")),
        ({"la": 0.3, "zeta_c": 1.0, "profile": "sigmoid"}, 8, ("L", "fc")),
        ({"zeta_n": 1.0}, 10, ("L", "fc", "W0", "WL")),
        ({"la": 0.5, "zeta_cn": 1.0, "volume": "fixed"}, 11, ("L", "fc", "L1", "P", "W0", "WL")),
    ],
)
def test_unknown_vector_holds_only_the_needed_terms(kwargs, n_state, params):
    scene = es.Scene(**kwargs)
    lay = Layout(scene.kind)
    assert lay.n == n_state
    assert lay.params == params
    M = 16
    prob = ShootingProblem(lay, M, 16)
    # theta + south (tss, C) + north (tss, tns, C, z) + interior node states
    assert prob.size == len(params) + 6 + (M - 2) * n_state
    assert ("q" in lay.state) == scene.kind.nematic
    assert ("v" in lay.state) == (scene.volume == "fixed")


def test_kind_and_values_are_kept_on_a_concrete_scene_and_never_as_tracers():
    scene = es.Scene(la=0.3, zeta_c=2.0, volume="fixed")
    # first asked for inside a trace: a tracer, which must not be kept
    out = jax.jit(lambda x: scene.values() * x)(2.0)
    assert "_values" not in scene.__dict__
    np.testing.assert_array_equal(
        np.asarray(out), 2.0 * np.asarray(es.Scene(la=0.3, zeta_c=2.0, volume="fixed").values())
    )
    v = scene.values()
    assert not isinstance(v, jax.core.Tracer) and scene.values() is v
    assert scene.kind is scene.kind

    # traced fields: computed every time, never kept
    def f(la):
        s = es.Scene(la=la, zeta_c=2.0, volume="fixed", nematic=False)
        assert s.is_traced()
        s.values()
        assert "_values" not in s.__dict__
        return s.values()[0]

    assert float(jax.jit(f)(0.4)) == 0.4
    # a changed copy is a new scene with its own values
    assert float(scene.replace(la=0.5).values()[0]) == 0.5 and float(scene.values()[0]) == 0.3
