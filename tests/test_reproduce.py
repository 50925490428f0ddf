"""`es.reproduce` and `epishell reproduce`: the panel list, bad names, and the quick
versions of one branch plot, one shape diagram and one dynamics panel (files, provenance,
resume), and the exact tension rescaling (Fig. rescalingtension a) against the paper."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import epishell_jax as es

#: every panel name of the issue "Reproduce the paper end to end"
ISSUE_PANELS = (
    [f"bending-{c}" for c in "abcdefghi"]
    + ["orderparameter-a", "orderparameter-b"]
    + [f"nematic-{c}" for c in "abcdefghi"]
    + [f"nematicbending-{c}" for c in "abcdefg"]
    + ["figoverview", "convergence-a", "convergence-b", "rescalingtension-a"]
    + ["rescalingtension-b", "supplementaryfigarea", "supplefig_bending-a"]
    + ["supplefig_bending-b", "supplefig_nematic-a", "supplefig_nematic-b"]
    + ["supplefig_nematic-c", "supplefig_nematictorque-a", "supplefig_nematictorque-b"]
    + ["supplementaryfigdisk-a", "supplementaryfigdisk-b", "supplementaryfigdisk-c"]
)


def test_every_panel_of_the_paper_is_listed_and_sketches_are_not_computed():
    table = es.panels()
    assert set(ISSUE_PANELS) <= set(table)
    sketches = {n for n, p in table.items() if p.status == "drawing"}
    assert sketches == {"geometry", "integralnfb", "plate"}
    assert all(table[n].status == "ready" for n in ISSUE_PANELS)


def test_director_lines_are_the_surface_order_seen_from_the_side():
    """The figures' director lines: circumferential order (q > 0) as rings seen from the
    side (horizontal chords from -x to x), meridional order (q < 0) as meridians at five
    azimuths (x cos phi), none near the defects (|q| < 0.2)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from epishell_jax._plot.shapes import directors

    s = np.linspace(0.0, np.pi, 201)
    x, z = np.sin(s), 1.0 - np.cos(s)
    q = np.where(s < 0.1, 0.05, 1.0)  # a defect core at the south pole
    fig, ax = plt.subplots()
    rings = directors(ax, x, z, q, n=12)
    assert len(rings) == 10
    for line in rings:
        xs, zs = line.get_xdata(), line.get_ydata()
        assert zs[0] == zs[1] and -xs[0] == xs[1] > 0
        i = int(np.argmin(np.abs(z - zs[0])))
        assert xs[1] == pytest.approx(x[i])
    meridians = directors(ax, x, z, -q)
    assert len(meridians) == 5
    cos_phi = sorted(float(np.nanmax(m.get_xdata() / x)) for m in meridians)
    assert cos_phi == pytest.approx(sorted(np.cos(np.linspace(0, np.pi, 7)[1:-1])))
    for m in meridians:  # not drawn in the defect core
        assert np.all(np.isnan(m.get_xdata()[s < 0.1]))
    assert directors(ax, x, z, np.full_like(s, 0.1)) == []
    plt.close(fig)


