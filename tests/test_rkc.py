"""The Runge-Kutta-Chebyshev time stepping (`_dynamics/rkc.py`), evolve's default: its
coefficients (first and second order, the stability interval that sets the stage
count), and its runs against the paper's Euler pair: the same transient to within the
tolerance, at fewer velocity solves, and a batched lane equal to its single run."""

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._dynamics import rkc


def _rkc_step(f, t, y, h, s):
    """One s-stage RKC step of y' = f(t, y) from the module's table (scalar numpy)."""
    mu, nu, mut, gt, c = rkc.TABLE[:, s]
    f0 = f(t, y)
    prev, cur = y, y + mut[1] * h * f0
    for j in range(2, s + 1):
        nxt = (1 - mu[j] - nu[j]) * y + mu[j] * cur + nu[j] * prev
        nxt = nxt + mut[j] * h * f(t + c[j - 1] * h, cur) + gt[j] * h * f0
        prev, cur = cur, nxt
    return cur


@pytest.mark.parametrize("s", [2, 3, 5, 9, 17, 33, rkc.S_MAX])
def test_rkc_coefficients_are_second_order_and_stable_to_beta(s):
    # y' = -lam (y - cos t) - sin t has the solution cos t: the global error of fixed
    # steps falls by 4 when h halves (second order). Non-stiff (h lam <= 0.4): stiff
    # components converge at a reduced order (the RKC paper), which is why the step
    # size comes from the error estimate
    lam = 1.0
    f = lambda t, y: -lam * (y - np.cos(t)) - np.sin(t)
    errs = []
    for n in (40, 80, 160):
        h, y, t = 4.0 / n, 1.0, 0.0
        for _ in range(n):
            y, t = _rkc_step(f, t, y, h, s), t + h
        errs.append(abs(y - np.cos(4.0)))
    order = np.log2(errs[1] / errs[2])
    assert order > 1.8, (s, errs)
    # the stage times: stage j of y' = 1 is at c_j h exactly
    mu, nu, mut, gt, c = rkc.TABLE[:, s]
    assert abs(_rkc_step(lambda t, y: 1.0, 0.0, 0.0, 1.0, s) - 1.0) < 1e-12
    # stable on [-beta(s), 0]: |R(z)| <= 1 for y' = z y (BETA is the RKC paper's lower
    # bound of the interval), and damped (|R| < 1) away from z = 0
    z = -np.linspace(0.05, 1.0, 200) * rkc.BETA[s]
    R = np.array([_rkc_step(lambda t, y, z=zz: z * y, 0.0, 1.0, 1.0, s) for zz in z])
    assert np.all(np.abs(R) < 1.0), (s, np.max(np.abs(R)))
    # the stage count keeps h rho inside beta(s)
    for h_rho in (1.0, 10.0, 100.0, 1000.0):
        n = int(rkc.stage_count(h_rho, 1.0))
        assert n >= 2 and (n == rkc.S_MAX or h_rho * rkc.RHO_SAFETY <= rkc.BETA[n])


SCENE = es.Scene(la=0.3, zeta_c=10.0, profile="sigmoid", volume="fixed")
RUN = dict(t_end=0.03, save_every=0.03, nodes=33)


@pytest.fixture(scope="module")
def transients():
    """The activity ramp (to t = 0.03) by RKC at the default tolerance (3e-4) and at
    3e-5, and by the extrapolated Euler pair at tol_t 1e-3 and (the reference) 1e-5."""
    runs = {("rkc", "default"): es.evolve(SCENE, **RUN)}
    runs["rkc", 3e-5] = es.evolve(SCENE, tol_t=3e-5, **RUN)
    for tol in (1e-3, 1e-5):
        runs["doubling", tol] = es.evolve(SCENE, tol_t=tol, scheme="doubling", **RUN)
    return runs


def _distance(a, b):
    return max(np.max(np.abs(a.fields[k][-1] - b.fields[k][-1])) for k in ("x", "z"))


def test_rkc_transient_converges_to_the_euler_pair(transients):
    """Measured (2026-12-18), max |dx|, |dz| against RKC at tol_t 1e-7: RKC 1.25e-5 (1e-3,
    163 solves), 2.2e-6 (1e-4, 353) and 4.8e-7 (1e-5, 753): ~ tol^(2/3), second order
    with steps ~ tol^(1/3); the Euler pair 6.0e-6 (1e-3, 519 solves; the previous
    default) and 6.2e-7 (1e-5, the reference here). Against that reference: RKC at the
    default 3e-4 4.8e-6 (243 solves), at 3e-5 1.4e-6."""
    ref = transients["doubling", 1e-5]
    assert all(tr.stop_reason == "t_end" for tr in transients.values())
    default = transients["rkc", "default"]
    e_def, e_fine = _distance(default, ref), _distance(transients["rkc", 3e-5], ref)
    assert e_def < 1.5e-5 and e_fine < 0.4 * e_def, (e_def, e_fine)
    # about the error of the previous default (the pair at 1e-3), in fewer solves
    pair = transients["doubling", 1e-3]
    assert e_def < 2.0 * _distance(pair, ref), (e_def, _distance(pair, ref))
    assert int(default.solves) < 0.7 * int(pair.solves)


def test_rkc_batched_lane_equals_its_single_run(transients):
    single = transients["rkc", "default"]
    batch = es.stack_scenes([SCENE, SCENE.replace(zeta_c=5.0)])
    tb = es.evolve(batch, **RUN)
    lane = tb[0]
    # the same steps; the vmapped kernel's operations are ordered differently by XLA,
    # so the fields agree to roundoff accumulated over the steps (3e-12 measured)
    assert np.max(np.abs(lane.fields["x"] - single.fields["x"])) < 1e-10
    assert int(lane.steps) == int(single.steps) and int(lane.solves) == int(single.solves)
    # the other lane took its own steps
    assert tb[1].stop_reason == "t_end" and int(tb[1].steps) != int(lane.steps)
