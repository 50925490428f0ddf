"""The shooting meshes: the pole segments' geometric grids, which reach the interior
step, and the nematic kinds' graded pole regions (`fine_poles`)."""

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._discretisation.mesh import MultipleShooting
from epishell_jax._model.equations import Layout


@pytest.mark.parametrize("split", [False, True])
@pytest.mark.parametrize("segments", [16, 64])
def test_fine_pole_chunks_are_geometric_and_do_not_move_with_the_steps(split, segments):
    eps = 1e-5
    T = 2.0 if split else 1.0
    nodes = None
    for n in (8, 16, 32):
        mcfg = MultipleShooting(segments=segments, steps=n, eps=eps)
        c = mcfg.pole_chunks(True, split)
        assert c > 2 and mcfg.pole_chunks(False, split) == 1
        M = mcfg.total(True, split)
        assert M == segments + 2 * (c - 1)
        mesh = mcfg.build(split, fine_poles=True)
        assert mesh.grids.shape == (M, n + 1) and mesh.chunks == c
        # chunk nodes at eps 4^j from either pole, the same at every n
        np.testing.assert_allclose(mesh.nodes[: c + 1], eps * 4.0 ** np.arange(c + 1), rtol=1e-12)
        np.testing.assert_allclose(
            T - mesh.nodes[::-1][: c + 1], eps * 4.0 ** np.arange(c + 1), rtol=1e-9
        )  # T - (T - d)
        if nodes is not None:
            np.testing.assert_array_equal(mesh.nodes, nodes)
        nodes = mesh.nodes
        # inside the chunks the distance to the pole grows by 4^(1/n) a step
        r = 4.0 ** (1.0 / n)
        for k in range(c):
            d_s = mesh.grids[k]
            np.testing.assert_allclose(d_s[1:] / d_s[:-1], r, rtol=1e-11)
            d_n = T - mesh.grids[M - 1 - k]  # backward (innermost) or forward to the pole
            ratio = d_n[1:] / d_n[:-1]
            np.testing.assert_allclose(ratio, r if k == 0 else 1.0 / r, rtol=1e-9)
        # the grading meets the interior steps: last geometric step within 2x of them
        h_geo = mesh.grids[c - 1, -1] - mesh.grids[c - 1, -2]
        h_int = mesh.grids[c, 1] - mesh.grids[c, 0]
        assert 0.5 < h_geo / h_int < 2.0


@pytest.mark.parametrize("steps", [4, 8, 16, 32])
@pytest.mark.parametrize("segments", [16, 64])
def test_pole_segments_reach_the_interior_step(steps, segments):
    """The isotropic kinds' pole segments grade geometrically from eps until their step is
    the interior one, at every step count: no interior step is more than ~1.1 times its
    distance to the pole at the junction (at 8 steps, ratio 2 would leave 3.5, where
    the default solve of the free-volume sphere finds a spurious root; see
    test_sphere_tension)."""
    mesh = MultipleShooting(segments=segments, steps=steps).build(False)
    g = mesh.grids
    h_int = g[1, 1] - g[1, 0]
    for pole_seg, interior, dist in ((g[0], g[1], g[0]), (g[-1], g[-2], 1.0 - g[-1])):
        # the pole segment's last step is the interior step (to the fit's rescaling)
        assert 0.5 < abs(pole_seg[-1] - pole_seg[-2]) / h_int <= 1.0 + 1e-9
        # the first interior step against its distance to the pole
        h_next = abs(interior[1] - interior[0])
        assert h_next / dist[-1] <= 1.1, (steps, h_next / dist[-1])
        # away from the pole from eps
        assert abs(dist[0] - 1e-5) < 1e-12 and np.all(np.diff(dist) > 0)
    assert np.allclose(np.diff(g[1]), h_int)


def test_nematic_solve_has_the_pole_chunks_as_unknowns():
    """theta + pole values + (M - 2) node states, with M the segments plus the chunks."""
    scene = es.Scene(la=1.0, zeta_cn=-1.0)
    sol = es.solve_steady(scene, segments=16, steps=16, rtol=1.0)
    lay = Layout(scene.kind)
    c = sol.mesh.pole_chunks(True, False)
    M = 16 + 2 * (c - 1)
    assert sol.z.shape == (len(lay.params) + 6 + (M - 2) * lay.n,)
    assert np.asarray(sol.y_grid).shape[:2] == (M, 17)
    # the isotropic kinds keep one pole segment each
    iso = es.solve_steady(es.Scene(la=0.3, zeta_c=1.0), segments=16, steps=16, rtol=1.0)
    assert iso.z.shape == (len(Layout(iso.kind).params) + 6 + 14 * 8,)


def test_bad_mesh_raises():
    with pytest.raises(ValueError, match="segments"):
        MultipleShooting(segments=5)
    with pytest.raises(ValueError, match="steps"):
        MultipleShooting(steps=3)
