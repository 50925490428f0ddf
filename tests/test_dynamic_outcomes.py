"""The paper's dynamic outcomes (Figs. Bending d, h; Nematic c; NematicBending f), each
classified by `Trajectory.stop_reason` from the undeformed sphere (slow: paper-scale runs).

Every run uses `evolve`'s defaults (129 nodes with redistribution, RKC steps at
tol_t = 1e-3), except the convergence study, which sets its node count, tolerances and
the paper's Euler pair. The times in the docstrings were measured with the paper's
Euler pair (extrapolate=False) at the node counts given (session 6, 2026-12-13, shared
2-core CPU, compilation from a warm persistent cache); at the defaults every case gives
the same classification (session 15).

The two outcomes that needed the redistribution (la = 0.85, zeta_c = 15, two
compartments; la = 0.5, zeta_cn = 50, the poles touch) are in test_remesh_dynamics.py.
"""

import math
import os
import sys

import numpy as np
import pytest

import epishell_jax as es

sys.path.insert(0, os.path.dirname(__file__))
from _shapes import neck_node  # noqa: E402

pytestmark = pytest.mark.slow


def _assert_volume_conserved(tr):
    """Conserved volume (eq:volume_constraint_axial, projected every step): the saved
    volumes stay at the sphere's 4 pi / 3 to 1e-8."""
    vol = np.asarray(tr.observables["volume"])
    assert np.max(np.abs(vol - 4 * math.pi / 3)) / (4 * math.pi / 3) < 1e-8, vol


def test_bending_la035_poles_touch():
    """Fig. Bending d, la = 0.35, zeta_c = 12.5, free volume: the active cap indents
    until the poles touch (self-contact; a torus after fusion).

    Measured (tol_t = 1e-3): self_contact at t = 0.1932 (33 nodes, 24 s), 0.1937
    (65 nodes, 874 steps, 3 redistributions, 20 s), 0.1938 (129 nodes, 27 s); no neck
    forms (neck_radius NaN throughout). With material nodes only: 0.1862, 0.1926,
    0.1940."""
    sc = es.Scene(la=0.35, zeta_c=12.5, profile="sigmoid")
    tr = es.evolve(sc, t_end=3.0, save_every=0.075)
    assert tr.stop_reason == "self_contact"
    o = tr.observables
    assert o["pole_distance"][-1] <= 0.0  # the poles, not a crossing elsewhere
    assert np.all(np.isnan(o["neck_radius"]) | (o["neck_radius"] > 0.1))
    assert 0.17 < float(tr.t_stop) < 0.21


def test_bending_la01_fixed_volume_relaxes_to_the_budded_steady_state():
    """Fig. Bending h, la = 0.1, zeta_c = 40, CONSERVED volume (the caption's panels
    e-i are the conserved-volume case): relaxes (max |v_n| < 1e-4) to an inward bud.

    Measured (tol_t = 1e-3): 129 nodes relaxed at t = 0.2500, 1126 steps, 4
    redistributions, 28 s (with the continue_branch reference below: 100 s); 257 nodes
    relaxed at t = 0.2500 (43 s). With material nodes only: 0.2705 (129) and 0.2509
    (257), and on 65 nodes no relaxation (max |v_n| creeping at 2-4e-3 up to t = 3)."""
    sc = es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=1.0, save_every=0.05)
    assert tr.stop_reason == "relaxed"
    _assert_volume_conserved(tr)
    br = es.continue_branch(es.Scene(la=0.1, profile="sigmoid", volume="fixed"), "zeta_c", 40.0)
    assert br.stop_reason == "reached"
    st = es.solve_steady(sc, guess=br.final, rtol=1e-8)
    # 4.1e-6 at the defaults (benchmarks/README.md, session 15; Euler at tol_t 1e-4: 4.5e-5)
    assert es.delta_shape(tr.final, st) < 2e-5
    P = tr.observables["P"][-1]
    assert abs(P - float(st.P)) < 1e-3 * float(st.P)


def test_bending_la01_free_volume_constricts_a_neck():
    """la = 0.1, zeta_c = 40 with FREE volume is beyond the neck line: the steady branch
    ends in a neck at zeta_c = 37.06 (sigmoid; 29.61 for the step profile, which is the
    ideal-neck condition of App. "Infinitesimal neck", 29.6 at la = 0.1). The dynamics
    constricts a neck at the active boundary.

    Measured (tol_t = 1e-3): neck (radius < 1e-2) at s0 = 0.106 L0 at t = 0.2675 (65
    nodes, 6 s), 0.2665 (129 nodes, 1713 steps, 25 redistributions, 13 s) and 0.2663
    (257 nodes, 47 s). With material nodes only: 0.2205 (129), 0.2484 (257), and 65
    nodes failed at t = 0.186 (neck 0.014, under-resolved)."""
    sc = es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid")
    tr = es.evolve(sc, t_end=3.0, save_every=0.075)
    assert tr.stop_reason == "neck"
    f = tr.final
    i = neck_node(f)
    assert f["x"][i] < 0.02
    # the neck separates the active cap (s0 < la L0) from the rest
    assert abs(f["s0"][i] / math.pi - 0.1) < 0.05  # L0 = pi R0
    assert 0.25 < float(tr.t_stop) < 0.28


