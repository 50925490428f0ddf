"""Batched shape diagrams: lanes equal single branches, failed lanes, resume, sharding."""

import math
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._continuation.diagram import run_lanes
from epishell_jax._continuation.options import Options

LA = [0.3, 0.35]
KW = dict(max_steps=12)


def _opts(**kw):
    base = dict(
        param="zeta_c",
        to=15.0,
        ds=0.2,
        ds_min=1e-5,
        ds_max=1.0,
        max_steps=12,
        neck_stop=1e-3,
        rtol=1e-6,
        segments=16,
        eps=1e-5,
        max_steps_per_segment=256,
    )
    base.update(kw)
    return Options(**base)


@pytest.fixture(scope="module")
def diagram():
    return es.phase_diagram(es.Scene(volume="free"), "zeta_c", LA, 15.0, progress=False, **KW)


def test_lane_equals_single_branch(diagram):
    # the options object instead of the keywords of the diagram: the same branch
    opts = es.ContinuationOptions(**KW)
    single = es.continue_branch(es.Scene(la=LA[1], volume="free"), "zeta_c", 15.0, options=opts)
    lane = diagram.branches[1]
    assert len(lane) == len(single)
    np.testing.assert_allclose(
        np.asarray(lane.control), np.asarray(single.control), rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(np.asarray(lane.L), np.asarray(single.L), rtol=0, atol=1e-10)
    assert lane.stop_reason == single.stop_reason == "max_steps"


def test_failed_lane_leaves_others(diagram, tmp_path):
    """A lane with an isotropic tension beyond any steady state (zeta > 2K) fails from
    the start; the others are exactly those of the diagram without it."""
    good = [es.Scene(la=v, volume="free") for v in LA]
    bad = es.Scene(la=0.32, zeta=3e3, volume="free")
    d = run_lanes([good[0], bad, good[1]], _opts(), [0.3, 0.32, 0.35], progress=False)
    assert list(d.failed) == [False, True, False]
    assert d.stop_reasons[1] == "newton_failed"
    empty = d.branches[1]  # a marked empty branch, not None
    assert len(empty) == 0 and empty.stop_reason == "newton_failed"
    d.to_netcdf(tmp_path / "failed.nc")
    back = es.load(tmp_path / "failed.nc")
    assert list(back.failed) == [False, True, False] and back.summary() == d.summary()
    for i, j in ((0, 0), (2, 1)):
        np.testing.assert_allclose(
            np.asarray(d.branches[i].L), np.asarray(diagram.branches[j].L), rtol=0, atol=1e-10
        )


def test_branch_and_diagram_round_trip(diagram, tmp_path):
    """`to_netcdf` then `es.load` gives back every row, event and lane."""
    br = diagram.branches[1]
    br.to_netcdf(tmp_path / "b.nc")
    back = es.load(tmp_path / "b.nc")
    assert isinstance(back, es.Branch) and back.summary() == br.summary()
    for a, b in zip(jax.tree.leaves(br), jax.tree.leaves(back), strict=True):
        assert np.asarray(a).dtype == np.asarray(b).dtype
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    assert jax.tree.structure(br) == jax.tree.structure(back)
    diagram.to_netcdf(tmp_path / "d.nc")
    d = es.load(tmp_path / "d.nc")
    assert isinstance(d, es.Diagram) and d.summary() == diagram.summary()
    np.testing.assert_array_equal(d.la, diagram.la)
    for a, b in zip(diagram.branches, d.branches, strict=True):
        np.testing.assert_array_equal(np.asarray(a.L), np.asarray(b.L))
        assert a.events == b.events and a.stop_reason == b.stop_reason


def test_dataset_and_lines(diagram, tmp_path):
    import xarray as xr

    ds = diagram.to_xarray()
    assert ds.sizes["la"] == 2 and ds.sizes["step"] == 13
    np.testing.assert_allclose(ds["control"].values[1], np.asarray(diagram.branches[1].control))
    assert list(ds["stop_reason"].values) == ["max_steps", "max_steps"]
    assert np.all(np.isnan(ds["fold_line"].values))  # 12 steps stay below the folds
    path = tmp_path / "d.nc"
    diagram.to_netcdf(path)
    back = xr.open_dataset(path, engine="h5netcdf")
    np.testing.assert_allclose(back["L"].values, ds["L"].values)
    back.close()


def test_resume_after_interruption(diagram, tmp_path):
    ck = tmp_path / "ck.pkl"
    calls = {"n": 0}

    def interrupt(driver):
        calls["n"] += 1
        if calls["n"] == 6:
            driver.save(ck)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        es.phase_diagram(
            es.Scene(volume="free"),
            "zeta_c",
            LA,
            15.0,
            progress=False,
            checkpoint=ck,
            callback=interrupt,
            **KW,
        )
    assert ck.exists()
    seen = []  # the driver's iteration count at each callback of the resumed run
    d = es.phase_diagram(
        es.Scene(volume="free"),
        "zeta_c",
        LA,
        15.0,
        progress=False,
        checkpoint=ck,
        callback=lambda drv: seen.append(drv.iterations),
        **KW,
    )
    # the resumed run started after the 6 saved iterations (a restart from the sphere
    # would report 1 first), did only the remaining ones, and gives the same dataset
    assert seen[0] == calls["n"] + 1 and seen == list(range(seen[0], seen[0] + len(seen)))
    for k in ("control", "L", "volume", "error_estimate"):
        np.testing.assert_array_equal(d.to_xarray()[k].values, diagram.to_xarray()[k].values)
    # a checkpoint of another computation is refused
    with pytest.raises(ValueError, match="checkpoint"):
        es.phase_diagram(
            es.Scene(volume="free"), "zeta_c", [0.3, 0.4], 15.0, progress=False, checkpoint=ck, **KW
        )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(la=[0.3, 0.2]), "increasing"),
        (dict(la=[0.3, 1.2]), "la"),
        (dict(la=[]), "la"),
        (dict(la=[0.5, 1.0]), "kinds"),
        (dict(param="volume"), "param"),
        (dict(ds=-1.0), "ds"),
    ],
)
def test_bad_input(kwargs, match):
    args = dict(param="zeta_c", la=[0.3, 0.4], to=5.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        es.phase_diagram(
            es.Scene(), args.pop("param"), args.pop("la"), args.pop("to"), progress=False, **args
        )


SHARDED = """
import numpy as np, epishell_jax as es, jax
assert jax.device_count() == 4
d = es.phase_diagram(es.Scene(volume="free"), "zeta_c", [0.3, 0.35], 15.0,
                     progress=False, max_steps=4)
np.save(__import__("sys").argv[1], d.to_xarray()["L"].values)
"""


def test_sharded_over_four_host_devices(tmp_path):
    """With 4 (host) devices the lanes are sharded; the result equals the one-device run."""
    out = tmp_path / "L.npy"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    subprocess.run([sys.executable, "-c", SHARDED, str(out)], check=True, env=env, timeout=900)
    d = es.phase_diagram(
        es.Scene(volume="free"), "zeta_c", [0.3, 0.35], 15.0, progress=False, max_steps=4
    )
    np.testing.assert_allclose(np.load(out), d.to_xarray()["L"].values, rtol=0, atol=1e-10)


@pytest.mark.slow
def test_ideal_neck_law_diagram():
    """The four la of the issue in one batched diagram; extrapolated neck values within
    1 % of the analytic ideal-neck curve (measured: < 2e-5 relative)."""
    from test_continuation import ideal_neck

    d = es.phase_diagram(
        es.Scene(volume="free"), "zeta_c", [0.1, 0.15, 0.85, 0.9], 35.0, progress=False
    )
    for la, br in zip(d.la, d.branches, strict=True):
        assert br.stop_reason == "neck"
        nr, c = np.asarray(br.neck_radius), np.asarray(br.control)
        m = np.isfinite(nr)
        zc = float(np.polyval(np.polyfit(nr[m][-4:], c[m][-4:], 1), 0.0))
        st = br.state(-1)
        outward = float(st.y_south[st.layout.i("C")]) > 0
        assert outward == (la > 0.5)
        ref = ideal_neck(float(la), outward)
        assert abs(zc - ref) < 1e-2 * ref, (la, zc, ref)
        assert not math.isnan(d.line("neck")[list(d.la).index(la)])


def test_figures(diagram, tmp_path):
    """The diagram and branch figures are drawn (active red, passive blue); the analytic
    ideal-neck curve they show is the App. formula."""
    from test_continuation import ideal_neck

    from epishell_jax import plot
    from epishell_jax.analytic import ideal_neck_curve

    for la in (0.1, 0.3, 0.7, 0.9):
        assert abs(float(ideal_neck_curve(la)) - ideal_neck(la, la > 0.5)) < 1e-12
    ax = plot.diagram(diagram, ideal_neck=True)
    colors = {line.get_color() for line in ax.get_lines()}
    assert {"#d62728", "#1f77b4", "g"} <= colors
    plot.save(ax, tmp_path / "d.png")
    ax = plot.branches(diagram.branches, "volume")
    assert len(ax.get_lines()) >= 2
    plot.save(ax, tmp_path / "b.png")
    assert (tmp_path / "d.png").stat().st_size > 5000


def test_lanes_shared_over_the_packages_cpu_devices_give_the_vmapped_rows(diagram, monkeypatch):
    """With the package's CPU devices (one a core) the diagram's calls are shard-mapped,
    one lane after the other on each device (their LU factorisations stay inline, see
    lapack_guard); the rows are those of the one-device vmapped call."""
    from epishell_jax._continuation import calls, driver
    from epishell_jax._solver.sharding import package_devices

    if package_devices(2) < 2:
        pytest.skip("one CPU device")
    sharded = []
    orig = driver.Driver._sharded
    monkeypatch.setattr(
        driver.Driver, "_sharded", lambda *a: sharded.append(orig(*a)) or sharded[-1]
    )
    again = es.phase_diagram(es.Scene(volume="free"), "zeta_c", LA, 15.0, progress=False, **KW)
    assert sharded and all(m is not None for m in sharded)
    monkeypatch.setattr(calls, "package_devices", lambda n: 1)
    vmapped = es.phase_diagram(es.Scene(volume="free"), "zeta_c", LA, 15.0, progress=False, **KW)
    for d in (again, diagram):
        assert d.stop_reasons == vmapped.stop_reasons
        for a, b in zip(d.branches, vmapped.branches, strict=True):
            assert len(a) == len(b)
            for f in ("control", "L", "volume"):
                np.testing.assert_allclose(
                    np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), rtol=0, atol=1e-12
                )


