"""Derivatives of steady-state observables with respect to Scene parameters.

Implicit differentiation of the Newton solve (the structured-Jacobian rule of
`_newton.newton_solve`) against central finite differences of the same discrete problem
(same mesh, Newton converged to 1e-12, step chosen by a sweep: fdcheck.py); `jax.jacfwd` against
`jax.grad`; a vmapped gradient against single ones.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from fdcheck import agrees, central_differences

import epishell_jax as es

STEPS = 64  # one mesh (16 x 64) for every scene of a kind: one compiled kernel per kind
RTOL = 1e-9  # Newton tolerance clip(1e-3 rtol) = 1e-12 in the solves and their derivatives
OBS = ("L", "P", "pole_distance", "volume", "area", "z(t=1/4)", "x(t=3/4)")

# one scene of each active effect in each volume mode, with the parameters it depends on
# (jump, background, la, K; lc for nematic scenes)
CASES = {
    "zeta-free": (dict(la=0.3, zeta=-1.0, volume="free"), ("la", "zeta", "zeta0", "K")),
    "zeta-fixed": (dict(la=0.3, zeta=-1.0, volume="fixed"), ("la", "zeta", "zeta0", "K")),
    "zeta_c-free": (dict(la=0.3, zeta_c=2.0, volume="free"), ("la", "zeta_c", "zeta_c0", "K")),
    "zeta_c-fixed": (dict(la=0.3, zeta_c=2.0, volume="fixed"), ("la", "zeta_c", "zeta_c0", "K")),
}
NEMATIC_CASES = {
    "zeta_n-free": (
        dict(la=0.5, zeta_n=1.0, volume="free"),
        ("la", "zeta_n", "zeta_n0", "K", "lc"),
    ),
    "zeta_n-fixed": (
        dict(la=0.5, zeta_n=2.0, volume="fixed"),
        ("la", "zeta_n", "zeta_n0", "K", "lc"),
    ),
    "zeta_cn-free": (
        dict(la=0.5, zeta_cn=-2.0, volume="free"),
        ("la", "zeta_cn", "zeta_cn0", "K", "lc"),
    ),
    "zeta_cn-fixed": (
        dict(la=0.5, zeta_cn=-2.0, volume="fixed"),
        ("la", "zeta_cn", "zeta_cn0", "K", "lc"),
    ),
}


def observables(sol):
    """L, P, pole distance, volume, area and two shape points (z, x at fixed nodes)."""
    lay = sol.layout
    y = sol.y_grid
    M = y.shape[-3]
    return jnp.stack(
        [
            sol.L,
            sol.P,
            sol.pole_distance,
            sol.volume,
            sol.area,
            y[..., M // 4, 0, lay.i("z")],
            y[..., 3 * M // 4, 0, lay.i("x")],
        ],
        axis=-1,
    )


def _setup(spec, names):
    scene = es.Scene(**spec)
    base = es.solve_steady(scene, rtol=RTOL, steps=STEPS, max_steps_per_segment=STEPS, throw=False)
    # the Newton solve converged (the error estimate may exceed RTOL on this fixed mesh:
    # irrelevant, derivatives and differences are of the same discrete problem)
    assert base.result in (es.RESULTS.successful, es.RESULTS.tolerance_not_met), base.message
    p0 = jnp.array([float(getattr(scene, n)) for n in names])

    def f(p):
        s = scene.replace(**{n: p[i] for i, n in enumerate(names)})
        # extrapolate=False: the finite differences (concrete solves) are then of the
        # RK4 solution, which is what a traced solve returns and differentiates
        sol = es.solve_steady(
            s, rtol=RTOL, guess=base, max_steps_per_segment=STEPS, extrapolate=False, throw=False
        )
        return observables(sol)

    return scene, base, p0, f


def _run_case(spec, names):
    scene, base, p0, f = _setup(spec, names)
    J = np.asarray(jax.jacfwd(f)(p0))
    fd, H = central_differences(f, p0)
    ok, rel = agrees(J, fd, H, f(p0))
    for i, o in enumerate(OBS):
        print(
            o, " ".join(f"d/d{n}={J[i, j]:+.6e} (rel {rel[i, j]:.1e})" for j, n in enumerate(names))
        )
    assert ok.all(), [
        (OBS[i], names[j], J[i, j], fd[i, j]) for i, j in zip(*np.where(~ok), strict=True)
    ]
    return scene, J


# zeta-free (~30 s) and zeta_c-free (~65 s) run with -m slow; zeta-fixed, with its
# Laplace-law checks, by default
@pytest.mark.parametrize(
    "case",
    [pytest.param(c, marks=pytest.mark.slow) if c.endswith("-free") else c for c in CASES],
)
def test_jacobian_matches_central_differences(case):
    spec, names = CASES[case]
    scene, J = _run_case(spec, names)
    # the derivatives are not trivially zero: la moves every shape point
    assert abs(J[OBS.index("z(t=1/4)"), 0]) > 1e-2
    if case.startswith("zeta_c"):
        # a uniform isotropic bending moment does not enter the equations (only its
        # gradient and its jump at L1 do, eq:ode_C): exactly zero
        assert np.all(J[:, names.index("zeta_c0")] == 0.0)
    if case == "zeta-fixed":
        # at fixed volume a step in isotropic tension keeps the unit sphere (L = pi) and
        # raises the pressure by Laplace's law, dP/dzeta0 = 2 (R = 1)
        assert abs(J[OBS.index("P"), names.index("zeta0")] - 2.0) < 1e-10
        assert abs(J[OBS.index("L"), names.index("zeta")]) < 1e-10


# the fixed-volume nematic tension case by default (~1 min: a nematic kernel and its
# derivative), the others with -m slow
@pytest.mark.parametrize(
    "case",
    [c if c == "zeta_n-fixed" else pytest.param(c, marks=pytest.mark.slow) for c in NEMATIC_CASES],
)
def test_nematic_jacobian_matches_central_differences(case):
    spec, names = NEMATIC_CASES[case]
    _, J = _run_case(spec, names)
    assert abs(J[OBS.index("z(t=1/4)"), 0]) > 1e-2


W = jnp.array([1.0, 0.3, -0.7, 0.0, 0.2, 1.1, -0.4])  # a scalar mix of the observables


def test_grad_equals_jacfwd():
    spec, names = CASES["zeta_c-fixed"]
    _, _, p0, f = _setup(spec, names)
    g = jax.grad(lambda p: W @ f(p))(p0)
    J = jax.jacfwd(f)(p0)
    np.testing.assert_allclose(np.asarray(g), np.asarray(W @ J), rtol=1e-10, atol=1e-14)


@pytest.mark.slow  # two more compilations of the differentiated kernel (~1-2 min)
def test_vmapped_gradient_equals_single():
    spec, names = CASES["zeta_c-fixed"]
    _, _, p0, f = _setup(spec, names)
    grad = jax.grad(lambda p: W @ f(p))
    ps = jnp.stack([p0, p0.at[1].add(0.25)])  # two scenes, one vmapped solve
    gv = jax.vmap(grad)(ps)
    for k in range(2):
        np.testing.assert_allclose(
            np.asarray(gv[k]), np.asarray(grad(ps[k])), rtol=1e-10, atol=1e-14
        )
