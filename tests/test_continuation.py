"""Solution branches: folds, the ideal-neck law, events, bad input (issue 3)."""

import math

import numpy as np
import pytest

import epishell_jax as es


def ideal_neck(la: float, outward: bool) -> float:
    """App. "Analytical solution for the free volume case": delta zeta_c R0 / kappa at
    which active and passive regions form two spheres (u = 0) joined by an ideal neck;
    the active region buds outward (minus sign) or inward (plus)."""
    c = math.cos(math.pi * la)
    a, b = math.sqrt(2 / (1 + c)), math.sqrt(2 / (1 - c))
    return 4 * (a - b) if outward else 4 * (a + b)


@pytest.fixture(scope="module")
def fold_branches():
    sc = es.Scene(la=0.35, volume="free")
    br = es.continue_branch(sc, "zeta_c", 15.0, max_steps=120)
    # half the steps, as far as just beyond the fold (no need to reach the contact)
    half = es.continue_branch(sc, "zeta_c", 15.0, ds=0.1, ds_max=0.5, max_steps=75)
    return br, half


def test_branch_passes_fold(fold_branches):
    br, half = fold_branches
    c = np.asarray(br.control)
    folds = br.folds
    assert len(folds) >= 1
    i = int(np.argmax(c))
    # the branch goes on beyond the fold with the parameter turning back
    assert c[-1] < c[i] - 1.0
    assert abs(c[i] - folds[0]) < 0.05 * folds[0]
    assert np.all(np.diff(np.sign(np.asarray(br.dparam_ds)))[: i - 1] == 0)
    # the fold is located consistently when the step length is halved
    assert len(half.folds) >= 1
    assert abs(half.folds[0] - folds[0]) < 1e-4
    # the event's row brackets it
    ev = br.event("fold")
    assert c[ev.row] <= ev.value + 1e-9 and c[ev.row + 1] <= ev.value + 1e-9
    # every row is a converged steady state within the tolerance
    assert np.all(np.asarray(br.result) == es.RESULTS.successful._value)
    assert np.all(np.asarray(br.error_estimate) <= 1e-6)


def test_max_folds_ends_the_branch_at_its_fold(fold_branches):
    """`max_folds=1`: the same branch, ended just beyond its first fold (stop reason
    "max_folds") instead of running on to the self-contact."""
    br, _ = fold_branches
    one = es.continue_branch(es.Scene(la=0.35, volume="free"), "zeta_c", 15.0, max_folds=1)
    assert one.stop_reason == "max_folds" and len(one.folds) == 1
    assert abs(one.folds[0] - br.folds[0]) < 1e-9
    n = len(one)
    assert n < len(br)
    np.testing.assert_allclose(np.asarray(one.control), np.asarray(br.control)[:n], atol=1e-12)
    np.testing.assert_allclose(np.asarray(one.volume), np.asarray(br.volume)[:n], atol=1e-12)
    with pytest.raises(ValueError, match="max_folds"):
        es.ContinuationOptions(max_folds=0)


def test_branch_rows_are_steady_states(fold_branches):
    """A row, re-solved from its unknowns by `solve_steady`'s kernel, is unchanged, and
    the free-volume branch keeps P = 0, fc = 0."""
    br, _ = fold_branches
    k = 8
    assert int(br.mesh_steps[k]) == int(br.mesh_steps[k - 1])
    st = br.state(k)
    assert bool(st.success)
    assert abs(float(st.L) - float(br.L[k])) < 1e-9
    assert abs(float(st.volume) - float(br.volume[k])) < 1e-9
    assert np.max(np.abs(np.asarray(br.fc))) < 1e-6
    # an independent solve at that control value, continued from the previous row,
    # lands on the same point (the branch is unique there up to the fold); both have
    # error estimates <= 1e-6
    sol = es.solve_steady(br.scene_at(k), guess=br.state(k - 1), rtol=1e-6)
    assert abs(float(sol.L) - float(br.L[k])) < 1e-6 * 5


def test_self_contact_at_poles(fold_branches):
    """la = 0.35: beyond the fold the branch ends when the poles touch (Fig. Bending c)."""
    br, _ = fold_branches
    assert br.stop_reason == "self_contact"
    ev = br.event("self_contact")
    assert ev is not None and ev.terminal
    assert float(br.pole_distance[-1]) < 1e-3
    assert float(br.pole_distance[-2]) > float(br.pole_distance[-1])
    assert abs(float(br.control[-1]) - ev.value) < 1e-3


