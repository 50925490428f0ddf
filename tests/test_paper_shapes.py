"""Paper-scale steady shapes (slow): nematic tubes (Fig. NematicBending g) and the
bilayered disc of homogeneous extensile nematic tension (App. "Active nematic tension
and bilayered disc")."""

import math
import os
import sys

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import jvp

import epishell_jax as es

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
from scipy_baseline import continuation as scipy_continuation  # noqa: E402
from scipy_baseline import solve_scipy  # noqa: E402

pytestmark = pytest.mark.slow


def tube_measures(st, la):
    """Fig. NematicBending g: the tube length s_tube = s(s0 = la L0) and the tube
    curvature C_phi^phi(s_tube / 2)."""
    p = st.sample(20001)
    s_tube = float(np.interp(la * math.pi, p["s0"], p["s"]))
    cpp = float(np.interp(s_tube / 2, p["s"], p["Cpp"]))
    return s_tube, cpp, p


def cylinder_length(zeta_cn, la):
    """eq:cylinder_length (R0 = kappa = 1)."""
    return -zeta_cn / 2 * (1 - math.cos(la * math.pi))


@pytest.mark.parametrize("la, to, segments", [(1.0, -15.0, 16), (0.7, -15.0, 48)])
def test_tube_radius_and_length(la, to, segments):
    """Free volume, nematic bending: the tube radius follows eq:cylinder_radius to 1e-3
    and the tube length eq:cylinder_length to 5 %. (With 16 segments the la = 0.7 branch
    stalls before -10: see `continue_branch`'s `segments`.)"""
    br = es.continue_branch(
        es.Scene(la=la, volume="free"), "zeta_cn", to, max_steps=300, segments=segments
    )
    assert br.stop_reason == "reached"
    s_tube, cpp, p = tube_measures(br.final, la)
    assert abs(cpp / (-to / 2) - 1) < 1e-3
    assert abs(s_tube / cylinder_length(to, la) - 1) < 0.05
    # the tube is area-preserving (u = 0) and fully ordered (q = 1) at its middle
    mid = np.argmin(np.abs(p["s"] - s_tube / 2))
    assert abs(p["u"][mid]) < 1e-6 and abs(p["q"][mid] - 1) < 1e-3


@pytest.mark.parametrize(("to", "segments"), [(-40.0, 128), (-60.0, 512)])
def test_tube_radius_at_large_activity(to, segments):
    """Issue 2: la = 1, free volume, zeta_cn = -40 and -60 reached by small steps from
    the sphere; C_phi^phi(L/2) = -zeta_cn/2 (eq:cylinder_radius) within 1e-3. The
    segments keep l / R_c ~ 3.5 (with 16 the steps collapse beyond ~ -13); 512 of them are
    affordable because the shooting system is factored block by block (measured: -40 in
    301 rows / 91 s, -60 in 91 rows / 170 s, C_phi(L/2) to 1.2e-7 and 2.6e-8)."""
    br = es.continue_branch(
        es.Scene(la=1.0, volume="free"), "zeta_cn", to, max_steps=600, segments=segments
    )
    assert br.stop_reason == "reached"
    p = br.final.sample(40001)
    cpp = float(np.interp(float(br.final.L) / 2, p["s"], p["Cpp"]))
    assert abs(cpp / (-to / 2) - 1) < 1e-3


def test_short_segments_warn_in_a_long_tube():
    """16 segments held fixed along the la = 1 tube: beyond zeta_cn ~ -14 most steps
    fail in the corrector (Newton leaves its basin), and the branch stalls (measured:
    `max_steps` at -15.885 after 103 corrector failures in 201 steps); it says so
    instead of silently crawling. With the default, adapted segments the same branch
    reaches -20 (measured: 109 rows, 128 segments at the end)."""
    tube = es.Scene(la=1.0, volume="free")
    with pytest.warns(RuntimeWarning, match="more segments"):
        br = es.continue_branch(tube, "zeta_cn", -20.0, max_steps=200, segments=16, throw=False)
    assert br.stop_reason == "max_steps" and float(br.control[-1]) > -17.0
    adapted = es.continue_branch(tube, "zeta_cn", -20.0, max_steps=200)
    assert adapted.stop_reason == "reached" and int(adapted.mesh_segments[-1]) > 16