def test_a_diagram_has_the_step_budget_of_a_branch():
    """Without options, a diagram's lanes get `continue_branch`'s budget
    (ContinuationOptions().max_steps): a diagram does not stop short of a range that a
    branch reaches (Fig. NematicBending d ended 31 of 50 lanes at a budget of 200)."""
    from epishell_jax._continuation.options import ContinuationOptions

    class Seen(Exception):
        pass

    def look(driver):
        raise Seen(driver.opts.max_steps)

    with pytest.raises(Seen) as got:
        es.phase_diagram(es.Scene(volume="free"), "zeta_c", LA, 15.0, progress=False, callback=look)
    assert got.value.args == (ContinuationOptions().max_steps,)


def _widths(monkeypatch, stored: bool):
    """`KernelCalls._width` on a stand-in driver whose narrower kernels are stored
    exports (or not), with empty records of calls and padding costs."""
    from types import SimpleNamespace

    from epishell_jax._continuation import calls

    monkeypatch.setattr(calls, "_called", set())
    monkeypatch.setattr(calls, "_padding_cost", {})
    drv = lambda pad_to, place: SimpleNamespace(
        pad_to=pad_to, place=place, _tag=lambda steps: f"t{steps}", _stored=lambda *a: stored
    )
    width = lambda pad_to, live, place=None: calls.KernelCalls._width(
        drv(pad_to, place), live, 8, 0
    )
    charge = lambda *a: calls.KernelCalls._charge_padding(drv(16, None), 8, *a)
    return width, charge, calls.COMPILE_COST_S


