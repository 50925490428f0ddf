"""Against an independent implementation of the same equations (scipy solve_bvp)."""

import os
import sys

import numpy as np
import pytest

import epishell_jax as es

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
from scipy_baseline import solve_scipy  # noqa: E402

CASES = [
    dict(la=0.3, zeta=20.0, volume="free"),
    dict(la=0.3, zeta_c=3.0, volume="fixed"),
    # the paper's sigmoid profile (eq:sigmoidal), its d_s zeta terms included (~20 s from
    # an empty cache); the cases marked slow below keep the default run short (nematic
    # tension is checked in the free-volume case)
    dict(la=0.3, zeta_c=4.0, volume="fixed", profile="sigmoid", width=0.02),
    dict(la=0.5, zeta_c=3.0, volume="free"),
    # the authors' antisymmetric Gaussians (width la), with a tension and a bending part
    pytest.param(
        dict(la=0.2, zeta_c=2.0, volume="fixed", profile="gaussian"), marks=pytest.mark.slow
    ),
    pytest.param(
        dict(la=0.3, zeta=5.0, zeta_c=1.0, volume="free", profile="gaussian"),
        marks=pytest.mark.slow,
    ),
    dict(la=1.0, zeta_n=1.0, volume="free"),  # below the fold of this branch
    dict(la=0.5, zeta_n=2.0, volume="fixed"),  # a fixed-volume nematic scene (~25 s)
    dict(la=1.0, zeta_cn=-2.0, volume="free"),
    # nematic bending with fixed volume: a minute of the default run, so slow (the free
    # volume nematic bending case above stays in the default run)
    pytest.param(dict(la=1.0, zeta_cn=2.0, volume="fixed"), marks=pytest.mark.slow),
]


def _case_id(c):
    return "-".join(f"{k}{v}" for k, v in c.items())


@pytest.mark.parametrize("case", CASES, ids=lambda c: _case_id(c) if isinstance(c, dict) else None)
def test_matches_scipy_solve_bvp(case):
    ref = solve_scipy(**case, tol=1e-9, n_sample=101)
    assert ref["success"], ref["message"]
    # from the sphere; the larger nematic bending is reached by small steps (continuation)
    guess = None
    name = next((k for k in ("zeta_cn",) if k in case and abs(case[k]) > 1.5), None)
    if name is not None:
        for v in np.linspace(0.25, 1.0, 4)[:-1] * case[name]:
            guess = es.solve_steady(es.Scene(**{**case, name: float(v)}), guess=guess)
    sol = es.solve_steady(es.Scene(**case), rtol=1e-8, guess=guess)
    assert abs(float(sol.L) - ref["L"]) < 1e-5
    assert abs(float(sol.P) - ref["P"]) < 1e-5 * max(1.0, abs(ref["P"]))
    if ref["L1"] is not None:
        assert abs(float(sol.L1) - ref["L1"]) < 1e-5
    p = sol.sample(101)
    for k in ("x", "z", "psi", "s0"):
        assert np.max(np.abs(p[k] - ref[k])) < 1e-5, k
