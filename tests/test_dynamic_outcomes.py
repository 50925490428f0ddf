"""The paper's dynamic outcomes (Figs. Bending d, h; Nematic c; NematicBending f), each
classified by `Trajectory.stop_reason` from the undeformed sphere (slow: paper-scale runs).

Wall times below are on the shared 2-core CPU under load (2026-12-13), including
compilation with a warm persistent cache where noted. Each case runs at the smallest node
count / loosest tol_t that gave the classification; where a doubled node count was
affordable it gave the same outcome (numbers in each docstring).

Not here (see benchmarks/README.md, "Dynamics"): la = 0.85, zeta_c = 15 (two
compartments) and la = 0.5, zeta_cn = 50 (poles touching through an inward tube). Both
end on an artefact of the Lagrangian nodes, which drain out of the thinning neck / tube
(node spacing 0.14 against a neck radius 0.026; 3 nodes along a tube of length 1.2 and
radius 0.02): the meridian zig-zags and crosses itself, or the step fails, before the
physical event. They need node redistribution (the paper's bvp solver adapts its mesh).
"""

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._dynamics import delta_shape
from epishell_jax._equations import L0

pytestmark = pytest.mark.slow


def _neck_node(f):
    """Index of the interior minimum of x (the neck) in a final state."""
    x = f["x"]
    return 1 + int(np.argmin(x[1:-1]))


def test_bending_la035_poles_touch():
    """Fig. Bending d, la = 0.35, zeta_c = 12.5, free volume: the active cap indents
    until the poles touch (self-contact; a torus after fusion).

    Measured (tol_t = 1e-3): self_contact at t = 0.1862 (33 nodes, 21 s), 0.1926
    (65 nodes, 23 s, 1241 steps), 0.1940 (129 nodes, 24 s); no neck forms (neck_radius
    NaN throughout)."""
    sc = es.Scene(la=0.35, zeta_c=12.5, profile="sigmoid")
    tr = es.evolve(sc, t_end=3.0, save_every=0.075, nodes=65, tol_t=1e-3)
    assert tr.stop_reason == "self_contact"
    o = tr.observables
    assert o["pole_distance"][-1] <= 0.0  # the poles, not a crossing elsewhere
    assert np.all(np.isnan(o["neck_radius"]) | (o["neck_radius"] > 0.1))
    assert 0.17 < float(tr.t_stop) < 0.21


def test_bending_la01_fixed_volume_relaxes_to_the_budded_steady_state():
    """Fig. Bending h, la = 0.1, zeta_c = 40, CONSERVED volume (the caption's panels
    e-i are the conserved-volume case): relaxes (max |v_n| < 1e-4) to an inward bud.

    Measured (tol_t = 1e-3): 129 nodes relaxed at t = 0.2705, 1167 steps, 9-25 s,
    Delta_shape = 1.6e-4 against solve_steady reached by continue_branch (zeta_c 0 -> 40,
    no fold, 34 s), |P - P_steady| / P = 1.8e-4, f^c / P = -2.5e-5; tol_t = 1e-4:
    Delta_shape 6.3e-5; 257 nodes: relaxed at t = 0.2509, Delta_shape 1.2e-4. On 65
    nodes the run does not relax (max |v_n| creeps at 2-4e-3 up to t = 3)."""
    sc = es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=1.0, save_every=0.05, nodes=129, tol_t=1e-3)
    assert tr.stop_reason == "relaxed"
    br = es.continue_branch(es.Scene(la=0.1, profile="sigmoid", volume="fixed"),
                            "zeta_c", 40.0)
    assert br.stop_reason == "reached"
    st = es.solve_steady(sc, guess=br.final, rtol=1e-8)
    assert delta_shape(tr.final(), st) < 3e-4
    P = tr.observables["P"][-1]
    assert abs(P - float(st.P)) < 1e-3 * float(st.P)


def test_bending_la01_free_volume_constricts_a_neck():
    """la = 0.1, zeta_c = 40 with FREE volume is beyond the neck line: the steady branch
    ends in a neck at zeta_c = 37.06 (sigmoid; 29.61 for the step profile, which is the
    ideal-neck condition of App. "Infinitesimal neck", 29.6 at la = 0.1). The dynamics
    constricts a neck at the active boundary.

    Measured (tol_t = 1e-3): neck (radius < 1e-2) at t = 0.2205 (129 nodes, 15 s) and
    0.2484 (257 nodes, 46 s); 65 nodes fails at t = 0.186 (neck 0.014, under-resolved)."""
    sc = es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid")
    tr = es.evolve(sc, t_end=3.0, save_every=0.075, nodes=129, tol_t=1e-3)
    assert tr.stop_reason == "neck"
    f = tr.final()
    i = _neck_node(f)
    assert f["x"][i] < 0.02
    # the neck separates the active cap (s0 < la L0) from the rest
    assert abs(f["s0"][i] / L0 - 0.1) < 0.05
    assert 0.2 < float(tr.t_stop) < 0.27