def test_nematic_contractile_above_the_fold_constricts_at_the_equator():
    """Fig. Nematic c: la = 1, free volume, zeta_n = 2 above the fold of the steady branch
    (continue_branch(Scene(la=1), "zeta_n", 10).folds = [1.3853], 156 s): the shell
    elongates and an equatorial neck constricts (cell-division-like).

    Measured (tol_t = 1e-3): neck at t = 2.5284 (65 nodes, 5780 steps, 13
    redistributions, 44 s; pole distance 2 -> 7.18, volume 4.19 -> 2.01) and t = 2.5292
    (129 nodes, 90 s). With material nodes only the 65-node run necked at t = 2.325 and
    the 129-node run did not finish in 600 s (the nodes drained out of the neck and the
    per-step nematic Newton struggled there)."""
    sc = es.Scene(la=1.0, zeta_n=2.0)
    tr = es.evolve(sc, t_end=10.0, save_every=0.25)
    assert tr.stop_reason == "neck"
    f = tr.final
    i = neck_node(f)
    # at the equator, by the up-down symmetry of the homogeneous scene
    assert abs(f["s"][i] / f["s"][-1] - 0.5) < 0.05
    zrel = (f["z"][i] - f["z"][0]) / (f["z"][-1] - f["z"][0])
    assert abs(zrel - 0.5) < 0.05
    assert tr.observables["pole_distance"][-1] > 4.0


def test_nematic_contractile_far_above_the_fold_makes_a_tube_with_two_necks():
    """Fig. Nematic e, la = 1, zeta_n = 2.5, free volume: further above the fold than
    Fig. Nematic c, a narrow tube forms around the equator, thins, and two necks,
    symmetric about the equator, constrict at its ends.

    Measured (defaults): neck at t = 2.207 (5196 steps, 12 redistributions, 192 s),
    pole distance 2 -> 12.1; the necks at s / L = 0.276 and 0.724 (radius 0.0098 each),
    the tube's radius at the equator 0.075. At zeta_n = 3 and 4 the whole shell becomes
    one long tube that 129 nodes do not resolve (the runs stop `failed`)."""
    tr = es.evolve(es.Scene(la=1.0, zeta_n=2.5), t_end=10.0, save_every=0.25)
    assert tr.stop_reason == "neck"
    f = tr.final
    x, rel = f["x"], f["s"] / f["s"][-1]
    mins = 1 + np.flatnonzero((x[1:-1] <= x[:-2]) & (x[1:-1] < x[2:]))
    lo, hi = sorted(mins[np.argsort(x[mins])[:2]])  # the two narrowest
    assert x[lo] < 0.02 and x[hi] < 0.02
    assert abs(rel[lo] + rel[hi] - 1.0) < 0.02  # symmetric about the equator
    assert 0.1 < rel[lo] < 0.4
    eq = int(np.argmin(np.abs(rel - 0.5)))
    assert x[eq] > 3 * max(x[lo], x[hi])  # a tube between them, not a third neck
    assert tr.observables["pole_distance"][-1] > 6.0


def test_nematic_contractile_patch_separates_a_nematic_free_bubble():
    """Fig. Nematic h, la = 0.2, zeta_n = 50 (above the steady branch's fold at 42.92),
    conserved volume: a neck forms inside the active region and constricts, and the
    small bubble it separates is nematic-free (q -> 0; App. "Stability of the isotropic
    state": a sphere of radius ~ lc does not order) and nearly spherical.

    Measured (defaults, 129 nodes): neck at t = 0.481 (1793 steps, 76 redistributions,
    107 s), at s0 = 0.079 pi (the active region: s0 < 0.2 pi); the bubble's volume
    7.9e-3 (equivalent radius 0.124), max |q| in it 1.3e-3 (0.999 outside)."""
    sc = es.Scene(la=0.2, zeta_n=50.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=10.0, save_every=0.1)
    assert tr.stop_reason == "neck"
    _assert_volume_conserved(tr)
    f = tr.final
    i = neck_node(f)
    assert f["s0"][i] < 0.2 * math.pi  # in the active region
    bubble = abs(np.trapezoid(math.pi * f["x"][: i + 1] ** 2, f["z"][: i + 1]))
    radius = (3 * bubble / (4 * math.pi)) ** (1 / 3)
    assert 0.05 < radius < 0.3  # comparable to lc = 0.1
    assert np.max(np.abs(f["q"][:i])) < 0.05 < 0.9 < np.max(f["q"][i:])


