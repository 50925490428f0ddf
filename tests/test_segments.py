"""Shooting segments that follow the shape: a warm start takes its segment count from
the guess's curvature (segment length l against the smaller radius of curvature R,
l / R <= 3), and a failed warm start doubles it."""

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._discretisation.segment_rule import MAX_LENGTH_OVER_RADIUS, curvature_integral

TUBE = es.Scene(la=1.0, volume="free")  # homogeneous nematic bending: a tube as zeta_cn < 0


def _walk(values):
    sol = None
    for v in values:
        sol = es.solve_steady(TUBE.replace(zeta_cn=float(v)), guess=sol)
    return sol


def test_sphere_needs_no_more_than_the_default():
    sol = es.solve_steady(es.Scene(la=0.3, zeta_c=2.0, volume="fixed"))
    assert sol.mesh.segments == 16
    assert curvature_integral(sol)[0] / 16 < MAX_LENGTH_OVER_RADIUS


def test_warm_walk_into_a_tube_takes_segments_from_the_shape():
    """The default walk from zeta_cn = -1 to -11 moves from 16 to 32 segments on its own
    (16 segments failed at -14.5 in a walk of the same scene) and every shape keeps
    l / R <= 3 on the segments it was solved with."""
    sol = _walk(np.arange(-1.0, -11.5, -1.0))
    assert sol.success and float(sol.error_estimate) <= 1e-6
    assert sol.mesh.segments == 32
    assert curvature_integral(sol)[0] / 32 <= MAX_LENGTH_OVER_RADIUS


@pytest.mark.slow
def test_warm_walk_reaches_the_issue_tube():
    """The issue's walk, -0.5 to -20 in steps of 0.5, with defaults only; L does not
    depend on the segment count (a solve with twice the segments from the result)."""
    sol = _walk(np.arange(-0.5, -20.25, -0.5))
    assert sol.success and float(sol.error_estimate) <= 1e-6
    assert sol.mesh.segments >= 64
    finer = es.solve_steady(sol.scene, guess=sol, segments=2 * sol.mesh.segments)
    assert abs(float(finer.L) - float(sol.L)) / float(sol.L) < 1e-6
    # the tube's circumferential curvature -zeta_cn / 2 (NematicBending g)
    prof = sol.sample(2001)
    mid = np.abs(prof["s"] - 0.5 * float(sol.L)) < 0.1 * float(sol.L)
    cpp = np.sin(prof["psi"][mid]) / prof["x"][mid]
    assert np.max(np.abs(cpp - 10.0)) < 1e-2


def test_branch_doubles_its_segments_mid_branch():
    """A default branch into the tube moves from 16 to 32 segments where the shape asks
    for them and continues from its last accepted point; its end point equals that of
    the branch run with 32 segments from the start (to 1e-8)."""
    br = es.continue_branch(TUBE, "zeta_cn", to=-10.5)
    assert br.stop_reason == "reached"
    segs = np.asarray(br.mesh_segments)
    assert segs[0] == 16 and segs[-1] == 32 and np.all(np.diff(segs) >= 0)
    fixed = es.continue_branch(TUBE, "zeta_cn", to=-10.5, segments=32)
    assert float(br.control[-1]) == float(fixed.control[-1]) == -10.5
    for f in ("L", "volume", "area", "pole_distance"):
        a, b = float(getattr(br, f)[-1]), float(getattr(fixed, f)[-1])
        assert abs(a - b) / (1 + abs(b)) < 1e-8, (f, a, b)
    # a row before the change (its z and nodes NaN-padded to the last row's length)
    # rebuilds its state on its own segments
    first = br.state(0)
    assert first.success and first.mesh.segments == 16


def test_finest_steps_missing_rtol_ask_for_segments():
    """With the RK4 steps held at `max_steps_per_segment` = 16, a point that misses rtol
    doubles the segments instead of becoming a row above rtol, the first point too (the
    sphere itself misses rtol = 3e-12 on 16 x 16: it waits for 32 segments, then becomes
    the first row). Every row meets rtol and no mesh exceeds the cap (the first mesh
    included)."""
    rtol = 3e-12
    br = es.continue_branch(
        es.Scene(la=0.3, volume="free"), "zeta_c", 6.0, rtol=rtol, max_steps_per_segment=16
    )
    assert br.stop_reason == "reached"
    assert np.all(np.asarray(br.result) == es.RESULTS.successful._value)
    assert np.max(np.asarray(br.error_estimate)) <= rtol
    assert np.all(np.asarray(br.mesh_steps) <= 16)
    assert np.all(np.asarray(br.mesh_segments) == 32)


def test_a_lane_waiting_for_segments_does_not_hold_the_others():
    """In a diagram, a lane whose point misses rtol = 1e-11 mid-branch on the finest
    steps (16) sits out the kernel calls until all live lanes move to twice the
    segments (between steps); every lane's rows meet rtol."""
    d = es.phase_diagram(
        es.Scene(volume="free"),
        "zeta_c",
        [0.3, 0.4],
        8.0,
        rtol=1e-11,
        max_steps_per_segment=16,
        progress=False,
    )
    for b in d.branches:
        assert b.stop_reason == "reached"
        assert np.max(np.asarray(b.error_estimate)) <= 1e-11
        assert np.all(np.asarray(b.mesh_steps) <= 16)
    segs = np.asarray(d.branches[0].mesh_segments)
    assert segs[0] == 16 and segs[-1] >= 32


@pytest.mark.slow
@pytest.mark.parametrize("la", [1.0, 0.5])
def test_default_branch_reaches_the_thin_tube(la):
    """continue_branch to zeta_cn = -60 with defaults (the la = 1 tube needed 512
    segments set by hand); the tube's circumferential curvature is -zeta_cn / 2."""
    br = es.continue_branch(es.Scene(la=la, volume="free"), "zeta_cn", to=-60.0)
    assert br.stop_reason == "reached", (br.stop_reason, float(br.control[-1]))
    prof = br.final.sample(4001)
    x, psi, s0 = prof["x"], prof["psi"], prof["s0"]
    inner = (x > 0) & (s0 < la * np.pi)
    # the tube: the active points whose radius is within 1 % of the active median (the
    # tube holds most of the active arclength)
    tube = np.flatnonzero(inner & (np.abs(x / np.median(x[inner]) - 1) < 0.01))
    assert len(tube) > 1000
    # its middle half (away from the cap and the junction)
    mid = tube[len(tube) // 4 : 3 * len(tube) // 4]
    cpp = np.sin(psi[mid]) / x[mid]
    assert np.max(np.abs(cpp - 30.0)) / 30.0 < 1e-3


def test_a_finished_lane_is_idle_whatever_its_segment_count():
    """A diagram lane that stopped before the live lanes doubled their segments keeps its
    old-size unknowns; the driver must not combine them with the new weights (this
    crashed a 4-lane Bending c diagram: shapes (250,) and (122,))."""
    from epishell_jax._continuation.continue_branch import make_options
    from epishell_jax._continuation.driver import Driver

    scenes = [es.Scene(la=0.2, volume="free"), es.Scene(la=0.3, volume="free")]
    drv = Driver(scenes, make_options(scenes[0], "zeta_c", 5.0, es.ContinuationOptions()))
    lane = drv.lanes[0]
    lane.stop = "neck"
    lane.u, lane.tau = np.zeros(drv.N - 7), np.zeros(drv.N - 7)  # the old, smaller mesh
    assert drv._request(lane)[5] == ("idle",)