def test_kernel_calls_narrow_as_the_lanes_of_a_wide_batch_finish(monkeypatch):
    """A call costs about its width: calls take the next power of two >= the live lanes
    where that is narrower than the batch, when that kernel is compiled (the 3-lane
    chunks of a cluster's diagram too); one lane and sharded batches keep their width."""
    from epishell_jax._continuation import calls

    width, _, _ = _widths(monkeypatch, stored=True)
    monkeypatch.setattr(calls, "lanes_mode", lambda: "map")  # a CPU's
    got = [width(16, n)[0] for n in (16, 9, 8, 5, 4, 3, 2, 1)]
    assert got == [16, 16, 8, 8, 4, 4, 2, 1]
    assert [width(3, n)[0] for n in (3, 2, 1)] == [3, 2, 1]
    assert [width(4, n)[0] for n in (4, 3, 2, 1)] == [4, 4, 2, 1]
    assert width(1, 1)[0] == 1
    assert width(16, 1, place=print)[0] == 16  # sharded: fixed shards
    # vectorised lanes (GPUs) cost far less than their width: batches of >= 8, to 2
    monkeypatch.setattr(calls, "lanes_mode", lambda: "vmap")
    assert [width(16, n)[0] for n in (16, 9, 8, 3, 1)] == [16, 16, 8, 4, 2]
    assert [width(4, n)[0] for n in (4, 2, 1)] == [4, 4, 4]