def test_tube_la03_against_scipy():
    """la = 0.3: the tube is ~9 % shorter
    than eq:cylinder_length, because the junction of the tube with the passive sphere
    (where q drops to ~0.6 and the meridian flares from x = R_c to x ~ 0.3) holds a
    fixed part of the active area, which eq:cylinder_length neglects. An independent
    scipy solve_bvp of the same equations gives the same tube to 1e-6, so the deviation
    belongs to the model at lc = 0.1, not to the numerics."""
    la, to = 0.3, -12.0
    br = es.continue_branch(es.Scene(la=la, volume="free"), "zeta_cn", to, max_steps=300, rtol=1e-7)
    assert br.stop_reason == "reached"
    s_tube, _, _ = tube_measures(br.final, la)
    refs = scipy_continuation("zeta_cn", np.linspace(-0.5, to, 24), la=la, tol=1e-7)
    assert all(r["success"] for r in refs)
    ref = solve_scipy(la=la, zeta_cn=to, tol=1e-8, guess=refs[-1], n_sample=20001)
    s_ref = float(np.interp(la * math.pi, ref["s0"], ref["s"]))
    assert abs(float(br.final.L) - ref["L"]) < 1e-6
    assert abs(s_tube - s_ref) < 1e-6
    ratio = s_tube / cylinder_length(to, la)
    ref_ratio = s_ref / cylinder_length(to, la)
    print(f"la=0.3 zeta_cn={to}: s_tube/L_c = {ratio:.4f} (scipy {ref_ratio:.4f})")


def test_tube_la03_deficit_is_a_finite_lc_effect():
    """The la = 0.3 tube's length deficit against eq:cylinder_length shrinks with the
    nematic coherence length (measured at zeta_cn = -12: s_tube / L_c = 0.9068, 0.9499,
    0.9613 at lc = 0.1, 0.05, 0.025): it comes from the junction, where q relaxes over
    ~lc, not from the tube."""
    la, to = 0.3, -12.0
    ratios = []
    for lc in (0.1, 0.05, 0.025):
        br = es.continue_branch(
            es.Scene(la=la, volume="free", lc=lc), "zeta_cn", to, max_steps=400, segments=32
        )
        assert br.stop_reason == "reached"
        ratios.append(tube_measures(br.final, la)[0] / cylinder_length(to, la))
    assert ratios[0] < 0.92 and ratios[1] > ratios[0] + 0.03 and ratios[2] > ratios[1]
    assert ratios[2] > 0.95


def test_tube_la03_deficit_does_not_shrink_with_activity():
    """la = 0.3 at the paper's lc = 0.1: s_tube / L_c stays at ~0.91 while |zeta_cn|
    doubles (measured 0.9118, 0.9119, 0.9106 at zeta_cn = -20.3, -30.2, -40, 64
    segments), so eq:cylinder_length's 5 % is not reached at any activity. The active
    area A itself is conserved (u = 0), so 1 - s_tube / L_c = int 2 pi (x - R_c) ds / A
    exactly: the active region's area in excess of a cylinder of its arc length. That
    excess sits in the junction with the passive sphere (a flare from x = R_c to x ~
    0.24-0.31, where q drops to ~0.5) and stays ~9 % of A as the tube grows, unlike
    the O(1/|zeta_cn|) end effects eq:cylinder_length neglects; it falls with lc (the
    test above)."""
    la = 0.3
    br = es.continue_branch(
        es.Scene(la=la, volume="free"), "zeta_cn", -40.0, max_steps=600, segments=64
    )
    assert br.stop_reason == "reached"
    ctrl = np.asarray(br.control)
    ratios = []
    for target in (-20.0, -40.0):
        i = int(np.argmin(np.abs(ctrl - target)))
        st, zcn = br.state(i), float(ctrl[i])
        s_tube, cpp, p = tube_measures(st, la)
        assert abs(cpp / (-zcn / 2) - 1) < 1e-3  # eq:cylinder_radius holds
        ratios.append(s_tube / cylinder_length(zcn, la))
        act = p["s"] <= s_tube
        area = np.trapezoid(2 * np.pi * p["x"][act], p["s"][act])
        assert abs(area / (2 * np.pi * (1 - math.cos(la * math.pi))) - 1) < 1e-3
        assert np.max(np.abs(p["u"][act])) < 1e-8
    assert all(0.90 < r < 0.92 for r in ratios) and abs(ratios[1] - ratios[0]) < 0.005