def test_nematic_contractile_above_the_fold_constricts_at_the_equator():
    """Fig. Nematic c: la = 1, free volume, zeta_n = 2 above the fold of the steady branch
    (continue_branch(Scene(la=1), "zeta_n", 10).folds = [1.3853], 156 s): the shell
    elongates and an equatorial neck constricts (cell-division-like).

    Measured (tol_t = 1e-3, 65 nodes): neck at t = 2.325, 6483 steps, 30 s; pole
    distance 2 -> 5.68, volume 4.19 -> 2.27. The same run on 129 nodes did not finish in
    600 s on the loaded machine, so the doubling check is not done."""
    sc = es.Scene(la=1.0, zeta_n=2.0)
    tr = es.evolve(sc, t_end=10.0, save_every=0.25, nodes=65, tol_t=1e-3)
    assert tr.stop_reason == "neck"
    f = tr.final()
    i = _neck_node(f)
    # at the equator, by the up-down symmetry of the homogeneous scene
    assert abs(f["s"][i] / f["s"][-1] - 0.5) < 0.05
    zrel = (f["z"][i] - f["z"][0]) / (f["z"][-1] - f["z"][0])
    assert abs(zrel - 0.5) < 0.05
    assert tr.observables["pole_distance"][-1] > 4.0


def test_nematic_bending_negative_self_contact_along_a_circle():
    """Fig. NematicBending f, la = 0.3, zeta_cn = -150, fixed volume: self-contact along
    a circle (the meridian crosses itself away from the axis), not at the poles.

    Measured (tol_t = 1e-3, 65 nodes): self_contact at t = 0.0415, 589 steps, 6 s,
    pole distance 2.79 at contact. The doubling is not done: on 129 nodes a step of this
    nematic scene costs ~0.6 s (t = 0.01 after 185 s, stopped)."""
    sc = es.Scene(la=0.3, zeta_cn=-150.0, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=1.0, save_every=0.025, nodes=65, tol_t=1e-3)
    assert tr.stop_reason == "self_contact"
    f = tr.final()
    assert tr.observables["pole_distance"][-1] > 1.0
    assert np.all(f["x"][1:-1] > 0.0)  # not through the axis: a circle


def test_convergence_case_relaxes_to_the_steady_state_on_257_nodes():
    """App. "Numerical convergence to steady state": zeta_c = 80.73 f(s0, la, sigma_s),
    la = 0.3, conserved volume (the folded shape).

    Measured (tol_t = 1e-3): 257 nodes relaxed at t = 0.0809, 745 steps, 11 s,
    Delta_shape = 1.5e-4 against solve_steady reached by continue_branch (zeta_c 0 ->
    80.73, 126 rows, no fold, 59 s), P = 450.53 vs 450.55. On 129 nodes the run stalls
    at max |v_n| = 2.1e-4 (constant from t = 0.1 to 2, shape fixed to 1e-5, Delta_shape
    2.9e-4): the peak of |v_n| sits at the sigmoid transition (s0 = 0.275 L0, node
    spacing 0.025 against sigma_s = 0.016), so the stall is the spatial error of the
    under-resolved transition, above relax_tol = 1e-4 -- not an oscillation."""
    sc = es.Scene(la=0.3, zeta_c=80.73, profile="sigmoid", volume="fixed")
    tr = es.evolve(sc, t_end=1.0, save_every=0.05, nodes=257, tol_t=1e-3)
    assert tr.stop_reason == "relaxed"
    br = es.continue_branch(es.Scene(la=0.3, profile="sigmoid", volume="fixed"),
                            "zeta_c", 80.73)
    assert br.stop_reason == "reached"
    st = es.solve_steady(sc, guess=br.final, rtol=1e-8)
    assert delta_shape(tr.final(), st) < 3e-4
    P = tr.observables["P"][-1]
    assert abs(P - float(st.P)) < 1e-3 * float(st.P)