def test_branch_to_xarray(fold_branches, tmp_path):
    import xarray as xr

    br, _ = fold_branches
    path = tmp_path / "branch.nc"
    br.to_netcdf(path)
    ds = xr.open_dataset(path, engine="h5netcdf")
    assert ds.sizes["step"] == len(br)
    np.testing.assert_allclose(ds["control"].values, np.asarray(br.control))
    ds.close()
    assert es.load(path).stop_reason == "self_contact"


@pytest.mark.slow
def test_ideal_neck_law_cheap():
    """The ideal-neck law at la = 0.85, free volume, the neck value of zeta_c
    extrapolated to zero neck radius from neck radii down to 1e-2 (neck_stop) with long
    steps, within 1 % of the analytic curve (measured 1.2e-4; the full-resolution version
    below reaches 5e-6). Slow since session 20: the default run's
    test_a_closing_neck_keeps_its_point_when_the_segments_double checks the law at
    la = 0.8 to 0.1 %."""
    br = es.continue_branch(
        es.Scene(la=0.85, volume="free"), "zeta_c", 25.0, ds_max=2.0, neck_stop=1e-2
    )
    assert br.stop_reason == "neck"
    nr, c = np.asarray(br.neck_radius), np.asarray(br.control)
    m = np.isfinite(nr)
    zc = float(np.polyval(np.polyfit(nr[m][-4:], c[m][-4:], 1), 0.0))
    assert abs(zc - ideal_neck(0.85, True)) < 1e-2 * ideal_neck(0.85, True)


@pytest.mark.slow
def test_a_closing_neck_keeps_its_point_when_the_segments_double():
    """la = 0.8, free volume, at the defaults: the neck closes to neck_stop = 1e-3 after
    the segments double (16 -> 32) next to it, at the ideal neck within 0.1 % (measured
    8.73602 against 8.73844, 43 rows, 1.5 s warm). The doubled mesh's re-converged point
    used to be refused (its tangent compared on the interpolated node part: cos 0.38
    for a point converged in 2 iterations), ending the branch `newton_failed` at neck
    radius 1.4e-3. Slow since session 22 (101-125 s from an empty cache, the default
    run at 20:29 on a slow day); the ideal-neck law stays in the default run
    (`test_ideal_neck_law_cheap`), and the mid-branch doubling of the segments
    (tests/test_segments.py)."""
    br = es.continue_branch(es.Scene(la=0.8, volume="free"), "zeta_c", 40.0)
    assert br.stop_reason == "neck"
    assert int(br.mesh_segments[-1]) > int(br.mesh_segments[0])
    neck = br.event("neck").value
    assert abs(neck - ideal_neck(0.8, True)) < 1e-3 * ideal_neck(0.8, True)


@pytest.mark.slow
@pytest.mark.parametrize("la", [0.85])
def test_ideal_neck_law_single(la):
    """Free volume: the neck-constriction value of zeta_c, extrapolated to zero neck
    radius, agrees with the analytic ideal-neck curve (App. "Analytical solution for
    the free volume case") within 1 % (measured: 5e-6). Slow since session 6 (43-56 s
    in the default run, which had reached 16 min 48 s on a slow day);
    tests/test_diagram.py::test_ideal_neck_law_diagram covers la = 0.1, 0.15, 0.85,
    0.9 in one batched diagram."""
    br = es.continue_branch(es.Scene(la=la, volume="free"), "zeta_c", 25.0)
    assert br.stop_reason == "neck"
    nr, c = np.asarray(br.neck_radius), np.asarray(br.control)
    m = np.isfinite(nr)
    fit = np.polyfit(nr[m][-4:], c[m][-4:], 1)
    zc = float(np.polyval(fit, 0.0))
    # which way the active region buds: the sign of C_k^k at the south pole
    st = br.state(-1)
    outward = float(st.y_south[st.layout.i("C")]) > 0
    assert outward  # la > 1/2: outward
    assert abs(zc - ideal_neck(la, outward)) < 1e-2 * ideal_neck(la, outward)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(param="eta_b"), "param"),
        (dict(to=0.0), "to must differ"),
        (dict(to=float("nan")), "to"),
        (dict(ds=-0.1), "ds"),
        (dict(ds=0.0), "ds"),
        (dict(ds=2.0), "ds_min <= ds <= ds_max"),
        (dict(max_steps=0), "max_steps"),
        (dict(neck_stop=-1e-3), "neck_stop"),
        (dict(rtol=-1e-6), "rtol"),
        (dict(param="K", to=-1.0), "K must stay > 0"),
        (dict(callback=3), "callback must be callable"),
    ],
)
def test_bad_input(kwargs, match):
    args = dict(param="zeta_c", to=5.0)
    args.update(kwargs)
    sc = es.Scene(la=0.3)
    with pytest.raises(ValueError, match=match):
        es.continue_branch(sc, args.pop("param"), args.pop("to"), **args)