BETA0 = brentq(lambda b: jvp(2, b), 2.5, 3.5)  # smallest positive zero of J_2'
BETA2 = 1.27  # App. "Active nematic tension and bilayered disc"


def disc_measures(st):
    """Disc radius R_d (the largest x), separation 2h (the pole distance: the poles are
    the centres of the two flat discs), u_t = u at the rim, and max q."""
    p = st.sample(4001)
    i = int(np.argmax(p["x"]))
    return dict(
        Rd=float(p["x"][i]),
        two_h=float(st.pole_distance),
        ut=float(p["u"][i]),
        qmax=float(np.max(p["q"])),
    )


def flat_nematic_prediction(ut, K, lc):
    """eq:appendix_flat_nematic_prediction, 2h / R_d (kappa = 1)."""
    return BETA2 * (2.0 / (abs(ut) * BETA0**2 * K * lc**2)) ** (1.0 / 3.0)


def _disc_branch(K, lc=0.1):
    """la = 1, free volume: zeta_n from 0 to -64 K by continuation (through the collapse
    of the sphere to the disc); the measures at the rows nearest -16 K, -32 K, -64 K."""
    sc = es.Scene(la=1.0, volume="free", K=K, lc=lc)
    # default segments: the thin rim makes the shape's rule double them along the branch
    # (measured: K = 1e3 16 -> 64, 168 rows, 88 s; K = 1e4 16 -> 256, 174 rows, 387 s
    # with compilation; before the rule, 16 fixed segments crawled, 600 rows to -6355)
    br = es.continue_branch(sc, "zeta_n", -64.0 * K, ds_max=8.0 * K, max_steps=400)
    assert br.stop_reason == "reached"
    c = np.asarray(br.control)
    out = {}
    for f in (16.0, 32.0, 64.0):
        i = int(np.argmin(np.abs(c + f * K)))
        assert abs(c[i] / (-f * K) - 1) < 0.15
        out[-f * K] = dict(disc_measures(br.state(i)), zeta_n=float(c[i]))
    return out


@pytest.fixture(scope="module")
def discs():
    return {K: _disc_branch(K) for K in (1e3, 1e4)}


@pytest.mark.parametrize("K", [1e3, 1e4])
def test_bilayer_disc_converges(discs, K):
    """As zeta_n -> -inf the shape converges (R_d and 2h change by < 1 % when zeta_n
    doubles) and q -> 0 as 1 / |zeta_n| (q~ = -zeta_n q / 2K stays finite)."""
    m = discs[K]
    a, b = m[-32.0 * K], m[-64.0 * K]
    assert abs(b["Rd"] / a["Rd"] - 1) < 0.01
    assert abs(b["two_h"] / a["two_h"] - 1) < 0.01
    assert b["qmax"] < 0.05
    # q ~ 1 / |zeta_n|
    assert abs(b["qmax"] * b["zeta_n"] / (a["qmax"] * a["zeta_n"]) - 1) < 0.02


def test_disc_asymptotics_improve_with_K(discs):
    """App. "Active nematic tension and bilayered disc", Fig. supplementaryfigdisk b: R_d
    against sqrt(2) lc beta0 and 2h / R_d against eq:appendix_flat_nematic_prediction,
    at zeta_n = -64 K; both approach the asymptotics as K grows (measured: R_d -17.9 %
    / -8.2 %, 2h / R_d +19.8 % / +7.7 % at K = 1e3 / 1e4)."""
    dev = {}
    for K, m in discs.items():
        d = m[-64.0 * K]
        dev[K] = (
            d["Rd"] / (math.sqrt(2) * 0.1 * BETA0) - 1,
            d["two_h"] / d["Rd"] / flat_nematic_prediction(d["ut"], K, 0.1) - 1,
        )
        print(f"K={K:g}: R_d {dev[K][0]:+.2%}, 2h/R_d {dev[K][1]:+.2%}")
    assert abs(dev[1e4][0]) < 0.6 * abs(dev[1e3][0])
    assert abs(dev[1e4][1]) < 0.6 * abs(dev[1e3][1])
