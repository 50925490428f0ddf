"""Dynamics: the velocity BVP (against analytic solutions and scipy solve_bvp), the time
update, `evolve` (relaxation, conservation, stop reasons, batching, bad input)."""

import math
import os
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._collocation import surface as SU
from epishell_jax._collocation import velocity as V

sys.path.insert(0, os.path.dirname(__file__))
from _velocity_reference import ISO, analytic_surface, solve_reference  # noqa: E402


def _iso_scene(volume):
    p = ISO
    return es.Scene(
        la=p["la"],
        zeta0=p["zeta0"],
        zeta=p["dzeta"],
        zeta_c=p["dzeta_c"],
        width=p["width"],
        profile="sigmoid",
        volume=volume,
    )


@pytest.fixture(scope="module")
def surface65():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analytic_surface(65)


@pytest.fixture(scope="module")
def surface129():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analytic_surface(129)


def _solve(surf, scene, method="structured"):
    f = jax.jit(lambda su, sv: V.solve_velocity(su, scene.kind, sv, 1.0, method))
    return f(surf, scene.values())


# --------------------------------------------------------------------------------------
# velocity BVP


@pytest.mark.parametrize("volume", ["free", "fixed"])
def test_sphere_without_activity_has_zero_velocity(volume):
    surf = SU.sphere_surface(jnp.linspace(0.0, math.pi, 33))
    v = _solve(surf, es.Scene(volume=volume))
    # m_s^s = 2 kappa C = 4 on the unit sphere; everything else vanishes
    y = np.asarray(v.y)
    assert np.max(np.abs(np.delete(y, V.VF["mss"], axis=1))) < 1e-12
    assert np.max(np.abs(y[:, V.VF["mss"]] - 4.0)) < 1e-12
    assert abs(float(v.P)) < 1e-12 and abs(float(v.fc)) < 1e-12


@pytest.mark.parametrize("volume", ["free", "fixed"])
def test_homogeneous_tension_gives_uniform_radial_velocity(volume):
    # unit sphere, uniform zeta: t_s^s = zeta + 2 eta_b v_n and 2 t_s^s = P. Free volume:
    # P = -eta_V 4 pi v_n, so v_n = -zeta / (2 eta_b + 2 pi eta_V); fixed: v_n = 0, P = 2 zeta
    zeta = 3.0
    scene = es.Scene(zeta=zeta, volume=volume)
    v = _solve(SU.sphere_surface(jnp.linspace(0.0, math.pi, 33)), scene)
    vn = np.asarray(v.y[:, V.VF["vn"]])
    if volume == "free":
        a = -zeta / (2.0 + 2.0 * math.pi * 1e-4)
        P = 2 * (zeta + 2 * a)
    else:
        a, P = 0.0, 2 * zeta
    assert np.max(np.abs(vn - a)) < 1e-9  # roundoff of the structured elimination
    assert np.max(np.abs(np.asarray(v.y[:, V.VF["vs"]]))) < 1e-9
    assert abs(float(v.P) - P) < 1e-9 * max(1.0, abs(P))
    # dV/dt = 2 pi int x v_n: quadrature on the 33-node spline of x, O(h^4) ~ 1e-7
    assert abs(float(v.dVdt) - 4 * math.pi * a) < 1e-6 * max(1.0, abs(4 * math.pi * a))