def test_callback_sees_every_row():
    """`callback(driver)` after every iteration: the rows it sees grow one by one (the
    count never drops, never jumps by more than one) up to the branch's rows."""
    seen = []
    br = es.continue_branch(
        es.Scene(la=0.3), "zeta_c", 2.0, callback=lambda d: seen.append(len(d.lanes[0].rows))
    )
    steps = np.diff(seen)
    assert seen[-1] == len(br) and np.all(steps >= 0) and np.all(steps <= 1)
    assert len(seen) >= len(br)


# ~60 s; the default run continues in activities everywhere else
@pytest.mark.slow
def test_continue_in_K_matches_direct_solve():
    """param may be a material constant: K from 1000 down to 300 (fixed volume); the end
    point equals a direct solve at K = 300, and V stays 4 pi / 3 along the branch."""
    sc = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")
    br = es.continue_branch(sc, "K", 300.0, ds=50.0, ds_max=200.0, max_steps=60)
    assert br.stop_reason == "reached"
    assert float(br.control[-1]) == 300.0
    ref = es.solve_steady(sc.replace(K=300.0), rtol=1e-6)  # from the sphere
    # two solutions with error estimates <= 1e-6 each
    assert abs(float(br.L[-1]) - float(ref.L)) < 5e-6
    assert abs(float(br.P[-1]) - float(ref.P)) < 5e-6 * (1 + abs(float(ref.P)))
    np.testing.assert_allclose(np.asarray(br.volume), 4 * np.pi / 3, rtol=0, atol=1e-8)


def test_a_branch_whose_corrector_crosses_the_end_value_stops_on_it(monkeypatch):
    # the step test looks ahead from each point (does p + ds dp/ds pass `to`?); when the
    # predictor stops short of `to` but the corrector lands past it, the branch must end
    # on `to` (it ran on to max_steps: Fig. Nematic f, la 0.76, passed -20 at -20.000005)
    from epishell_jax._continuation import driver as D

    # nematic tension, conserved volume: arclength steps (|d zeta_n / ds| < 1/2) from
    # zeta_n ~ -0.6 on, whose correctors overshoot their predictors by ~1e-2
    sc = es.Scene(la=0.76, profile="step", volume="fixed")
    steps = []
    request, step_done = D.Driver._request, D.Driver._step_done

    def spy_request(self, lane):
        out = request(self, lane)
        if out[5][0] == "step":
            lane._pred = float(out[0][-1])
        return out

    def spy_done(self, lane, ob, ds):
        steps.append((float(lane.u[-1]), getattr(lane, "_pred", np.nan), float(ob["u"][-1])))
        step_done(self, lane, ob, ds)

    monkeypatch.setattr(D.Driver, "_request", spy_request)
    monkeypatch.setattr(D.Driver, "_step_done", spy_done)
    es.continue_branch(sc, "zeta_n", to=-4.0, max_steps=40)
    # the first step whose corrector moved the control further down than its predictor
    p0, pred, new = next(s for s in steps if s[1] - s[2] > 1e-7 and s[1] < s[0])
    to = 0.5 * (pred + new)
    steps.clear()
    br = es.continue_branch(sc, "zeta_n", to=to, max_steps=40)
    assert any(s[2] < to < s[1] for s in steps)  # the crossing happened
    assert br.stop_reason == "reached"
    assert abs(float(br.control[-1]) - to) < 1e-12
    assert np.all(np.asarray(br.control) >= to - 1e-12)