def test_a_narrower_kernel_is_compiled_once_padding_has_cost_its_compilation(monkeypatch):
    """Rent, then buy: with no compiled kernel for the narrower width, calls keep the
    full width until their padding lanes have cost COMPILE_COST_S, then narrow."""
    width, charge, cost = _widths(monkeypatch, stored=False)
    assert width(16, 3) == (16, 4)
    # 3 of 4 lanes of each 16-lane call would be saved: 0.75 of its time
    charge(16, 4, 0.5 * cost / 0.75)
    assert width(16, 3) == (16, 4)
    charge(16, 4, 0.5 * cost / 0.75 + 1e-9)
    assert width(16, 3) == (4, 4)
    charge(4, 4, 0.01)  # a call of the narrow width: it is compiled now
    assert width(16, 4) == (4, 4)
    assert width(16, 2) == (16, 2)  # the next narrower width is not


@pytest.mark.slow
@pytest.mark.parametrize("lanes", [16, 3])
def test_narrowed_calls_give_the_rows_of_full_width_calls(monkeypatch, lanes):
    """16 (or 3, a cluster's chunk) free-volume lanes, some of which end long before
    the others: the same rows with and without narrowing (measured: 42.2 s -> 21.0 s at
    60 steps a lane). Kernels of different widths round differently. 16 lanes: the
    largest difference measured is 1.35e-13 in a control of 11.0 (1.2e-14 relative).
    3 lanes: the last lane's last rows, called one lane wide, differ by up to 2.3e-11
    relative in L (measured): the rounding moves Newton's last iterate there, so they
    agree to the Newton tolerance (1e-9 at the default rtol), not to rounding."""
    from epishell_jax._continuation import calls

    la = np.linspace(0.05, 0.95, 16) if lanes == 16 else np.array([0.05, 0.35, 0.65])
    run = lambda: es.phase_diagram(
        es.Scene(volume="free"), "zeta_c", la, 15.0, max_steps=30, progress=False
    )
    monkeypatch.setattr(calls, "COMPILE_COST_S", 0.0)  # narrow at once
    narrow = run()
    monkeypatch.setattr(calls, "SHRINK_MIN", 10**9)
    full = run()
    assert len({len(b) for b in full.branches}) > 1  # the lanes end at different steps
    assert narrow.stop_reasons == full.stop_reasons
    for a, b in zip(narrow.branches, full.branches, strict=True):
        for f in ("L", "control"):
            x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
            tol = 1e-13 if lanes == 16 else 1e-9
            np.testing.assert_allclose(x, y, rtol=tol, atol=tol, err_msg=f)
