"""The nematic order parameter on the unit sphere (App. "Nematic order parameter")."""

import numpy as np
import pytest
from scipy.integrate import simpson

import epishell_jax as es


@pytest.fixture(scope="module")
def nematic_sphere():
    return es.solve_steady(es.Scene(nematic=True, lc=0.1), steps=32)


def _free_energy(s, q, lc):
    """eq:nematic_freeEnergy_q on the unit sphere with a = 1, k = lc^2."""
    dq = np.gradient(q, s, edge_order=2)
    cot = np.cos(s) / np.where(np.sin(s) == 0, 1.0, np.sin(s))
    dens = lc**2 * (dq**2 + 4 * (cot * q) ** 2) - 0.5 * q**2 + 0.25 * q**4
    dens[0] = dens[-1] = 0.0  # q ~ s^2 at the poles: the density vanishes there
    return simpson(2 * np.pi * np.sin(s) * dens, x=s)


def test_profile_on_the_sphere(nematic_sphere):
    sol = nematic_sphere
    assert sol.success
    p = sol.sample(401)
    assert abs(float(sol.L) - np.pi) < 1e-8  # no nematic activity: still a sphere
    assert np.max(np.abs(p["x"] - np.sin(p["s"]))) < 1e-8
    assert abs(p["q"][0]) < 1e-12 and abs(p["q"][-1]) < 1e-12
    assert abs(p["q"][200] - 1.0) < 2e-3  # q ~ 1 in the bulk (lc = 0.1)
    assert np.all(p["q"] >= -1e-12)  # the circumferential branch, q > 0
    # symmetric about the equator
    assert np.max(np.abs(p["q"] - p["q"][::-1])) < 1e-6


def test_free_energy_is_minimal(nematic_sphere):
    p = nematic_sphere.sample(2001)
    s, q = p["s"], p["q"]
    F0 = _free_energy(s, q, 0.1)
    for bump in (np.sin(s) ** 2, np.sin(2 * s) ** 2, np.sin(s) ** 2 * np.cos(s)):
        for d in (1e-2, -1e-2):
            assert _free_energy(s, q + d * bump, 0.1) > F0


def test_isotropic_threshold_lc_half():
    """A nonzero q exists only for lc/R0 < 1/2; its amplitude^2 vanishes linearly there."""
    lcs = [0.47, 0.48, 0.49, 0.495]
    amp2, guess = [], None
    for lc in lcs:
        sol = es.solve_steady(es.Scene(nematic=True, lc=lc), steps=32, guess=guess)
        guess = sol
        amp2.append(sol.sample(201)["q"].max() ** 2)
    slope, icpt = np.polyfit(lcs, amp2, 1)
    lc_c = -icpt / slope
    assert abs(lc_c - 0.5) < 0.005, lc_c
    above = es.solve_steady(es.Scene(nematic=True, lc=0.6), steps=32, guess=guess)
    assert np.max(np.abs(above.sample(101)["q"])) < 1e-6


@pytest.mark.slow
def test_short_coherence_length_converges_from_the_sphere():
    """lc = 0.02 (issue 2's stiff list): from the sphere guess with the default mesh.
    Before the initial steps scaled with 1/lc, Newton's damping failed at 16 steps; with
    the graded pole chunks (session 11) it failed with 16 segments, hence the segments
    scale with 1/lc too."""
    s = es.solve_steady(es.Scene(la=1.0, zeta_cn=-1.0, lc=0.02))
    assert s.mesh.segments > 16 and s.mesh.steps >= 32
    assert float(s.error_estimate) <= 1e-6
    assert abs(float(s.fc)) <= float(s.error_estimate)
    p = s.sample(4001)
    mid = np.argmin(np.abs(p["s"] - float(s.L) / 2))
    assert abs(p["q"][mid] - 1.0) < 1e-2  # ordered bulk at lc << R
    assert abs(p["q"][0]) < 1e-8 and abs(p["q"][-1]) < 1e-8  # defects at the poles
