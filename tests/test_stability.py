"""Linear stability of steady shapes (`es.stability`): the breathing mode of the sphere
against its closed form, mesh convergence, the change of stability at a fold, bad input."""

import numpy as np
import pytest

import epishell_jax as es

ZETA = 10.0  # homogeneous isotropic tension of the sphere scene


@pytest.fixture(scope="module")
def sphere():
    return es.solve_steady(es.Scene(la=1.0, zeta=ZETA, volume="free"))


def breathing_rate(scene) -> float:
    """The sphere's uniform radial mode R = R* + delta, derived from the paper's laws.

    Normal force balance of a sphere with v^s = t_n^s = 0 (eq:dyneq_tns): P = C t_s^s
    with C = 2 / R and t_s^s = 2 K u + zeta + eta_b C v_n (eq:tension_constitutive,
    isotropic dilation), u = R^2 - 1 (R0 = 1), v_n = d delta / dt, and the free-volume
    law P = -eta_V dV/dt = -eta_V 4 pi R^2 v_n. At the steady state 2 K u* + zeta = 0;
    to first order in delta: -eta_V 4 pi R^2 delta' = (2 / R) (4 K R delta + 2 eta_b
    delta' / R), so delta' = lambda delta with lambda = -2 K / (pi eta_V R^2 + eta_b / R^2).
    """
    K, eta_b, eta_V = float(scene.K), float(scene.eta_b), float(scene.eta_V)
    R2 = 1.0 - float(scene.zeta) / (2 * K)
    return -2 * K / (np.pi * eta_V * R2 + eta_b / R2)


def test_sphere_breathing_mode_matches_its_closed_form(sphere):
    """The uniform mode's rate to 1e-6 (measured: 1e-12), every rate negative, the
    translation removed."""
    lam = breathing_rate(sphere.scene)
    spec = es.stability(sphere, n=16, nodes=65)
    k = np.argmin(np.abs(spec.eigenvalues - lam))
    assert abs(spec.eigenvalues[k] - lam) <= 1e-6 * abs(lam), (spec.eigenvalues[k], lam)
    # the uniform mode: h constant, no tangential motion
    assert np.ptp(spec.h[k]) < 1e-6 and np.max(np.abs(spec.w[k])) < 1e-6
    assert spec.stable and spec.n_unstable == 0
    assert np.all(spec.eigenvalues.real < 0)
    # no zero rate is left: the translation was removed
    assert np.min(np.abs(spec.eigenvalues)) > 1.0
    # the leading rates are the shape modes l = 2, 3, 4 (-11.313, -45.495, -92.498 at
    # 129 nodes and more, see the slow test below)
    np.testing.assert_allclose(spec.eigenvalues[:3].real, [-11.313, -45.495, -92.498], rtol=1e-4)
    assert spec.residual < 1e-8


@pytest.mark.slow
def test_sphere_rates_converge_as_the_nodes_are_refined(sphere):
    """The leading rates at 65, 129, 257 and 513 nodes: the differences fall at the
    collocation's order (measured ~4), and more series terms change nothing on the
    sphere (its modes are trigonometric polynomials)."""
    rates = [es.stability(sphere, n=16, nodes=m).eigenvalues[:4].real for m in (65, 129, 257, 513)]
    d = [np.max(np.abs(a - b)) for a, b in zip(rates[:-1], rates[1:], strict=True)]
    order = np.log2(np.array(d[:-1]) / np.array(d[1:]))
    print("differences", d, "observed order", order)
    assert np.all(order > 3.0), (d, order)
    more = es.stability(sphere, n=32, nodes=129).eigenvalues[:4].real
    np.testing.assert_allclose(more, rates[1], rtol=1e-9)


def test_spectrum_round_trips_through_netcdf(sphere, tmp_path):
    spec = es.stability(sphere, n=16, nodes=65)
    path = tmp_path / "spectrum.nc"
    spec.to_netcdf(path)
    back = es.load(path)
    assert isinstance(back, es.Spectrum)
    np.testing.assert_array_equal(back.eigenvalues, spec.eigenvalues)
    np.testing.assert_array_equal(back.h, spec.h)
    assert back.n_unstable == spec.n_unstable and back.scene == spec.scene
    png = tmp_path / "modes.png"
    es.plot.save(spec.plot(modes=3), str(png))
    assert png.stat().st_size > 1000


