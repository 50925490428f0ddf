"""Node redistribution of the dynamics (`evolve(remesh=...)`): the monitor, the transfer
of the fields to the new nodes, and the two dynamic outcomes of the paper that material
nodes alone could not reach (slow: la = 0.85, zeta_c = 15, two compartments; la = 0.5,
zeta_cn = 50, the poles touch)."""

import math
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline

import epishell_jax as es
from epishell_jax._collocation.surface import SF, SURFACE_FIELDS, Surface, sphere_surface
from epishell_jax._dynamics.evolve import initial_nodes
from epishell_jax._dynamics.nodes import (
    equidistributed,
    mesh_imbalance,
    mesh_weights,
    redistribute,
)
from epishell_jax._dynamics.update import curvature_from_shape, volume_area
from epishell_jax._model.equations import L0

sys.path.insert(0, os.path.dirname(__file__))
from _shapes import neck_node  # noqa: E402


def _necked_meridian(depth=0.8, n_dense=200001):
    """A dumbbell: the unit-sphere meridian x = sin t, z = 1 - cos t with x pinched by
    1 - depth exp(-((t - t0) / 0.15)^2) at t0 = 2.2 (a neck of radius ~0.16). Returns
    splines in arclength of x, z, psi, and the arclength L, on a dense polyline."""
    t = np.linspace(0.0, np.pi, n_dense)
    pinch = 1.0 - depth * np.exp(-(((t - 2.2) / 0.15) ** 2))
    x = np.sin(t) * pinch
    z = 1.0 - np.cos(t)
    ds = np.hypot(np.gradient(x, t), np.gradient(z, t))
    s = cumulative_trapezoid(ds, t, initial=0.0)
    psi = np.unwrap(np.arctan2(np.gradient(z, t), np.gradient(x, t)))
    return {k: CubicSpline(s, v) for k, v in (("x", x), ("z", z), ("psi", psi))}, s[-1]


def _surface_on(sp, L, s_nodes, s0_of):
    """A `Surface` on nodes s_nodes of the dense meridian; s0 a given label s0_of(s)."""
    s = np.asarray(s_nodes)
    cols = {"x": sp["x"](s), "z": sp["z"](s), "psi": sp["psi"](s), "s0": s0_of(s)}
    cols["x"][[0, -1]] = 0.0
    cols["psi"][0], cols["psi"][-1] = 0.0, np.pi
    zero = np.zeros_like(s)
    cols.update(C=zero, dC=zero, Cp=zero, u=zero)
    y = np.stack([cols[k] for k in SURFACE_FIELDS], axis=-1)
    return curvature_from_shape(Surface(s=jnp.asarray(s), y=jnp.asarray(y)))


def test_initial_nodes_are_equidistributed():
    """`initial_nodes` (8x denser at the sigmoid transition) is already the
    equidistribution of the monitor on the sphere, so a run starts without a move and
    the first redistributions come from the deformation alone."""
    for la, n in ((0.3, 65), (0.85, 129)):
        sc = es.Scene(la=la, zeta_c=5.0, profile="sigmoid")
        sv = jnp.asarray(sc.values())
        surf = sphere_surface(jnp.asarray(initial_nodes(sc.kind, np.asarray(sv), n)))
        _, W = mesh_weights(sc.kind, sv, surf)
        assert float(mesh_imbalance(W, n - 1)) < 1e-4
    # uniform nodes are far from it (the transition needs 8x the density)
    surf = sphere_surface(jnp.linspace(0.0, math.pi, 65))
    sc = es.Scene(la=0.3, zeta_c=5.0, profile="sigmoid")
    _, W = mesh_weights(sc.kind, jnp.asarray(sc.values()), surf)
    assert float(mesh_imbalance(W, 64)) > math.log(1.5)


