"""Analytic results: the sphere and App. "Isotropic active tension"."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import epishell_jax as es


def test_sphere_to_1e_10(sphere):
    assert sphere.success
    assert abs(float(sphere.L) - math.pi) < 1e-10
    assert abs(float(sphere.P)) < 1e-10
    p = sphere.sample(201)
    assert np.max(np.abs(p["x"] - np.sin(p["s"]))) < 1e-10
    assert np.max(np.abs(p["z"] - (1 - np.cos(p["s"])))) < 1e-10
    assert abs(float(sphere.volume) - 4 * math.pi / 3) < 1e-10
    assert abs(float(sphere.area) - 4 * math.pi) < 1e-9
    assert np.isnan(float(sphere.neck_radius)) and not bool(sphere.self_intersects)


@pytest.mark.parametrize("zeta", [-10.0, 1.0, 10.0, 100.0])
def test_homogeneous_sphere_at_the_defaults(zeta):
    """la = 1, free volume, default rtol, from the unit sphere: a sphere of radius
    R = sqrt(1 - zeta / 2K) (2 K u + zeta = 0), and the error estimate bounds the error.
    A pole grid that ends short of the interior step (3.5 interior steps from the north
    pole at 8 steps with ratio 2) admits a spurious discrete root at zeta = 10 (L off by
    1.1e-5, estimate 2.9e-8) and an invalid shape at zeta = 100 (test_mesh)."""
    K = 1000.0
    sol = es.solve_steady(es.Scene(la=1.0, zeta=zeta, K=K, volume="free"))
    R = math.sqrt(1.0 - zeta / (2 * K))
    est = float(sol.error_estimate)
    assert sol.success and est <= 1e-6
    assert abs(float(sol.L) - math.pi * R) / (1 + math.pi * R) <= est, (sol.L, math.pi * R, est)
    p = sol.sample(201)
    assert np.max(np.abs(p["x"] - R * np.sin(p["s"] / R))) <= 1e-6


@pytest.mark.parametrize("la, dzeta", [(0.3, 5.0), (0.5, 80.0), (0.8, 400.0)])
def test_tension_free_volume(la, dzeta):
    K = 1000.0
    sol = es.solve_steady(es.Scene(la=la, zeta=dzeta, K=K), rtol=1e-10)
    u0, uL = -dzeta / (2 * K), 0.0
    c = math.cos(la * math.pi)
    R = math.sqrt(0.5 * c * (uL - u0) + 1 + 0.5 * (u0 + uL))  # eq:tension_R
    la_p = R * math.acos(1 + (1 + u0) / R**2 * (c - 1))  # eq:tension_la
    assert abs(float(sol.L) - math.pi * R) < 1e-8
    assert abs(float(sol.L1) - la_p) < 1e-8
    p = sol.sample(301)
    assert np.max(np.abs(p["x"] - R * np.sin(p["s"] / R))) < 1e-8
    assert np.max(np.abs(p["C"] - 2 / R)) < 1e-7
    assert np.max(np.abs(p["tss"])) < 1e-8
    assert abs(float(sol.fc)) <= float(sol.error_estimate)


@pytest.mark.parametrize("la, dzeta", [(0.3, 5.0), (0.6, 120.0)])
def test_tension_fixed_volume(la, dzeta):
    K = 1000.0
    sol = es.solve_steady(es.Scene(la=la, zeta=dzeta, K=K, volume="fixed"), rtol=1e-10)
    c = math.cos(la * math.pi)

    # unknown uniform tension t: u0 = (t - dzeta)/2K, uL = t/2K; la' from the first
    # condition, then the second must hold
    def la_prime(t):
        u0 = (t - dzeta) / (2 * K)
        return math.acos(1 + (1 + u0) * (c - 1))

    def second(t):
        uL = t / (2 * K)
        return (math.cos(la_prime(t)) + 1) / (1 + uL) - (c + 1)

    t = brentq(second, -dzeta, dzeta)
    assert abs(float(sol.L) - math.pi) < 1e-8
    assert abs(float(sol.L1) - la_prime(t)) < 1e-8
    assert abs(float(sol.P) - 2 * t) < 1e-8  # P = 2 tss / R with R = R0
    assert abs(float(sol.volume) - 4 * math.pi / 3) < 1e-10
    p = sol.sample(301)
    assert np.max(np.abs(p["x"] - np.sin(p["s"]))) < 1e-8
    assert np.max(np.abs(p["tss"] - t)) < 1e-8


def test_a_state_whose_reference_arclength_turns_back_is_not_a_solution():
    """la = 0.9, zeta = 1000 (u = -0.5 in the cap), from the sphere guess: Newton converges
    to a state whose s0 overshoots pi inside and turns back (x0 = sin s0 < 0 there). It
    solves the equations but is no deformation of the sphere: the solve reports
    `invalid_shape` instead of success. A warm walk in steps of 100 reaches the exact
    solution of eq:tension_R (L = pi R)."""
    sc = es.Scene(la=0.9, zeta=1000.0, volume="free")
    bad = es.solve_steady(sc, throw=False)
    if bad.success:  # a solver that finds the true solution from the sphere is fine too
        assert abs(float(bad.L) - 2.2484584510480015) < 1e-8
    else:
        assert bad.result == es.RESULTS.invalid_shape
    guess = None
    for z in np.arange(100.0, 1001.0, 100.0):
        guess = es.solve_steady(sc.replace(zeta=float(z)), guess=guess)
    c = math.cos(0.9 * math.pi)
    L = math.pi * math.sqrt(0.5 * c * 0.5 + 1 - 0.25)  # eq:tension_R, u(0) = -0.5, u(L) = 0
    assert abs(float(guess.L) - L) < 1e-8
    p = guess.sample(4001)
    assert np.all(np.diff(p["s0"]) > 0)
    frac = np.interp(0.9 * math.pi, p["s0"], p["s"]) / float(guess.L)
    # l_a' / L against eq:tension_la (1e-4: linear interpolation across the strain's kink)
    assert abs(frac - es.analytic.rescaled_active_fraction(0.9, 1000.0)) < 1e-4