def test_stability_changes_by_one_mode_across_a_fold(tmp_path):
    """App. "Change of stability at a fold in a solution branch": along a free-volume
    bending branch (la = 0.35, sigmoid profile, `stability=True`) the rows before the fold
    are stable and those after it have exactly one unstable mode."""
    sc = es.Scene(la=0.35, zeta_c=0.0, volume="free", profile="sigmoid")
    br = es.continue_branch(sc, "zeta_c", 40.0, max_steps=300, stability=True)
    fold = br.event("fold")
    assert fold is not None
    n_unstable, rate = np.asarray(br.n_unstable), np.asarray(br.leading_rate)
    known = n_unstable >= 0
    rows = np.arange(len(br))
    before, after = known & (rows < fold.row), known & (rows > fold.row)
    assert before.sum() >= 5 and after.sum() >= 5
    assert np.all(n_unstable[before] == 0) and np.all(n_unstable[after] == 1), n_unstable
    # the rate that crosses is the leading one: small next to the fold on both sides
    # (measured -12.1 and +14.1 at the rows beside it, -58.6 five rows before)
    assert rate[fold.row - 1] < 0 < rate[fold.row + 1]
    assert abs(rate[fold.row - 1]) < 0.3 * abs(rate[fold.row - 5])
    # stored with the branch, and drawn dashed where unstable
    br.to_netcdf(tmp_path / "branch.nc")
    back = es.load(tmp_path / "branch.nc")
    np.testing.assert_array_equal(np.asarray(back.n_unstable), n_unstable)
    es.plot.save(es.plot.branches([br]), str(tmp_path / "branch.png"))
    with pytest.raises(ValueError, match="stability"):
        es.continue_branch(es.Scene(la=0.35), "zeta_c", 1.0, stability=True)


@pytest.mark.slow
def test_the_leading_rate_crosses_zero_at_the_fold():
    """The same branch with rows 0.05 apart in arclength: the leading rate, interpolated
    along the arclength between the rows around the fold, is zero within 1e-4 (in the
    control) of the located fold."""
    sc = es.Scene(la=0.35, zeta_c=0.0, volume="free", profile="sigmoid")
    br = es.continue_branch(sc, "zeta_c", 40.0, ds=0.05, ds_max=0.05, max_steps=400, max_folds=2)
    fold = br.event("fold")
    sigma = np.concatenate([[0.0], np.cumsum(np.asarray(br.ds)[1:])])
    rows = [r for r in range(fold.row - 4, fold.row + 5) if r != fold.row]
    rate = []
    for r in rows:
        state = br.state(r)
        # next to the fold the fixed-control rebuild may report tolerance_not_met (its
        # estimate through the nearly singular dR/dz): converged, so used (with_stability)
        converged = state.result in (es.RESULTS.successful, es.RESULTS.tolerance_not_met)
        rate.append(es.stability(state).leading.real if converged else np.nan)
    rate = np.asarray(rate)
    ok = np.isfinite(rate)
    assert np.sum(rate[ok] < 0) >= 2 and np.sum(rate[ok] > 0) >= 2, rate
    # the zero of a cubic through the rates, and the control there from a cubic in sigma
    s_r = sigma[rows][ok]
    roots = np.roots(np.polyfit(s_r, rate[ok], 3))
    roots = roots[np.isreal(roots)].real
    s0 = roots[np.argmin(np.abs(roots - sigma[fold.row]))]
    near = np.argsort(np.abs(sigma - s0))[:5]
    c0 = np.polyval(np.polyfit(sigma[near], np.asarray(br.control)[near], 3), s0)
    print("zero of the leading rate at control", c0, "fold", fold.value)
    assert abs(c0 - fold.value) < 1e-4, (c0, fold.value)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n=1), "n must be"),
        (dict(n=16, nodes=20), "nodes must be"),
        (dict(n=True), "n must be"),
    ],
)
def test_bad_arguments_raise_before_compiling(sphere, kwargs, match, monkeypatch):
    from epishell_jax._stability import spectrum

    def boom(*a, **k):
        raise AssertionError("compiled")

    monkeypatch.setattr(spectrum, "linearisation_kernel", boom)
    with pytest.raises(ValueError, match=match):
        es.stability(sphere, **kwargs)


