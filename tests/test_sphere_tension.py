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