def test_redistribution_concentrates_nodes_in_a_neck_and_keeps_the_shape():
    """A dumbbell with a neck of radius ~0.16, exact on 129 uniform nodes. The
    equidistributed nodes are several times denser in the neck, graded, and resolve the
    shape: the surface spline's error in x is 4.2e-6 on them against 1.7e-3 on the
    uniform nodes (measured; 65 / 257 nodes: 8.2e-5 / 3.7e-7 against 5.5e-3 / 5.8e-4).
    Carrying a resolved surface to other nodes (each moved 40 % along its interval)
    keeps x, z to the spline's error, the material label s0 to 3e-8, and the volume.
    The move from under-resolved nodes is not yet balanced; repeated moves converge."""
    sp, L = _necked_meridian()
    s0_of = lambda s: L0 * (s / L + 0.05 * np.sin(2 * np.pi * s / L))  # noqa: E731
    kind = es.Scene().kind  # step profile, la = 1: the geometric monitor alone
    sv = jnp.asarray(es.Scene().values())
    fine = np.linspace(0.0, L, 20001)
    errs = {}
    for n in (129, 257):
        uni = _surface_on(sp, L, np.linspace(0.0, L, n), s0_of)
        sf, W = mesh_weights(kind, sv, uni)
        assert float(mesh_imbalance(W, n - 1)) > math.log(1.5)  # uniform nodes: unresolved
        s = np.asarray(equidistributed(sf, W, n))
        h = np.diff(s)
        x_mid = sp["x"](0.5 * (s[1:] + s[:-1]))
        i_neck = np.argmin(np.where((s[1:] > 0.3 * L) & (s[:-1] < 0.95 * L), x_mid, np.inf))
        assert x_mid[i_neck] < 0.2
        assert h[i_neck] < 0.35 * np.median(h)
        # neighbouring spacings change gradually (the grading limit, 5/3 at grade 0.5)
        assert np.max(np.abs(np.log(h[1:] / h[:-1]))) < math.log(1.7)
        # the new nodes resolve the shape far better than the uniform ones
        eq = _surface_on(sp, L, s, s0_of)
        spl = lambda surf: np.asarray(surf.spline()(jnp.asarray(fine)))[:, SF["x"]]  # noqa: E731
        e_uni = np.max(np.abs(spl(uni) - sp["x"](fine)))
        e_eq = np.max(np.abs(spl(eq) - sp["x"](fine)))
        assert e_eq < 1e-2 * e_uni
        # carry the resolved surface to shifted nodes
        sb = s.copy()
        sb[1:-1] = s[1:-1] + 0.4 * np.diff(s)[1:]
        moved, _ = redistribute(eq, jnp.asarray(sb))
        y = np.asarray(moved.y)
        errs[n] = max(np.max(np.abs(y[:, SF[k]] - sp[k](sb))) for k in ("x", "z"))
        assert errs[n] < 2 * e_eq
        assert np.max(np.abs(y[:, SF["s0"]] - s0_of(sb))) < 1e-7
        V_eq = float(volume_area(eq)[0])
        V_mv = float(volume_area(curvature_from_shape(moved))[0])
        assert abs(V_mv - V_eq) < 2e-5 * V_eq
        # the monitor was read off the under-resolved uniform surface; a few more
        # rounds on resolved surfaces converge to a balanced mesh
        imb = []
        for _ in range(4):
            sf, W = mesh_weights(kind, sv, eq)
            imb.append(float(mesh_imbalance(W, n - 1)))
            eq = _surface_on(sp, L, np.asarray(equidistributed(sf, W, n)), s0_of)
        assert imb[-1] < 0.02 and imb[-1] < imb[0] / 10, imb
    assert errs[129] < 1e-5
    assert errs[257] < errs[129] / 6  # converging (~h^3.5 measured)