def test_bad_states_raise(sphere):
    with pytest.raises(ValueError, match="state must be a SteadyState"):
        es.stability("sphere")
    step = es.solve_steady(es.Scene(la=0.5, zeta_c=1.0, volume="free"))
    with pytest.raises(ValueError, match="state.scene.profile"):
        es.stability(step)
    failed = es.solve_steady(
        es.Scene(la=1.0, zeta=ZETA, volume="free"), max_newton_steps=1, throw=False
    )
    assert not failed.success
    with pytest.raises(ValueError, match="converged steady state"):
        es.stability(failed)


def _relax_rate(state, spectrum, mode: int = 0, amplitude: float = 1e-3, t_span: float = 0.3):
    """Time-step the nonlinear dynamics (`evolve`'s own kernel) from the steady shape
    displaced by +amplitude and by -amplitude x a mode; the rate of change of
    log max |v_n(+) - v_n(-)| over the second half of `t_span` (the faster modes the
    displacement also excites have decayed by then). The symmetric difference removes
    what is even in the amplitude: the steady shape's own residual velocity on the
    dynamics' nodes (~3e-5 here) and the quadratic part of the growth (a one-sided run
    grew 5 % slower than the linear rate over its e^2 of growth)."""
    import jax.numpy as jnp

    from epishell_jax._collocation.velocity import VF
    from epishell_jax._dynamics.evolve import _kernels, surface_from_steady
    from epishell_jax._dynamics.stepping import StepOptions, StepState, strongly_typed
    from epishell_jax._dynamics.update import curvature_from_shape, euler_update, volume_area
    from epishell_jax._stability.linearise import displacement_velocity

    kind, sv = state.kind, jnp.asarray(state.scene.values())
    surf = surface_from_steady(state, spectrum.nodes)
    h, w = jnp.asarray(spectrum.h[mode]), jnp.asarray(spectrum.w[mode])
    adv, observe = _kernels(kind, StepOptions(tol_t=1e-4, stops=()), None, 1)
    tol = jnp.asarray(1e-4)
    runs = []
    for a in (amplitude, -amplitude):
        moved = euler_update(surf, displacement_velocity(surf, h, w), kind, sv, 1.0, a)
        moved = curvature_from_shape(moved)
        # t starts at 1: the activity ramp (mu_t = 0.01) is fully on; the volume held
        # is the steady shape's
        runs.append(strongly_typed(StepState.start(moved, 1e-4, t=1.0, V0=volume_area(surf)[0])))
    times, dv = [], []
    for t in 1.0 + np.linspace(0.5, 1.0, 6) * t_span:
        runs = [adv(st, jnp.asarray(t), sv, tol) for st in runs]
        vn = [np.asarray(observe(st)["velocity"][:, VF["vn"]]) for st in runs]
        times.append(float(runs[0].t))
        dv.append(float(np.max(np.abs(vn[0] - vn[1]))))
    return np.polyfit(times, np.log(dv), 1)[0]


@pytest.mark.slow
def test_perturbations_decay_and_grow_at_the_predicted_rates():
    """The dynamics from a steady shape plus a small multiple of its leading mode: the
    perturbation decays (stable row before the fold) or grows (unstable row after it) at
    the spectrum's leading rate, within 5 % (measured: -12.66 against -12.87, 1.6 %;
    13.34 against 13.08, 1.9 %; a one-sided run grew at 12.42, 5.0 %)."""
    sc = es.Scene(la=0.35, zeta_c=0.0, volume="free", profile="sigmoid")
    br = es.continue_branch(sc, "zeta_c", 40.0, max_steps=300)
    fold = br.event("fold")
    for row in (fold.row - 1, fold.row + 1):
        state = br.state(row)
        spec = es.stability(state)
        lam = spec.leading.real
        got = _relax_rate(state, spec, t_span=2.0 / abs(lam))
        assert abs(got - lam) <= 0.05 * abs(lam), (row, got, lam)


