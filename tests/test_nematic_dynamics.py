"""Nematic dynamics: the velocity BVP with the nematic active tension and bending terms
(q re-solved on each shape by `solve_nematic`'s collocation), and `evolve` for nematic
scenes."""

import jax
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._collocation import nematic as N
from epishell_jax._collocation import surface as SU
from epishell_jax._collocation import velocity as V
from epishell_jax._dynamics.evolve import surface_from_steady


def _velocity_on_steady(st, n, zero_q=False):
    surf = surface_from_steady(st, n)
    nem = N.solve_nematic(surf, st.scene)
    if zero_q:
        nem = N.NematicField(
            **{**vars(nem), "q_stages": 0 * nem.q_stages, "w_stages": 0 * nem.w_stages}
        )
    kind = st.scene.kind
    f = jax.jit(lambda su, sv, ne: V.solve_velocity(su, kind, sv, 1.0, nematic=ne))
    return f(surf, st.scene.values(), nem)


def _max_v(v):
    y = np.asarray(v.y)
    return max(np.abs(y[:, V.VF["vn"]]).max(), np.abs(y[:, V.VF["vs"]]).max())


def test_steady_nematic_shape_has_zero_velocity(nematic_bending_steady):
    """la = 1, zeta_cn = -2, free volume: on the steady shape (rtol 1e-9) the
    velocity vanishes to the O(h^4) error of the spline surface (measured max |v|
    1.9e-6 on 129 nodes, 1.2e-7 on 257); with q dropped from the velocity problem it is
    6.2: the nematic bending terms are what balances this shape."""
    st = nematic_bending_steady
    v129 = _max_v(_velocity_on_steady(st, 129))
    v257 = _max_v(_velocity_on_steady(st, 257))
    assert v129 < 5e-6 and v257 < 3e-7
    assert 3.3 < np.log2(v129 / v257) < 4.7
    assert _max_v(_velocity_on_steady(st, 129, zero_q=True)) > 1e-2


@pytest.mark.slow
def test_steady_nematic_tension_shape_has_zero_velocity():
    """la = 1, zeta_n = -1, fixed volume: measured max |v| 7.4e-8 (129 nodes), 4.7e-9
    (257); P equals the steady pressure to 4e-8."""
    st = es.solve_steady(es.Scene(zeta_n=-1.0, volume="fixed"), rtol=1e-8)
    v = _velocity_on_steady(st, 129)
    assert _max_v(v) < 2e-7
    assert abs(float(v.P) - float(st.P)) < 1e-6 * float(st.P)
    assert _max_v(_velocity_on_steady(st, 257)) < 1.5e-8


def _deltas(tr, st):
    return np.array(
        [
            es.delta_shape({"s": tr.s[k], "x": tr.fields["x"][k], "z": tr.fields["z"][k]}, st)
            for k in range(len(tr.t))
        ]
    )


@pytest.mark.slow  # the steady shape has zero velocity (default run) checks the terms
def test_nematic_bending_run_approaches_the_steady_shape(nematic_bending_steady):
    """la = 1, zeta_cn = -2, free volume, 33 nodes, t = 0.4: the distance to the steady
    shape falls at every saved state (measured from 0.54 to 0.099), q stays the
    circumferential branch on every shape, and the area is held by K = 1000."""
    st = nematic_bending_steady
    tr = es.evolve(st.scene, t_end=0.4, save_every=0.05, nodes=33, tol_t=1e-3)
    assert tr.stop_reason == "t_end"
    d = _deltas(tr, st)
    assert np.all(np.diff(d[1:]) < 0), d
    assert d[-1] < 0.25 * d[0], d
    q = tr.fields["q"]
    assert np.all(q[:, [0, -1]] == 0.0) and np.all(q[:, 1:-1] > 0) and q.max() < 1.0 + 1e-3
    # q on the last shape equals a fresh solve on it (the warm start changes nothing)
    surf = SU.Surface(s=tr.s[-1], y=np.stack([tr.fields[k][-1] for k in SU.SURFACE_FIELDS], -1))
    fresh = N.solve_nematic(surf, st.scene)
    assert np.max(np.abs(np.asarray(fresh.q) - q[-1])) < 1e-9


@pytest.mark.slow
def test_nematic_bending_run_relaxes_to_the_steady_shape(nematic_bending_steady):
    """la = 1, zeta_cn = -2, free volume, 65 nodes, to relaxation (max |v_n| < 1e-4),
    with the default scheme (RKC) at tol_t = 1e-3 and with the paper's Euler pair at
    tol_t = 1e-4; Delta_shape falls at every saved state in both.

    Measured (Euler, session 6): relaxed at t = 3.89 with Delta_shape 1.57e-4 (tol_t =
    1e-3, 8721 steps, 33 s) and 9.2e-5 (tol_t = 1e-4, 9435 steps, 48 s). Extrapolated
    (session 15): 2.36e-5 at tol_t = 1e-3 and 2.41e-5 at 1e-4, so what remains is the
    O(h^4) error of the 65-node surface, not the time error."""
    st = nematic_bending_steady
    final = {}
    for default, kw in (
        (True, dict()),
        (False, dict(tol_t=1e-4, scheme="doubling", extrapolate=False)),
    ):
        tr = es.evolve(st.scene, t_end=6.0, save_every=0.25, nodes=65, **kw)
        assert tr.stop_reason == "relaxed"
        d = _deltas(tr, st)
        assert np.all(np.diff(d) < 0), d
        final[default] = d[-1]
    assert final[False] < 1.2e-4
    assert final[True] < 5e-5
    # the default scheme is closer than the paper's
    assert final[True] < 0.5 * final[False]


def test_evolve_cli_movie_gif(tmp_path):
    """`epishell evolve --movie FILE.gif` on a short run of the nematic bending scene
    above (same compiled kernel): one GIF frame per saved state, the active region red
    (la = 1: no passive region here)."""
    import json

    from PIL import Image
    from typer.testing import CliRunner

    from epishell_jax.cli import app

    gif = tmp_path / "m.gif"
    res = CliRunner().invoke(
        app,
        [
            "evolve",
            "--la",
            "1",
            "--zeta-cn",
            "-2",
            "--t-end",
            "0.04",
            "--save-every",
            "0.01",
            "--nodes",
            "33",
            "--tol-t",
            "1e-3",
            "--json",
            "--movie",
            str(gif),
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["stop_reason"] == "t_end"
    im = Image.open(gif)
    assert im.n_frames == 5
    im.seek(im.n_frames - 1)
    rgb = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
    assert np.any((rgb[:, 0] > 180) & (rgb[:, 1] < 90) & (rgb[:, 2] < 90))  # active
    res = CliRunner().invoke(app, ["evolve", "--zeta-n", "-1", "--movie", "m.mp4"])
    assert res.exit_code == 2 and "gif" in res.output