def test_nematic_contractile_larger_patch_separates_an_ordered_bubble():
    """Fig. Nematic i, la = 0.5, zeta_n = 45 (above the step profile's fold at 35.74),
    conserved volume: again a neck in the active region, but the bubble it separates is
    larger and keeps its nematic order (unlike Fig. Nematic h's).

    Measured (defaults): neck at t = 0.212 (1302 steps, 16 redistributions, 18 s), at
    s0 = 0.124 pi; bubble radius 0.186, max |q| in it 0.74. At zeta_n = 40 the run
    relaxes to a steady shape (t = 1.78, neck radius 0.054)."""
    sc = es.Scene(la=0.5, zeta_n=45.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=10.0, save_every=0.05)
    assert tr.stop_reason == "neck"
    _assert_volume_conserved(tr)
    f = tr.final
    i = neck_node(f)
    assert f["s0"][i] < 0.5 * math.pi
    bubble = abs(np.trapezoid(math.pi * f["x"][: i + 1] ** 2, f["z"][: i + 1]))
    assert 0.12 < (3 * bubble / (4 * math.pi)) ** (1 / 3) < 0.4
    assert np.max(np.abs(f["q"][:i])) > 0.5


def test_nematic_bending_tubes_out_and_in_relax_to_the_steady_shapes():
    """Fig. NematicBending c, la = 0.2, free volume: zeta_cn = -16 grows a tube out of the
    shell, zeta_cn = 16 one into it, and both runs relax to the steady states of the
    branch at the same values (the paper: "dynamics simulations confirm that the shapes
    described above are stable solutions").

    Measured (defaults): relaxed at t = 5.75 (15108 steps, 135 s) and t = 2.81 (8544
    steps, 92 s); pole distance 2.9516 and 1.2451 against the steady 2.9515 and 1.2451;
    Delta_shape to the steady shapes 7.9e-5 and 3.6e-5."""
    for zeta_cn, outward in ((-16.0, True), (16.0, False)):
        sc = es.Scene(la=0.2, zeta_cn=zeta_cn, profile="sigmoid", volume="free")
        tr = es.evolve(sc, t_end=10.0, save_every=0.5)
        assert tr.stop_reason == "relaxed"
        steady = es.continue_branch(sc.replace(zeta_cn=0.0), "zeta_cn", zeta_cn).final
        assert es.delta_shape(tr.final, steady) < 2e-4
        d = tr.observables["pole_distance"][-1]
        assert d == pytest.approx(float(steady.pole_distance), rel=1e-3)
        assert (d > 2.5) if outward else (d < 1.5)


def test_nematic_bending_negative_self_contact_along_a_circle():
    """Fig. NematicBending f, la = 0.3, zeta_cn = -150, fixed volume: self-contact along
    a circle (the meridian crosses itself away from the axis), not at the poles.

    Measured (tol_t = 1e-3): self_contact at t = 0.0411 (65 nodes, 574 steps, 5
    redistributions, 22 s; pole distance 2.79 at contact) and t = 0.0411 (129 nodes,
    738 steps, 29 s). With material nodes only: 0.0415 on 65 nodes, and on 129 nodes
    ~0.6 s a step (t = 0.01 after 185 s, stopped)."""
    sc = es.Scene(la=0.3, zeta_cn=-150.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=1.0, save_every=0.025)
    assert tr.stop_reason == "self_contact"
    _assert_volume_conserved(tr)
    f = tr.final
    assert tr.observables["pole_distance"][-1] > 1.0
    assert np.all(f["x"][1:-1] > 0.0)  # not through the axis: a circle


def test_convergence_case_relaxes_to_the_steady_state_on_257_nodes():
    """App. "Numerical convergence to steady state": zeta_c = 80.73 f(s0, la, sigma_s),
    la = 0.3, conserved volume (the folded shape), relaxed at tol_t = 1e-3 and 1e-4:
    Delta_shape against solve_steady (reached by continue_branch, zeta_c 0 -> 80.73,
    no fold) falls with tol_t and is below 2e-4 at 1e-4, and f^c / P falls likewise
    (the paper's Fig. convergence a, b).

    Measured (benchmarks/README.md): Delta_shape 5.2e-5 at tol_t = 1e-4, below the
    paper's 2e-4. On 129 nodes with material nodes only the run stalled at
    max |v_n| = 2.1e-4: the sigmoid transition was under-resolved."""
    sc = es.Scene(la=0.3, zeta_c=80.73, profile="sigmoid", volume="fixed")
    br = es.continue_branch(es.Scene(la=0.3, profile="sigmoid", volume="fixed"), "zeta_c", 80.73)
    assert br.stop_reason == "reached"
    st = es.solve_steady(sc, guess=br.final, rtol=1e-8)
    dshape, fcP = {}, {}
    for tol in (1e-3, 1e-4):
        # the paper's Euler pair: the study is of its convergence in tol_t
        tr = es.evolve(
            sc,
            t_end=1.0,
            save_every=0.05,
            nodes=257,
            tol_t=tol,
            scheme="doubling",
            extrapolate=False,
        )
        assert tr.stop_reason == "relaxed"
        dshape[tol] = es.delta_shape(tr.final, st)
        P = tr.observables["P"][-1]
        fcP[tol] = abs(tr.observables["fc"][-1] / P)
        assert abs(P - float(st.P)) < 1e-3 * float(st.P)
        _assert_volume_conserved(tr)
    assert dshape[1e-4] < 2e-4  # the paper's Fig. convergence a
    assert dshape[1e-4] < 0.7 * dshape[1e-3]
    assert fcP[1e-4] < 0.7 * fcP[1e-3]