def test_diagram_with_stability_and_its_shading(tmp_path):
    """Weakly active shapes are stable (every lane's rows), and `epishell diagram
    --stability` reports it and shades the stable bands."""
    import json

    from typer.testing import CliRunner

    from epishell_jax.cli import app

    png = tmp_path / "d.png"
    res = CliRunner().invoke(
        app,
        [
            "diagram", "--la-values", "0.3,0.4", "--to", "2", "--volume", "free",
            "--profile", "sigmoid", "--max-steps", "4", "--stability", "--json",
            "--plot", str(png),
        ],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["unstable_rows"] == [0, 0]
    assert png.stat().st_size > 1000
    d = es.phase_diagram(
        es.Scene(volume="free", profile="sigmoid"), "zeta_c", [0.3, 0.4], 2.0,
        max_steps=4, stability=True,
    )  # fmt: skip
    for b in d.branches:
        assert np.all(np.asarray(b.n_unstable) == 0)
        assert np.all(np.asarray(b.leading_rate) < 0)
    ax = es.plot.diagram(d)
    assert "stable" in ax.get_legend_handles_labels()[1]


# the nematic case (~35 s) is slow; the default run keeps the isotropic one (fixed
# volume: the constraint's weights change with the shape)
@pytest.mark.parametrize("nematic", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_linearisation_equals_the_derivative_through_the_solve(nematic):
    """The implicit-function-theorem images of the directions (one elimination, the
    directions as right-hand sides) against forward-mode derivatives through the whole
    velocity solve of the displaced shape, direction by direction."""
    import jax
    import jax.numpy as jnp

    from epishell_jax._collocation.nematic import nematic_on_nodes, sphere_guess
    from epishell_jax._collocation.surface import SF
    from epishell_jax._collocation.velocity import VF, solve_velocity
    from epishell_jax._dynamics.evolve import surface_from_steady
    from epishell_jax._dynamics.update import curvature_from_shape, euler_update, volume_area
    from epishell_jax._model.equations import IDX
    from epishell_jax._stability.linearise import (
        displacement_velocity,
        linearisation_kernel,
        series_bases,
    )

    if nematic:
        sc = es.Scene(la=1.0, zeta_n=1.0, volume="free")
    else:
        sc = es.Scene(la=0.35, zeta_c=4.0, profile="sigmoid", volume="fixed")
    st = es.solve_steady(sc)
    nodes, K = 33, 6
    surf = surface_from_steady(st, nodes)
    sv = jnp.asarray(np.asarray(sc.values()))
    kind = sc.kind
    if nematic:
        q0, w0 = (jnp.asarray(a) for a in sphere_guess(np.asarray(surf.s), float(sv[IDX["lc"]])))
    else:
        q0 = w0 = jnp.zeros(nodes)
    cols, _ = linearisation_kernel(kind, nodes, K)(surf.s, surf.y, sv, q0, w0)
    Bh, Bw = series_bases(surf.s, K)

    def order_of(shape, guess):
        x, psi = shape.y[:, SF["x"]], shape.y[:, SF["psi"]]
        return nematic_on_nodes(shape.s, x, psi, sv[IDX["lc"]], guess[0], guess[1])

    guess = (q0, w0)
    if nematic:
        base = order_of(surf, guess)
        guess = (base.q, base.w)

    def image(a):
        h, w = Bh @ a[: K + 1], Bw @ a[K + 1 :]
        moved = euler_update(surf, displacement_velocity(surf, h, w), kind, sv, 1.0, 1.0)
        moved = curvature_from_shape(moved)
        nem = order_of(moved, guess) if nematic else None
        vel = solve_velocity(moved, kind, sv, 1.0, nematic=nem)
        q = nem.q if nem is not None else jnp.zeros_like(moved.s)
        return vel.y[:, VF["vn"]], vel.y[:, VF["vs"]], q, volume_area(moved)[0], vel.zc

    m = 2 * K + 1
    ref = jax.jit(jax.vmap(lambda e: jax.jvp(image, (jnp.zeros(m),), (e,))[1]))(jnp.eye(m))
    for got, want in zip(cols, ref, strict=True):
        got, want = np.asarray(got), np.asarray(want)
        assert np.max(np.abs(got - want)) <= 1e-9 * (1.0 + np.max(np.abs(want)))