def test_redistribution_is_vmappable_and_differentiable():
    """The move is pure JAX: vmapped over two surfaces it equals the single calls, and
    its node positions have finite derivatives (a batched run remeshes per lane)."""
    sp, L = _necked_meridian()
    s0_of = lambda s: L0 * s / L  # noqa: E731
    a = _surface_on(sp, L, np.linspace(0.0, L, 65), s0_of)
    sp2, L2 = _necked_meridian(depth=0.6)
    b = _surface_on(sp2, L2, np.linspace(0.0, L2, 65), s0_of)
    kind, sv = es.Scene().kind, jnp.asarray(es.Scene().values())

    def nodes(surf):
        sf, W = mesh_weights(kind, sv, surf)
        return equidistributed(sf, W, 65)

    both = jax.tree.map(lambda u, v: jnp.stack([u, v]), a, b)
    out = jax.vmap(nodes)(both)
    assert np.max(np.abs(np.asarray(out[0]) - np.asarray(nodes(a)))) < 1e-13
    assert np.max(np.abs(np.asarray(out[1]) - np.asarray(nodes(b)))) < 1e-13
    g = jax.grad(lambda y: jnp.sum(nodes(Surface(s=a.s, y=y)) ** 2))(a.y)
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.parametrize("bad", [1.0, 0.5, -2.0, float("nan"), float("inf"), True, "yes"])
def test_bad_remesh_raises_before_compiling(bad, monkeypatch):
    import epishell_jax._dynamics.evolve as ev

    def boom(*a, **k):  # every compilation of evolve goes through _kernels
        raise AssertionError("compiled before validating")

    monkeypatch.setattr(ev, "_kernels", boom)
    with pytest.raises(ValueError, match="remesh"):
        es.evolve(es.Scene(la=0.3, zeta_c=5.0, profile="sigmoid"), t_end=1.0, remesh=bad)


# --------------------------------------------------------------------------------------
# the two outcomes that need moving nodes (slow)


@pytest.mark.slow
def test_bending_la085_neck_separates_two_compartments():
    """Fig. Bending d, la = 0.85, zeta_c = 15, free volume: a neck constricts at the
    boundary of the active region and separates the passive cap into a second
    compartment.

    Measured (tol_t = 1e-3, remesh 1.5): neck (radius < 1e-2) at t = 1.3486 (65 nodes,
    4827 steps, 47 redistributions, 32 s) and t = 1.3387 (129 nodes, 3593 steps, 45
    redistributions, 36 s); the neck sits at s0 = 0.837 L0 on both. With material
    nodes only (remesh=None) the nodes drain out of the neck (spacing 0.14 across a
    radius 0.026) and the meridian crosses itself at the grid scale first."""
    sc = es.Scene(la=0.85, zeta_c=15.0, profile="sigmoid")
    tr = es.evolve(sc, t_end=3.0, save_every=0.05)
    assert tr.stop_reason == "neck"
    assert int(tr.remeshes) > 0
    assert 1.25 < float(tr.t_stop) < 1.45
    f = tr.final
    i = neck_node(f)
    assert f["x"][i] < 0.0102
    assert abs(f["s0"][i] / L0 - 0.85) < 0.03  # at the active boundary
    # two compartments: on each side of the neck the meridian bulges out well beyond it
    assert np.max(f["x"][:i]) > 0.8 and np.max(f["x"][i:]) > 0.2
    # the neck narrowed monotonically over the last half of the run
    neck = tr.observables["neck_radius"]
    late = neck[np.isfinite(neck)][-10:]
    assert np.all(np.diff(late) < 0)


@pytest.mark.slow
def test_nematic_bending_la05_poles_touch():
    """Fig. NematicBending f, la = 0.5, zeta_cn = 50, fixed volume: the shell indents
    into an inward tube until the poles touch.

    Measured (tol_t = 1e-3, remesh 1.5): self_contact with the pole distance -3e-4 at
    t = 0.3093 (65 nodes, 2937 steps, 9 redistributions, 32 s) and t = 0.3090 (129
    nodes, 1770 steps, 9 redistributions, 43 s). The interior minimum of x (the tube
    wall) stays at 0.044, above the neck threshold. With material nodes only the tube
    held 3 nodes and the step failed at t = 0.2304 (pole distance 0.106)."""
    sc = es.Scene(la=0.5, zeta_cn=50.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=2.0, save_every=0.02)
    assert tr.stop_reason == "self_contact"
    o = tr.observables
    assert o["pole_distance"][-1] <= 0.0  # the poles, not a crossing elsewhere
    assert 0.29 < float(tr.t_stop) < 0.33
    assert np.nanmin(o["neck_radius"]) > 0.03
    V = o["volume"]
    assert np.max(np.abs(V - V[0])) < 1e-8 * V[0]
    f = tr.final
    assert np.all(f["x"][1:-1] > 0.0)
