"""`solve_nematic`: the nematic field on a given shape (eq:ode_nematic_1/2) by Gauss
collocation, against an independent scipy sphere profile and the coupled steady solutions."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_bvp
from scipy.interpolate import CubicSpline

import epishell_jax as es
from epishell_jax._collocation import nematic as N
from epishell_jax._collocation import surface as SU
from epishell_jax._discretisation.sampling import _halves

LC = 0.1


def _steady_q(state, s):
    """q of a steady state at arclengths s (cubic splines of its dense output)."""
    lay = state.layout
    out = np.empty_like(s)
    L1 = float(state.L1) if state.kind.split else None
    for k, (ss, yy, _) in enumerate(_halves(state)):
        sel = np.ones(s.shape, bool) if L1 is None else (s < L1 if k == 0 else s >= L1)
        out[sel] = CubicSpline(ss, yy[:, lay.i("q")])(s[sel])
    return out


@functools.lru_cache(maxsize=2)
def _independent_sphere(lc: float, eps: float = 1e-4):
    """q on the unit sphere by scipy solve_bvp, written here apart from the package (whose
    own sphere profile is also Newton's starting guess): q'' = q (q^2 - 1) / (2 lc^2) +
    cot s (4 cot s q - q') on [eps, pi - eps] with the pole series q = a s^2 at both ends
    (a, b free parameters; the next term, O(s^4), is ~1e-12 at eps = 1e-4)."""

    def fun(r, y, p):
        q, w = y
        cot = np.cos(r) / np.sin(r)
        return np.vstack([w, q * (q * q - 1.0) / (2 * lc * lc) + cot * (4 * cot * q - w)])

    def bc(ya, yb, p):
        a, b = p
        return np.array(
            [ya[0] - a * eps**2, ya[1] - 2 * a * eps, yb[0] - b * eps**2, yb[1] + 2 * b * eps]
        )

    r = np.linspace(eps, math.pi - eps, 2001)
    q0 = np.tanh(np.sin(r) ** 2 / lc**2)
    q0 = np.vstack([q0, np.gradient(q0, r)])
    sol = solve_bvp(fun, bc, r, q0, p=[50.0, 50.0], tol=1e-10, max_nodes=400000)
    assert sol.status == 0, sol.message

    def at(s):
        s = np.asarray(s, dtype=float)
        q, w = sol.sol(np.clip(s, eps, math.pi - eps))
        a, b = sol.p
        south, north = s < eps, s > math.pi - eps
        q = np.where(south, a * s**2, np.where(north, b * (math.pi - s) ** 2, q))
        w = np.where(south, 2 * a * s, np.where(north, -2 * b * (math.pi - s), w))
        return q, w

    return at, 2.0 * sol.p[0]  # W0 = q''(0) = 2 a


def _sphere_errors(n):
    """Max |q - q_ref| and |w - w_ref| at the nodes and |W0 - W0_ref|, on the unit sphere
    with n nodes, against the independent solve above (tol 1e-10)."""
    ref, W0 = _independent_sphere(LC)
    f = es.solve_nematic(SU.sphere_surface(jnp.linspace(0.0, math.pi, n)), es.Scene(lc=LC))
    qq, ww = ref(np.linspace(0.0, math.pi, n))
    return (
        np.max(np.abs(np.asarray(f.q) - qq)),
        np.max(np.abs(np.asarray(f.w) - ww)),
        abs(float(f.W0) - W0),
        f,
    )


def test_sphere_matches_scipy_profile():
    eq, ew, eW, f = _sphere_errors(201)
    # measured 1.8e-9 (q), 2.7e-5 (w, at the poles), 1.6e-2 (W0 = q''(0) ~ 1e2)
    assert eq < 5e-9
    assert ew < 1e-4
    assert eW < 5e-2
    assert int(f.steps) <= 4  # Newton from the (interpolated) scipy profile
    # circumferential order, symmetric about the equator, w(0) = w(L) = 0 to O(h^3)
    q = np.asarray(f.q)
    assert q[0] == 0.0 and q[-1] == 0.0 and q.max() > 0.9
    assert np.max(np.abs(q - q[::-1])) < 1e-10
    assert abs(float(f.w[0])) < 1e-4 and abs(float(f.w[-1])) < 1e-4


def test_collocation_converges_at_fourth_order_in_q():
    """At the nodes Gauss collocation is O(h^6) for regular problems; the regular-singular
    poles (cos psi / x ~ 1/s, q ~ s^2: the pole interval's cubic misses the s^4 term)
    bring it to O(h^4) in q, O(h^3) in w (largest at the poles) and O(h^2) in W0."""
    ns = (41, 81, 161)
    e = np.array([_sphere_errors(n)[:3] for n in ns])
    h = 1.0 / (np.array(ns) - 1.0)
    order = [np.polyfit(np.log(h), np.log(e[:, k]), 1)[0] for k in range(3)]
    assert 3.3 < order[0] < 4.5, (e, order)
    assert 2.7 < order[1] < 3.5, (e, order)
    assert 1.8 < order[2] < 2.3, (e, order)


def test_deformed_steady_shape_matches_coupled_solution(nematic_bending_steady):
    """la = 1, zeta_cn = -2, free volume: q on the shape equals the q of the coupled
    solve. Both errors are small: the steady solve meets rtol 1e-9, the collocation's
    O(h^4) error ~3e-8 at 129 nodes (measured 2.8e-8 at 129, 1.2e-10 at 513)."""
    st = nematic_bending_steady
    assert st.success and float(st.error_estimate) < 1e-9
    errs = {}
    for n in (129, 513):
        f = es.solve_nematic(st, nodes=n)
        s = np.asarray(f.s)
        assert abs(s[-1] - float(st.L)) < 1e-14
        errs[n] = np.max(np.abs(np.asarray(f.q) - _steady_q(st, s)))
    assert errs[129] < 6e-8
    assert errs[513] < 1e-9
    # the pole curvatures W0 = q''(0) of both solves (O(h^2) here: 4.8e-3 at 513)
    f = es.solve_nematic(st, nodes=513)
    assert abs(float(f.W0) - float(st.W0)) < 1e-2
    assert abs(float(f.WL) - float(st.WL)) < 1e-2


@pytest.mark.slow
def test_split_fixed_volume_shape_matches_coupled_solution():
    """la = 0.5, zeta_n = -1, fixed volume (a step profile: C_s^s jumps at L1, so a node
    sits there). Measured 1.0e-8 at 129 and 1.0e-10 at 513 nodes."""
    st = es.solve_steady(es.Scene(la=0.5, zeta_n=-1.0, volume="fixed"), rtol=1e-8)
    f = es.solve_nematic(st, nodes=129)
    assert np.any(np.abs(np.asarray(f.s) - float(st.L1)) < 1e-14)
    assert np.max(np.abs(np.asarray(f.q) - _steady_q(st, np.asarray(f.s)))) < 3e-8
    f = es.solve_nematic(st, nodes=513)
    assert np.max(np.abs(np.asarray(f.q) - _steady_q(st, np.asarray(f.s)))) < 1e-9


def test_core_is_jittable_and_vmaps():
    """The pure core on node arrays: a batch of two spheres (radii 1 and 1.2) equals the
    single solves; on radius R the profile is that of the unit sphere with lc / R."""
    n = 101
    s1 = np.linspace(0.0, math.pi, n)
    R = np.array([1.0, 1.2])
    s = R[:, None] * s1[None]
    x = R[:, None] * np.sin(s1)[None]
    x[:, [0, -1]] = 0.0
    psi = np.broadcast_to(s1, s.shape)
    q0, w0 = N.sphere_guess(s1, LC)
    q0 = np.broadcast_to(q0, s.shape)
    w0 = np.stack([w0, w0 / 1.2])
    core = jax.jit(jax.vmap(lambda a, b, c, d, e: N.nematic_on_nodes(a, b, c, LC, d, e)))
    out = core(*map(jnp.asarray, (s, x, psi, q0, w0)))
    for b in range(2):
        one = jax.jit(lambda a, b_, c, d, e: N.nematic_on_nodes(a, b_, c, LC, d, e))(
            *map(jnp.asarray, (s[b], x[b], psi[b], q0[b], w0[b]))
        )
        assert np.max(np.abs(np.asarray(out.q[b]) - np.asarray(one.q))) < 1e-12
    scaled = es.solve_nematic(SU.sphere_surface(jnp.asarray(s1)), es.Scene(lc=LC / 1.2))
    assert np.max(np.abs(np.asarray(out.q[1]) - np.asarray(scaled.q))) < 1e-9


def test_bad_input_raises_before_compiling(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("compiled")

    monkeypatch.setattr(N, "_jit_core", boom)
    monkeypatch.setattr(N, "_jit_nodes", boom)
    surf = SU.sphere_surface(jnp.linspace(0.0, math.pi, 33))
    with pytest.raises(ValueError, match="shape"):
        es.solve_nematic(np.zeros(5), es.Scene())
    with pytest.raises(ValueError, match="scene"):
        es.solve_nematic(surf)
    with pytest.raises(ValueError, match="nodes"):
        es.solve_nematic(surf, es.Scene(), nodes=65)
    with pytest.raises(ValueError, match="lc"):
        es.solve_nematic(surf, es.Scene(lc=0.6))
    with pytest.raises(ValueError, match="tol"):
        es.solve_nematic(surf, es.Scene(), tol=0.0)
    with pytest.raises(ValueError, match="guess"):
        es.solve_nematic(surf, es.Scene(), guess="sphere")
    bad = SU.Surface(surf.s[::-1], surf.y)
    with pytest.raises(ValueError, match="shape"):
        es.solve_nematic(bad, es.Scene())


def test_tube_radius_law_at_moderate_activity(nematic_bending_steady):
    """eq:cylinder_radius: la = 1, free volume, nematic bending: the middle of the shape
    becomes a tube of C_phi^phi = -zeta_cn / 2 (R_c = 2 kappa / |zeta_cn|). A warm walk
    from the fixture's zeta_cn = -2 to -6 on its mesh (measured: 7e-5 at -6, 5e-8 at -8;
    the paper-scale -15 ... -60 tubes are in test_paper_shapes.py, slow)."""
    st = nematic_bending_steady
    for v in (-3.0, -4.0, -5.0, -6.0):
        st = es.solve_steady(st.scene.replace(zeta_cn=v), guess=st, rtol=1e-9)
    assert bool(st.success) and float(st.error_estimate) < 1e-9
    p = st.sample(20001)
    cpp = float(np.interp(float(st.L) / 2, p["s"], p["Cpp"]))
    assert abs(cpp / 3.0 - 1) < 1e-3
    # the tube is fully ordered at its middle (q -> 1 as l_c / R_c -> 0)
    assert float(np.interp(float(st.L) / 2, p["s"], p["q"])) > 0.99
