"""Convergence order, pole cut-off independence, batches, gradients, invariants."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import epishell_jax as es

BENDING = es.Scene(la=0.3, zeta_c=2.0, volume="fixed")
TENSION = es.Scene(la=0.3, zeta=20.0, volume="free")


def test_fixed_volume_invariants():
    sol = es.solve_steady(BENDING, rtol=1e-8)
    assert sol.success
    assert abs(float(sol.volume) - 4 * np.pi / 3) < 1e-10
    assert abs(float(sol.fc)) <= float(sol.error_estimate)
    assert float(sol.error_estimate) <= 1e-8


# ~140 s of compilation (seven meshes); the cheap guard of the default run is the
# error-estimate test below
@pytest.mark.slow
def test_convergence_orders():
    """The RK4 solution (extrapolate=False) converges at order 4; the Richardson-
    extrapolated unknowns (the default) at order >= 5, and >= 1000x closer to the
    reference on the same mesh (measured: 2.3e-8, 6.1e-10 against 1.3e-4, 6.2e-6 at 8
    and 16 steps; 3.9e-7 at 32 for RK4)."""
    ref = es.solve_steady(BENDING, steps=128, max_steps_per_segment=128, rtol=1e-14, throw=False)
    errs, raw_errs, hs = [], [], []
    for n in (8, 16, 32):
        # the extrapolated solution at 8 and 16 steps only (at 32 its error, ~1e-11,
        # nears the reference's own)
        for ex, out in ((False, raw_errs), (True, errs)) if n < 32 else ((False, raw_errs),):
            sol = es.solve_steady(
                BENDING, steps=n, max_steps_per_segment=n, rtol=1.0, extrapolate=ex
            )
            out.append(abs(float(sol.L) - float(ref.L)) + abs(float(sol.P) - float(ref.P)))
        hs.append(1.0 / n)
    slope = np.polyfit(np.log(hs), np.log(raw_errs), 1)[0]
    assert 3.5 < slope < 4.6, (slope, raw_errs)
    slope = np.log(errs[0] / errs[1]) / np.log(2.0)
    assert 4.8 < slope < 7.0, (slope, errs)
    assert all(e < r / 1000 for e, r in zip(errs, raw_errs, strict=False)), (errs, raw_errs)


def _named_error(sol, ref):
    """max |v - v_ref| / (1 + |v_ref|) over the named unknowns (the estimate's measure)."""
    out = 0.0
    for f in ("L", "L1", "P", "pole_distance"):
        a, b = getattr(sol, f), getattr(ref, f)
        if a is not None:
            out = max(out, abs(float(a) - float(b)) / (1 + abs(float(b))))
    return out


# BENDING at 16 steps (~70 s, one more mesh to compile) and TENSION (51 s) run with
# -m slow; in the default run test_sphere_tension checks the estimate against the exact
# homogeneous sphere at four tensions, test_error_control over 12 scenes, and
# test_reproduce the patterned tension (this scene's kind) against its exact rescaling
@pytest.mark.parametrize(
    "scene,steps",
    [
        pytest.param(BENDING, 16, marks=pytest.mark.slow),
        (BENDING, 8),
        pytest.param(TENSION, 8, marks=pytest.mark.slow),
    ],
)
def test_error_estimate_bounds_the_true_error(scene, steps):
    """RK4 (extrapolate=False): the estimate is the solution's error within 2x and not
    50x pessimistic. extrapolate="full": the estimate (three levels of steps) bounds the
    extrapolated solution's error, is >= 100x below the RK4 estimate and within 100x
    of the true error. (TENSION at 8 steps is the case where one chord iteration on the
    extrapolated system was needed: without it the error was 16x the estimate.)"""
    ref = es.solve_steady(scene, steps=128, max_steps_per_segment=128, rtol=1e-14, throw=False)
    sol = es.solve_steady(
        scene, steps=steps, max_steps_per_segment=steps, rtol=1.0, extrapolate=False
    )
    true = _named_error(sol, ref)
    assert true <= 2 * float(sol.error_estimate)
    assert float(sol.error_estimate) < 50 * true
    ex = es.solve_steady(
        scene, steps=steps, max_steps_per_segment=steps, rtol=1.0, extrapolate="full"
    )
    true_ex = _named_error(ex, ref)
    assert true_ex <= float(ex.error_estimate) <= 100 * true_ex
    assert float(ex.error_estimate) <= float(sol.error_estimate) / 100


def test_sample_is_as_accurate_between_the_integration_points_as_at_them():
    """`sample` interpolates the dense output by cubic Hermite pieces (values and the
    shape equations' slopes): at 8 RK4 steps its error against a 128-step solution, on
    a dense grid on both sides of L1, is that of the integration points themselves
    (within 10 %; a cubic spline through the values alone was up to 14x worse on the
    passive side: v 4.2e-6 against 2.9e-7 at the points, zeta_c = 4)."""
    from epishell_jax._discretisation.sampling import _halves, half_interpolants

    ref = es.solve_steady(BENDING, steps=128, max_steps_per_segment=128, rtol=1e-14, throw=False)
    sol = es.solve_steady(BENDING, steps=8, max_steps_per_segment=8, rtol=1.0, extrapolate=False)
    L1, L, L1r, Lr = (float(v) for v in (sol.L1, sol.L, ref.L1, ref.L))
    fine = half_interpolants(ref)
    for h, ((ss, yy, _), (interp, _, (lo, hi))) in enumerate(
        zip(_halves(sol), half_interpolants(sol), strict=True)
    ):
        # the same material point of the reference: s mapped half by half (L1, L fixed)
        to_ref = (
            (lambda s: s * L1r / L1)
            if h == 0
            else (lambda s: L1r + (s - L1) * (Lr - L1r) / (L - L1))
        )
        at_points = np.max(np.abs(yy - fine[h][0](to_ref(ss))), axis=0)
        sd = np.linspace(lo, hi, 20001)
        between = np.max(np.abs(interp(sd) - fine[h][0](to_ref(sd))), axis=0)
        assert np.all(between <= 1.1 * at_points + 1e-13), (h, between, at_points)
        assert np.max(at_points) > 1e-7  # a coarse mesh: the check has teeth
    p = sol.sample(2001)
    np.testing.assert_allclose(p["s"][[0, -1]], [0.0, L])
    assert p["x"][0] == 0.0 and abs(p["x"][-1]) < 1e-12


def test_independent_of_pole_cutoff():
    a = es.solve_steady(BENDING, eps=1e-5, steps=32)
    b = es.solve_steady(BENDING, eps=1e-6, steps=32)
    # error_estimate is max |error| / (1 + |value|) over the unknowns
    tol = max(float(a.error_estimate), float(b.error_estimate))
    for f in ("L", "L1", "P", "pole_distance"):
        va, vb = float(getattr(a, f)), float(getattr(b, f))
        assert abs(va - vb) / (1 + abs(va)) < tol, f


def test_batch_equals_singles_and_failed_lane_is_isolated(tmp_path, monkeypatch):
    from epishell_jax._solver.sharding import package_devices
    from epishell_jax._steady import kernel

    zs = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
    scenes = [es.Scene(la=0.3, zeta_c=z, volume="fixed") for z in zs]
    # an isotropic tension beyond 2K contracts the active region past a point: no solution
    bad = es.Scene(la=0.3, zeta_c=1.0, zeta=2500.0, volume="fixed")
    batch = es.stack_scenes([*scenes[:3], bad, *scenes[3:]])
    shared, devices = [], []
    auto, put = kernel._auto_sharded, kernel.put_lanes
    monkeypatch.setattr(kernel, "_auto_sharded", lambda *a: shared.append(auto(*a)) or shared[-1])
    monkeypatch.setattr(kernel, "put_lanes", lambda a, n, p: devices.append(n) or put(a, n, p))
    sols = es.solve_steady(batch, steps=32, rtol=1e-6)
    # with the package's CPU devices (one a core) the 8 lanes are shared over two of
    # them, 4 a device (their kernel's LAPACK calls are small enough, see lapack_guard)
    if package_devices(2) >= 2:
        assert shared and shared[0] is not None and devices[0] == 2
    assert len(sols) == 8
    ok = np.asarray(sols.success)
    assert not ok[3] and ok[[0, 1, 2, 4, 5, 6, 7]].all()
    assert sols[3].result != es.RESULTS.successful
    # on a CPU each lane is a single solve (`lanes_mode` "map"), in another program
    for i, sc in zip([0, 1, 2, 4, 5, 6, 7], scenes, strict=True):
        single = es.solve_steady(sc, steps=32, rtol=1e-6)
        assert abs(float(sols[i].L) - float(single.L)) < 1e-10
        assert abs(float(sols[i].P) - float(single.P)) < 1e-9 * (1 + abs(float(single.P)))
    with pytest.raises(es.SolverError):
        es.solve_steady(bad, steps=32)
    # the batch, failed lane included, comes back from its file array for array
    sols.to_netcdf(tmp_path / "batch.nc")
    back = es.load(tmp_path / "batch.nc")
    assert back.batched and list(np.asarray(back.success)) == list(ok)
    for x, y in zip(jax.tree.leaves(sols), jax.tree.leaves(back), strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
    assert back[3].message == sols[3].message


def test_vmapped_lanes_equal_mapped_lanes(monkeypatch):
    """The vectorised lanes (GPUs) against the mapped ones (CPUs): the vmapped lanes
    choose chord steps or linearisations for the whole batch, a mapped lane for itself,
    so the two stop at different iterates, both within Newton's tolerance (1e-3 rtol =
    1e-9 relative) of the same discrete root; a failed lane fails in both."""
    from epishell_jax._steady import kernel

    scenes = [es.Scene(la=la, zeta_c=2.0, volume="fixed") for la in (0.2, 0.5)]
    bad = es.Scene(la=0.3, zeta_c=1.0, zeta=2500.0, volume="fixed")
    batch = es.stack_scenes([scenes[0], bad, scenes[1]])
    mapped = es.solve_steady(batch, steps=8, rtol=1e-6)
    monkeypatch.setattr(kernel, "lanes_mode", lambda: "vmap")
    vmapped = es.solve_steady(batch, steps=8, rtol=1e-6)
    assert list(np.asarray(mapped.success)) == list(np.asarray(vmapped.success)) == [1, 0, 1]
    for i in (0, 2):
        assert mapped[i].mesh == vmapped[i].mesh
        assert abs(float(mapped[i].L) - float(vmapped[i].L)) < 1e-10
        P = float(mapped[i].P)
        assert abs(P - float(vmapped[i].P)) < 1e-9 * (1 + abs(P))


SHARDED = """
import sys, numpy as np, jax, epishell_jax as es
assert jax.device_count() == 4
zs = [0.5, 1.0, 1.5, 2.0, 2.5]
scenes = [es.Scene(la=0.3, zeta_c=z, volume="fixed") for z in zs]
bad = es.Scene(la=0.3, zeta_c=1.0, zeta=2500.0, volume="fixed")
sols = es.solve_steady(es.stack_scenes([*scenes[:2], bad, *scenes[2:]]), steps=16,
                       rtol=1.0)
assert len(sols.L.sharding.device_set) == 4  # the lanes were sharded
np.save(sys.argv[1], np.stack([np.asarray(sols.L), np.asarray(sols.P),
                               np.asarray(sols.result._value)]))
"""


# ~75 s; the default run keeps the sharded diagram (tests/test_diagram.py)
@pytest.mark.slow
def test_batch_sharded_over_four_host_devices(tmp_path):
    """With 4 (host) devices a batch of 6 lanes is sharded (padded to 8); every lane,
    the failed one included, equals the one-device batch."""
    import subprocess
    import sys

    out = tmp_path / "sharded.npy"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    subprocess.run([sys.executable, "-c", SHARDED, str(out)], check=True, env=env, timeout=900)
    zs = [0.5, 1.0, 1.5, 2.0, 2.5]
    scenes = [es.Scene(la=0.3, zeta_c=z, volume="fixed") for z in zs]
    bad = es.Scene(la=0.3, zeta_c=1.0, zeta=2500.0, volume="fixed")
    sols = es.solve_steady(es.stack_scenes([*scenes[:2], bad, *scenes[2:]]), steps=16, rtol=1.0)
    L, P, res = np.load(out)
    ok = res == es.RESULTS.successful._value
    assert not ok[2] and ok[[0, 1, 3, 4, 5]].all()
    np.testing.assert_array_equal(res, np.asarray(sols.result._value))
    np.testing.assert_allclose(L[ok], np.asarray(sols.L)[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(P[ok], np.asarray(sols.P)[ok], rtol=1e-12, atol=1e-12)


@pytest.mark.slow  # tests/test_gradients.py covers dL/dzeta_c (and more) in the default run
def test_grad_matches_central_difference():
    base = es.solve_steady(BENDING, rtol=1e-9)

    def L_of(zc):
        return es.solve_steady(BENDING.replace(zeta_c=zc), guess=base).L

    g = jax.grad(L_of)(jnp.asarray(2.0))
    h = 1e-4
    fd = (float(L_of(2.0 + h)) - float(L_of(2.0 - h))) / (2 * h)
    assert abs(float(g) - fd) <= 1e-5 * abs(fd)