def test_list_answers_without_importing_jax():
    code = (
        "import sys; from epishell_jax.cli import app; "
        "sys.argv = ['epishell', 'reproduce', '--list']\n"
        "try:\n    app()\nexcept SystemExit:\n    pass\n"
        "print('JAX' if 'jax' in sys.modules else 'NOJAX')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = out.stdout.splitlines()
    assert lines[-1] == "NOJAX"
    listed = {ln.split()[0] for ln in lines[:-1]}
    assert set(ISSUE_PANELS) <= listed
    assert any(ln.startswith("geometry") and "drawing" in ln for ln in lines)


@pytest.mark.parametrize("name", ["bending-z", "", 3])
def test_unknown_panel_raises_value_error_naming_it(name, tmp_path):
    with pytest.raises(ValueError, match="name"):
        es.reproduce(name, out=tmp_path)


def test_unknown_panel_on_the_command_line_is_one_line_and_exit_2(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "epishell_jax.cli", "reproduce", "nosuch", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "nosuch" in out.stderr


def _provenance(ds: xr.Dataset, name: str):
    assert ds.attrs["panel"] == name and int(ds.attrs["quick"]) == 1
    assert ds.attrs["epishell_jax_version"] == es.__version__
    assert ds.attrs["git_commit"]
    assert float(ds.attrs["wall_time_s"]) > 0
    scenes = json.loads(ds.attrs["scenes"])
    assert scenes and all("la" in s for s in scenes)
    json.loads(ds.attrs["settings"])


def test_quick_branch_plot_writes_a_loadable_diagram_and_png_and_resumes(tmp_path, monkeypatch):
    (run,) = es.reproduce("bending-c", quick=True, out=tmp_path)
    assert run.status == "done"
    d = es.load(run.netcdf)  # the panel's NetCDF is the Diagram of its branches
    assert isinstance(d, es.Diagram) and len(d.branches) == 2
    for br in d.branches:
        assert len(br) > 5 and float(np.max(br.control)) == pytest.approx(8.0)
        # free volume: V falls as the cap bends (Fig. Bending c)
        assert float(br.volume[-1]) < float(br.volume[0])
    with xr.open_dataset(run.netcdf, engine="h5netcdf") as ds:
        _provenance(ds, "bending-c")
        # where the computation went: the branches' corrector steps are in it, and the
        # kinds add up to the compute time (each rounded to 0.1 s)
        profile = json.loads(ds.attrs["compute_profile_s"])
        compute_s = float(ds.attrs["compute_time_s"])
    assert profile == run.profile
    assert profile["corrector"] > 0
    assert min(profile.values()) >= 0
    assert abs(sum(profile.values()) - compute_s) <= 0.1 * len(profile)
    assert (tmp_path / "bending-c.png").stat().st_size > 10_000
    # resume: the files are there, nothing is computed again
    from epishell_jax._reproduce import registry

    panel = registry.panels()["bending-c"]

    def boom(*a, **k):
        raise AssertionError("recomputed a finished panel")

    monkeypatch.setitem(
        registry.panels(), "bending-c", registry.Panel(**{**panel.__dict__, "compute": boom})
    )
    (again,) = es.reproduce("bending-c", quick=True, out=tmp_path, resume=True)
    assert again.status == "resumed"


def test_quick_shape_diagram_and_dynamics_panels(tmp_path):
    (run,) = es.reproduce("bending-a", quick=True, out=tmp_path)
    d = es.load(run.netcdf)
    assert list(map(float, d.la)) == [0.2, 0.5, 0.8]
    assert all(len(b) > 5 for b in d.branches)
    assert (tmp_path / "bending-a.png").stat().st_size > 10_000
    (run,) = es.reproduce("bending-h", quick=True, out=tmp_path)
    tr = es.load(run.netcdf)
    assert isinstance(tr, es.Trajectory) and tr.t.shape[0] >= 4
    assert (tmp_path / "bending-h.png").stat().st_size > 10_000
    assert (tmp_path / "bending-h.gif").stat().st_size > 10_000


def test_quick_tubes_against_the_cylinder_radius(tmp_path):
    """Fig. NematicBending g, quick (la = 1 and 0.7 to zeta_cn = -8, the appendage a
    batched diagram of its own): the tubes' radius against eq:cylinder_radius. Measured:
    -4.7e-8 (la = 1) and 1.3e-6 (la = 0.7); the paper-scale panel reaches 4e-10 at -40."""
    (run,) = es.reproduce("nematicbending-g", quick=True, out=tmp_path)
    assert run.status == "done"
    with xr.open_dataset(run.netcdf, engine="h5netcdf") as ds:
        checks = json.loads(ds.attrs["checks"])
        assert list(ds["stop_reason"].values) == ["reached", "reached"]
    assert sorted(checks) == ["la=0.7", "la=1"]
    for c in checks.values():
        assert c["zeta_cn"] == -8.0
        assert abs(c["radius / eq:cylinder_radius - 1"]) < 1e-5


def test_tension_rescaling_panel_matches_the_exact_solution(tmp_path):
    """App. "Patterned isotropic tension": the steady state of a tension jump is a sphere
    whose active region is rescaled exactly as eq:tension_R, eq:tension_la say."""
    (run,) = es.reproduce("rescalingtension-a", quick=True, out=tmp_path)
    ds = xr.open_dataset(run.netcdf, engine="h5netcdf")
    err = np.abs(ds["measured"].values - ds["analytic_at_measured"].values)
    assert np.all(np.isfinite(err)) and err.max() < 1e-8, err  # measured 2.6e-11
    # the rescaling itself: the active region shrinks with the tension jump
    assert np.all(np.diff(ds["analytic"].values[0]) < 0)


def test_order_parameter_panel_has_the_bessel_core_at_the_defects(tmp_path):
    """Near a +1 defect eq:nematicMinimiser linearises to Bessel's equation of order 2:
    q / J_2(s / (sqrt 2 lc)) is constant for s << lc; and q -> 1 away from the poles."""
    (run,) = es.reproduce("orderparameter-b", quick=True, out=tmp_path)
    with xr.open_dataset(run.netcdf, engine="h5netcdf") as ds:
        checks = json.loads(ds.attrs["checks"])["lc=0.1"]
    assert checks["max |ratio / ratio(s->0) - 1| on s <= 0.3 lc"] < 1e-3  # measured 1.5e-4
    assert 0.99 < checks["q at the equator"] <= 1.0


def test_a_computation_runs_in_its_own_process_and_a_dead_one_is_reported(tmp_path, monkeypatch):
    """`reproduce("all")` runs each data group in a child process: its table comes back
    (both panels of the shared sphere computation), and a child that dies leaves its
    panels marked failed instead of stopping the run."""
    from epishell_jax._reproduce import run as R

    runs = R._isolated(["orderparameter-a", "orderparameter-b"], True, str(tmp_path), False)
    assert [(r.name, r.status) for r in runs] == [
        ("orderparameter-a", "done"),
        ("orderparameter-b", "done"),
    ]
    assert (tmp_path / "orderparameter-b.png").stat().st_size > 10_000
    monkeypatch.setattr(R.sys, "executable", "false")  # a worker that exits at once
    dead = R._isolated(["rescalingtension-a"], True, str(tmp_path), False)
    assert dead[0].status == "failed: the worker process exited with code 1"


@pytest.mark.slow
def test_supplefig_bending_necks(tmp_path):
    """Fig. supplefig_Bending at la = 0.9, at the branch's last row (neck radius 1e-3):
    free volume, t_s^s = t_n^s = u = 0 and m_s^s constant (App. "Analytical solution for
    the free volume case"), the neck at the ideal-neck curve; conserved volume, t_s^s
    changes sign across the neck while m_s^s is continuous. Measured: |t| <= 3.1e-3,
    |u| <= 1.6e-6, m spread 7.2e-3 (of 26), neck at 21.5002 against 21.5200; t_s^s
    +50 / -50, m_s^s 34.5 / 34.0 either side."""
    from epishell_jax.analytic import ideal_neck_curve

    es.reproduce("supplefig_bending-a", out=tmp_path)
    es.reproduce("supplefig_bending-b", out=tmp_path)
    a = json.loads(xr.open_dataset(tmp_path / "supplefig_bending-a.nc").attrs["checks"])
    b = json.loads(xr.open_dataset(tmp_path / "supplefig_bending-b.nc").attrs["checks"])
    assert a["stop"] == b["stop"] == "neck"
    assert a["max |t_s^s|"] < 1e-2 and a["max |t_n^s|"] < 1e-2 and a["max |u|"] < 1e-5
    assert a["spread of m_s^s"] < 1e-3 * 26.0
    ideal = float(ideal_neck_curve(np.asarray([0.9]))[0])
    assert abs(a["zeta_c at the last row"] - ideal) < 2e-3 * ideal
    t_before, t_after = b["t_s^s just before and after the neck"]
    assert t_before > 10.0 and t_after < -10.0
    m_before, m_after = b["m_s^s just before and after the neck"]
    assert abs(m_before - m_after) < 0.05 * abs(m_before)


@pytest.mark.slow
def test_quick_nematic_details_and_the_overview(tmp_path):
    """Quick versions of Fig. Nematic b and d (both drawn from the free-volume nematic
    tension diagram) and of Fig. figoverview. Fig. Nematic d's law: with extensile
    nematic tension in the active region (delta zeta_n < 0) the south pole flattens,
    C_k^k(s = 0) falling from the sphere's 2 at every step along every lane. Measured
    (quick, lanes la 0.3, 0.7, to -2): 2 -> 1.74 and 2 -> 1.37."""
    for name in ("nematic-b", "nematic-d", "figoverview"):
        (run,) = es.reproduce(name, quick=True, out=tmp_path)
        assert run.status == "done" and (tmp_path / f"{name}.png").stat().st_size > 10_000
    with xr.open_dataset(tmp_path / "nematic-d.nc", engine="h5netcdf", group="neg_pole") as g:
        assert g.sizes["lane"] == 2
        for k in range(g.sizes["lane"]):
            zeta, c = g["zeta_n"][k].values, g["C_south_pole"][k].values
            ok = np.isfinite(c)
            assert ok.sum() > 5 and c[0] == pytest.approx(2.0, abs=1e-6)
            assert np.all(np.diff(zeta[ok]) < 0) and np.all(np.diff(c[ok]) < 0)
    with xr.open_dataset(tmp_path / "figoverview.nc", engine="h5netcdf") as ov:
        from epishell_jax._reproduce.overview import QUICK_FRACTION, SHAPES

        assert list(ov["stop_reason"].values) == ["reached"] * len(SHAPES)
        ends = [QUICK_FRACTION * s[3] for s in SHAPES]
        assert ov["value"].values == pytest.approx(ends)