@pytest.mark.parametrize("volume", ["fixed", "free"])
def test_velocity_matches_scipy_solve_bvp(surface129, volume):
    """The same linear BVP (same spline surface) by scipy solve_bvp with the paper's pole
    limits, converged to its residual tolerance 1e-5 (at 1e-6 scipy's residual control
    does not converge near the north pole: it exceeds max_nodes, status 1)."""
    s, Y = surface129
    scene = _iso_scene(volume)
    v = _solve(SU.Surface(jnp.asarray(s), jnp.asarray(Y)), scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref, zc = solve_reference(s, Y, ISO, volume == "fixed", tol=1e-5, max_nodes=20000)
    assert ref.status == 0, ref.message
    yr = ref.sol(s)[:6].T
    y = np.asarray(v.y)
    err = np.abs(y - yr) / np.abs(yr).max(axis=0)
    assert err.max() < 1e-6, err.max(axis=0)  # measured 8.0e-8 (fixed), 5.7e-8 (free)
    assert abs(float(v.P) - ref.p[0]) < 1e-6 * abs(ref.p[0])  # measured 5e-12
    # f^c ~ -4e-5 here measures the force imbalance of the spline surface itself (zero on
    # an exact surface); the two agree on it to the reference's own accuracy at its
    # residual tolerance 1e-5 (measured 9.8e-9 fixed, 1.3e-8 free)
    assert abs(float(v.fc) - ref.p[1]) < 3e-8
    assert abs(float(v.zc) - zc) < 1e-12


def test_structured_solve_equals_dense(surface65):
    s, Y = surface65
    surf = SU.Surface(jnp.asarray(s), jnp.asarray(Y))
    scene = _iso_scene("fixed")
    a, b = _solve(surf, scene, "structured"), _solve(surf, scene, "dense")
    scale = np.abs(np.asarray(b.y)).max(axis=0)
    assert np.max(np.abs(np.asarray(a.y) - np.asarray(b.y)) / scale) < 1e-9
    assert abs(float(a.P) - float(b.P)) < 1e-9 * abs(float(b.P))


def test_velocity_converges_at_fourth_order():
    """Self-convergence on the analytic test surface: the error is spline-limited,
    O(h^4) (collocation alone is O(h^6) at the nodes)."""
    scene = _iso_scene("fixed")
    ns = (33, 65, 129, 257)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sols = {}
        for n in ns + (513,):
            s, Y = analytic_surface(n)
            sols[n] = np.asarray(_solve(SU.Surface(jnp.asarray(s), jnp.asarray(Y)), scene).y)
    fine = sols[513]
    errs = [np.max(np.abs(sols[n] - fine[:: (512 // (n - 1))])) / np.max(np.abs(fine)) for n in ns]
    order = -np.polyfit(np.log(np.array(ns) - 1.0), np.log(errs), 1)[0]
    assert 3.6 < order < 4.6, (errs, order)
    assert errs[-1] < 1e-8


# --------------------------------------------------------------------------------------
# evolve


#: the paper's Euler scheme (not the default RKC one): the stored reference below is of
#: that scheme; the batched test runs the same settings
TENSION_RUN = dict(
    t_end=0.2, save_every=0.02, nodes=33, tol_t=1e-4, scheme="doubling", extrapolate=False
)


@pytest.fixture(scope="module")
def tension_run():
    return es.evolve(es.Scene(zeta=50.0), **TENSION_RUN)


def test_homogeneous_tension_relaxes_to_the_predicted_radius(tension_run):
    # App. "Isotropic active tension", free volume, la = L0: u = -zeta / (2K) and
    # R = R0 sqrt(1 + u)
    tr = tension_run
    assert tr.stop_reason == "relaxed"
    R_pred = math.sqrt(1.0 - 50.0 / 2000.0)
    z = tr.fields["z"][-1]
    R = 0.5 * (z[-1] - z[0])
    assert abs(R - R_pred) < 2e-6
    assert abs(tr.observables["equator_radius"][-1] - R_pred) < 2e-6
    assert np.max(np.abs(tr.fields["u"][-1] + 50.0 / 2000.0)) < 1e-6
    # a sphere: x = R sin(s / R)
    s = tr.s[-1]
    assert np.max(np.abs(tr.fields["x"][-1] - R * np.sin(s / R))) < 1e-5
    # with eta_V, P -> 0 at relaxation
    assert abs(tr.observables["P"][-1]) < 1e-7


def test_the_stepping_kernel_compiles_once_per_run(tension_run):
    # the state the kernel returns has exactly the types of the state it was given (no
    # weakly typed scalars), so the run's 10 save intervals reuse one compilation; a
    # mismatch recompiled it on the second interval (~11 s of a kind's first run)
    from epishell_jax._dynamics import evolve as ev

    adv, _ = ev._kernels(tension_run.scene.kind, ev.kernel_options(tension_run.options), None, 1)
    assert adv._cache_size() == 1


def test_sphere_without_activity_stays_a_sphere():
    tr = es.evolve(es.Scene(), t_end=0.1, save_every=0.05, nodes=33)
    assert tr.stop_reason == "relaxed"
    assert np.max(np.abs(tr.fields["x"][-1] - np.sin(tr.s[-1]))) < 1e-12
    assert np.max(np.abs(tr.observables["max_vn"])) < 1e-12


def test_bad_input_raises_before_compiling(monkeypatch):
    import epishell_jax._dynamics.evolve as ev

    def boom(*a, **k):  # every compilation of evolve goes through _kernels
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(ev, "_kernels", boom)
    with pytest.raises(ValueError, match="t_end"):
        es.evolve(es.Scene(), t_end=-1.0)
    with pytest.raises(ValueError, match="tol_t"):
        es.evolve(es.Scene(), t_end=1.0, tol_t=0.0)
    with pytest.raises(ValueError, match="stop"):
        es.evolve(es.Scene(), t_end=1.0, stop=("bogus",))
    with pytest.raises(ValueError, match="profile"):
        es.evolve(es.Scene(la=0.3, zeta_c=1.0), t_end=1.0)
    with pytest.raises(ValueError, match="lc"):  # nematic: no ordered state for lc >= 1/2
        es.evolve(es.Scene(zeta_n=1.0, lc=0.5), t_end=1.0)
    with pytest.raises(ValueError, match="nodes"):
        es.evolve(es.Scene(), t_end=1.0, nodes=3)
    with pytest.raises(ValueError, match="eta_cb"):
        es.evolve(es.Scene(eta_cb=0.0), t_end=1.0)
    for bad, match in (
        (dict(nodes=3), "nodes"),
        (dict(remesh=0.5), "remesh"),
        (dict(stop="x"), "stop"),
    ):
        with pytest.raises(ValueError, match=match):
            es.EvolveOptions(**bad)
    with pytest.raises(ValueError, match="options"):
        es.evolve(es.Scene(), t_end=1.0, options={"nodes": 33})


@pytest.fixture(scope="module")
def bending_run():
    scene = es.Scene(la=0.3, zeta_c=10.0, profile="sigmoid", volume="fixed")
    # given as EvolveOptions (the other runs use the keywords): the stored-reference test
    # below checks that both paths give the same trajectory
    opts = es.EvolveOptions(save_every=0.025, nodes=33, scheme="doubling", extrapolate=False)
    return es.evolve(scene, t_end=0.05, options=opts, tol_t=1e-4)


def test_fixed_volume_and_centroid_are_held(bending_run):
    tr = bending_run
    assert tr.stop_reason == "t_end"
    # the conserved volume is that of the discrete initial sphere (4 pi / 3 to ~1e-6 on
    # 33 nodes)
    vol = tr.observables["volume"]
    assert abs(vol[0] - 4 * math.pi / 3) < 1e-5
    assert np.max(np.abs(vol - vol[0])) / vol[0] < 1e-8
    # the shape did change
    assert np.max(np.abs(tr.fields["C"][-1] - 2.0)) > 1.0
    # the centroid: dz_c/dt = 0 holds for the velocity, the Euler secant step moves it
    # at O(dt^2) per step
    zc = tr.observables["zc"]
    assert np.max(np.abs(zc - zc[0])) < 1e-4
    assert np.max(np.abs(tr.observables["dVdt"])) < 1e-9


def test_trajectory_round_trip(tension_run, tmp_path):
    """`to_netcdf` then `es.load` gives back every array and the stop reason."""
    tension_run.to_netcdf(tmp_path / "t.nc")
    back = es.load(tmp_path / "t.nc")
    assert isinstance(back, es.Trajectory) and back.summary() == tension_run.summary()
    for name in ("t", "saved", "s", "t_stop", "steps", "rejected", "remeshes"):
        a, b = getattr(tension_run, name), getattr(back, name)
        assert np.array_equal(np.asarray(a), np.asarray(b)), name
    for group in ("fields", "velocity", "observables"):
        a, b = getattr(tension_run, group), getattr(back, group)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    assert back.options == tension_run.options and back.scene == tension_run.scene
    # the run's public options, save_every resolved
    o = tension_run.options
    assert isinstance(o, es.EvolveOptions)
    assert (o.nodes, o.tol_t, o.extrapolate, o.save_every) == (33, 1e-4, False, 0.02)


def test_batched_lane_equals_single(tension_run, tmp_path):
    batch = es.stack_scenes([es.Scene(zeta=50.0), es.Scene(zeta=20.0)])
    tb = es.evolve(batch, **TENSION_RUN)
    tb.to_netcdf(tmp_path / "batch.nc")
    back = es.load(tmp_path / "batch.nc")
    assert back.batched and back.stop_reason == tb.stop_reason
    np.testing.assert_array_equal(back.fields["x"], tb.fields["x"])
    assert back[1].summary() == tb[1].summary()
    assert tb.stop_reason == ["relaxed", "relaxed"]
    lane = tb[0]
    n = tension_run.t.shape[0]
    assert np.max(np.abs(lane.fields["x"][:n] - tension_run.fields["x"])) < 1e-12
    assert int(lane.steps) == int(tension_run.steps)
    # the other lane relaxes to its own radius
    z = tb[1].fields["z"][-1]
    assert abs(0.5 * (z[-1] - z[0]) - math.sqrt(1 - 20.0 / 2000.0)) < 2e-6


def test_evolve_cli_netcdf_and_snapshots(tmp_path):
    import json

    import xarray as xr
    from typer.testing import CliRunner

    from epishell_jax.cli import app

    out, png = tmp_path / "t.nc", tmp_path / "t.png"
    res = CliRunner().invoke(
        app,
        [
            "evolve",
            "--la",
            "1",
            "--zeta",
            "50",
            "--t-end",
            "0.2",
            "--save-every",
            "0.02",
            "--nodes",
            "33",
            "--json",
            "--out",
            str(out),
            "--plot",
            str(png),
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["stop_reason"] == "relaxed"
    assert abs(summary["equator_radius"] - math.sqrt(1 - 50 / 2000)) < 2e-6
    ds = xr.open_dataset(out)
    assert ds["x"].dims == ("time", "node") and ds["x"].shape[1] == 33
    assert es.load(out).stop_reason == "relaxed"
    assert png.stat().st_size > 1000
    res = CliRunner().invoke(app, ["evolve", "--la", "0.3", "--zeta-c", "1", "--profile", "step"])
    assert res.exit_code == 2 and "profile" in res.output


def test_bending_run_relaxes_to_the_steady_state():
    """la = 0.3, zeta_c = 10 (sigmoid), fixed volume, at the defaults: the default run's
    guard of a relaxation to the steady state (Delta_shape, P, volume; ~65 s in the
    default run, a third of it compiling the kernel).

    Measured (129 nodes, Euler at tol_t = 1e-4): relaxed (max |v_n| < 1e-4) at t = 0.137,
    Delta_shape = 5.9e-6 against `solve_steady`, |P - P_steady| / P = 9e-5, f^c / P =
    -1.8e-6. On 65 nodes (extrapolated, tol_t 1e-3) the sigmoid transition is
    under-resolved and the run stalls at max |v_n| ~ 3e-4 with Delta_shape 6.5e-4; on 97
    nodes it relaxes at t = 0.136 (Delta_shape 6.0e-6), on 129 at t = 0.138 (1.6e-6).
    The paper's case zeta_c = 80.73 is not run here: solve_steady
    does not reach that folded shape from the sphere without continuation."""
    scene = es.Scene(la=0.3, zeta_c=10.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(scene, t_end=2.0, save_every=0.05)
    assert tr.stop_reason == "relaxed"
    st = es.solve_steady(scene, rtol=1e-8)
    assert es.delta_shape(tr.final, st) < 1e-5  # 1.6e-6 measured at the defaults
    P, fc = tr.observables["P"][-1], tr.observables["fc"][-1]
    assert abs(P - float(st.P)) < 1e-3 * float(st.P)
    assert abs(fc / P) < 1e-4
    vol = tr.observables["volume"]
    assert np.max(np.abs(vol - vol[0])) / vol[0] < 1e-8


def test_trajectories_equal_the_stored_reference(bending_run, tension_run):
    """The final shapes of the two runs above against those of the code before the
    velocity solve was restructured (tests/data/dynamics_reference.npz, written by commit
    e8ef3c1): the same discretisation solved differently, so equal to roundoff."""
    ref = np.load(os.path.join(os.path.dirname(__file__), "data", "dynamics_reference.npz"))
    for name, tr in (("bending", bending_run), ("tension", tension_run)):
        f = tr.final
        assert int(tr.steps) == int(ref[f"{name}_steps"])
        for k in ("s", "x", "z"):
            assert np.max(np.abs(f[k] - ref[f"{name}_{k}"])) < 1e-8, (name, k)
