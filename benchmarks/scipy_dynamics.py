"""A plain numpy/scipy implementation of the dynamics scheme of the paper, the BASELINE
against which `es.evolve` is timed (App. "Numerical method for the dynamics of active
shells": force and torque balance, constraints, "Time update of the surface").

It is written apart from epishell_jax's solver code (no epishell_jax import outside
`__main__`, which only uses it for the steady state and Delta_shape):

* **Velocity problem** (eq:dyneq_vs ... eq:dyneq_vn, pole conditions
  v^s = t_n^s = d_s v_n = 0 at both poles, eq:volume_constraint_axial with the unknown P
  and eq:translation_constraint with the unknown f^c). The state is
  y = (v^s, d_s v^s, t_n^s, mbar_s^s, v_n, d_s v_n, r_v, r_c) with the globals
  theta = (P, f^c), the ODE y' = A(s) y + B(s) theta + g(s) with the coefficients of the
  independent reference tests/_velocity_reference.py (its `fun`, transcribed term by term
  into matrix form in `coefficients`; `check_velocity` verifies that the two agree to
  rounding), including its pole limits eq:dyn_limit_SP / eq:dyn_limit_NP at the end nodes.
  Discretised by trapezoidal collocation on the node mesh,
  y_{i+1} - y_i = h_i / 2 (f_i + f_{i+1}), plus the ten boundary conditions
  (v^s, t_n^s, d_s v_n, r_v, r_c at s = 0; v^s, t_n^s, d_s v_n, r_c and r_v (fixed
  volume) or P + eta_V r_v (free volume) at s = L): one scipy.sparse matrix of size
  8 (N+1) + 2, one sparse LU (`splu`, natural column order) per velocity solve. The
  surface fields enter at the nodes themselves; d_s u from a not-a-knot CubicSpline of
  u, z_c by the trapezoid rule. The rate of arclength r_s (d_s r_s = v_n C_s^s + d_s v^s,
  r_s(0) = 0) is the same trapezoid rule applied after the solve (it is decoupled from
  the rest).
* **Surface update** (App. "Time update of the surface"), on material nodes, the same
  scheme as epishell_jax/_dynamics/stepping.py `advance` (curvature="geometric", material nodes,
  no remeshing): explicit Euler of x, z, psi, C_k^k, d_s C_k^k, C_phi^phi, u at the nodes,
  s' = s + dt r_s and d_s' C = (ds/ds') d_s C; step doubling (one full step against two
  half steps, the second half step on a new velocity solve), eps_t = max relative change
  of x, z, d_s C_k^k at the interior nodes leaving out |values| <= 1e-3; dt control
  0.9 sqrt(tol / eps) clipped to [0.3, 2] (accepted) or [0.1, 0.7] (rejected); the
  stability cap dt <= 1 / (2K / eta_b + 2 kappa / eta_cb); after each accepted step the
  volume projection (uniform normal shift (V0 - V) / A) and the curvature re-derived from
  psi (C_s^s = d_s psi and d_s C from not-a-knot CubicSplines, C_phi^phi = sin psi / x);
  the activity ramp 1 - f(t, mu_t, sigma_t); stop when max |v_n| < 1e-4 (of the step's
  first solve) once t > mu_t + 10 sigma_t. Volumes and areas: 3-point Gauss quadrature of
  CubicSplines of x (clamped to d_s x = +-1 at the poles) and psi.
* **Nodes**: uniform in s on the unit sphere (default: with 400 nodes the transition
  width 0.005 L0 spans 2 intervals and the run relaxes, at t = 0.25 as `evolve`;
  `graded=True` concentrates them ~8x at the sigmoid transition instead, as `evolve`'s
  initial nodes do). The neck and self-contact stops of `evolve` are not implemented
  (Fig. Bending h with conserved volume does not reach them), nor its save points (which
  shorten the steps landing on them).
* **Accuracy**: second order in the node spacing (`check_velocity`: the nodal fields
  and P against solve_bvp; d_s v^s at the pole node alone converges at ~1.7).
* **Scene**: Fig. Bending h, la = 0.1, sigmoid profile of width 0.005 L0 in s0,
  zeta_c = 40 (zeta = 0), conserved volume, K = 1000, eta_b = 1, eta_cb = 1e-2, mu_t = 0.01,
  sigma_t = 0.002, tol_t = 1e-3, from the sphere until relaxation. Units R0 = kappa = eta = 1.

Run:
  python benchmarks/scipy_dynamics.py [run] [--nodes 400] [--max-steps M] [--tol-t 1e-3]
      one run, then Delta_shape against the steady state (--no-steady skips it) and a
      table row: nodes, steps (rejected), wall s, ms/step, t_relax, Delta_shape
  python benchmarks/scipy_dynamics.py check
      the velocity solve against scipy solve_bvp (tol 1e-6) on the analytic test surface
      at 100, 200, 400, 800 intervals: errors and observed orders
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings

import numpy as np
from scipy import sparse
from scipy.interpolate import CubicSpline
from scipy.sparse.linalg import splu

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
import _velocity_reference as R  # noqa: E402
from _velocity_reference import analytic_surface, dsigmoid, sigmoid, solve_reference  # noqa: E402

ETA = 1.0
KAPPA = 1.0
L0 = math.pi

#: Fig. Bending h (the parameter names of tests/_velocity_reference.py: activities are
#: zeta0 + dzeta chi(s0), zeta_c0 + dzeta_c chi(s0), chi the sigmoid of centre la L0 and
#: width `width` L0 in s0)
FIGH = dict(
    la=0.1,
    zeta0=0.0,
    dzeta=0.0,
    zeta_c0=0.0,
    dzeta_c=40.0,
    width=0.005,
    K=1000.0,
    eta_b=1.0,
    eta_cb=1e-2,
    eta_V=1e-4,
)

#: surface fields at the nodes (columns of Y), as in tests/_velocity_reference.py
FIELDS = R.FIELDS  # x, z, psi, C, dC, Cp, u, s0
X, Z, PSI, C_, DC, CP, U, S0 = range(8)
#: velocity state (columns of the solution)
VS, DVS, TNS, MSS, VN, DVN, RV, RC = range(8)

GAUSS_C = np.array([0.5 - math.sqrt(15) / 10, 0.5, 0.5 + math.sqrt(15) / 10])
GAUSS_W = np.array([5 / 18, 4 / 9, 5 / 18])


# ------------------------------------------------------------------------------------------
# velocity problem


def _poles(n):
    pole = np.zeros(n, bool)
    pole[0] = pole[-1] = True
    return pole


def activity(p, s0, amp):
    """zeta, zeta_c and their s0-derivatives at s0, times the ramp amplitude."""
    mu, sig = p["la"] * L0, p["width"] * L0
    chi, dchi = sigmoid(s0, mu, sig), dsigmoid(s0, mu, sig)
    return (
        amp * (p["zeta0"] + p["dzeta"] * chi),
        amp * (p["zeta_c0"] + p["dzeta_c"] * chi),
        amp * p["dzeta"] * dchi,
        amp * p["dzeta_c"] * dchi,
    )


def coefficients(Y, du, p, amp, zc):
    """A (n, 8, 8), B (n, 8, 2), g (n, 8) of y' = A y + B theta + g at the nodes.

    The matrix form of `fun` in tests/_velocity_reference.py `solve_reference`, row by row
    (eq:dyneq_vs, eq:dyneq_tns with t_s^s and t_phi^phi - t_s^s substituted, eq:dyneq_mss,
    eq:dyneq_vn, the trivial rows, eq:volume_constraint_axial, eq:translation_constraint);
    at the two end nodes its pole limits (eq:dyn_limit_SP / eq:dyn_limit_NP, with its
    2/3-of-the-forcing limit for d_s^2 v^s). `du`: d_s u at the nodes; `zc`: the centroid
    height."""
    x, z, psi, C, dC, Cp, u, s0 = Y.T
    n = Y.shape[0]
    pole = _poles(n)
    K, eb, ecb = p["K"], p["eta_b"], p["eta_cb"]
    es = ETA + eb
    xs = np.where(pole, 1.0, x)
    sinp, cosp = np.sin(psi), np.cos(psi)
    cot = cosp / xs
    Css = C - Cp
    ze, zc_, dchi_ze, _ = activity(p, s0, amp)
    ds0 = np.where(pole, 1.0, xs / (np.sin(np.where(pole, 1.0, s0)) * (1 + u)))
    dze = dchi_ze * ds0
    Cvn = eb * C + ETA * (Css - Cp)  # coefficient of v_n in t_s^s
    A = np.zeros((n, 8, 8))
    B = np.zeros((n, 8, 2))
    g = np.zeros((n, 8))
    A[:, VS, DVS] = 1.0
    # eq:dyneq_vs
    A[:, DVS, VS] = cot**2 - (ETA - eb) / es * Css * Cp
    A[:, DVS, DVS] = -cot
    A[:, DVS, TNS] = -Css / es
    A[:, DVS, VN] = -dC
    A[:, DVS, DVN] = -Cvn / es
    B[:, DVS, 1] = -sinp / es
    g[:, DVS] = (-2 * K * du - dze) / es
    # eq:dyneq_tns: Cp (t_phi - t_s) + C t_s - cot t_n - P + f^c cos psi
    A[:, TNS, VS] = 2 * ETA * Cp * cot + C * (eb - ETA) * cot
    A[:, TNS, DVS] = -2 * ETA * Cp + C * es
    A[:, TNS, TNS] = -cot
    A[:, TNS, VN] = 2 * ETA * Cp * (Cp - Css) + C * Cvn
    B[:, TNS, 0] = -1.0
    B[:, TNS, 1] = cosp
    g[:, TNS] = C * (2 * K * u + ze)
    # eq:dyneq_mss
    A[:, MSS, TNS] = 1.0
    # eq:dyneq_vn
    A[:, VN, DVN] = 1.0
    A[:, DVN, VS] = dC
    A[:, DVN, MSS] = -1.0 / ecb
    A[:, DVN, VN] = -(Cp**2 + Css**2)
    A[:, DVN, DVN] = -cot
    g[:, DVN] = (2 * KAPPA * C + zc_) / ecb
    # the constraints (x = 0 at the poles)
    A[:, RV, VN] = 2 * np.pi * x
    A[:, RC, VN] = x * (C * (z - zc) - cosp)
    # pole limits (rows d_s v^s, t_n^s, mbar, v_n, d_s v_n)
    for i, sgn in ((0, 1.0), (n - 1, -1.0)):
        A[i, DVS] = 0.0
        B[i, DVS] = 0.0
        A[i, DVS, VN] = -2.0 / 3.0 * dC[i]
        g[i, DVS] = 2.0 / 3.0 * (-2 * K * du[i] - dze[i]) / es
        # t_n^s' = (C t_s^s(pole) - P +- f^c) / 2, t_s^s = 2Ku + zeta + 2 eta_b v^s' + eta_b C v_n
        A[i, TNS] = 0.0
        A[i, TNS, DVS] = eb * C[i]
        A[i, TNS, VN] = 0.5 * eb * C[i] ** 2
        B[i, TNS] = (-0.5, 0.5 * sgn)
        g[i, TNS] = 0.5 * C[i] * (2 * K * u[i] + ze[i])
        A[i, MSS] = 0.0
        A[i, VN] = 0.0
        A[i, DVN] = 0.0
        A[i, DVN, VN] = -0.25 * C[i] ** 2
        A[i, DVN, MSS] = -0.5 / ecb
        g[i, DVN] = 0.5 * (2 * KAPPA * C[i] + zc_[i]) / ecb
    return A, B, g


#: union of the nonzero entries of A (plus the diagonal), and of B
_AMASK = np.eye(8, dtype=bool)
for _k, _l in (
    (VS, DVS),
    (DVS, VS),
    (DVS, DVS),
    (DVS, TNS),
    (DVS, VN),
    (DVS, DVN),
    (TNS, VS),
    (TNS, DVS),
    (TNS, TNS),
    (TNS, VN),
    (MSS, TNS),
    (VN, DVN),
    (DVN, VS),
    (DVN, MSS),
    (DVN, VN),
    (DVN, DVN),
    (RV, VN),
    (RC, VN),
):
    _AMASK[_k, _l] = True
_BMASK = np.zeros((8, 2), bool)
_BMASK[DVS, 1] = _BMASK[TNS, 0] = _BMASK[TNS, 1] = True
_SOUTH_BC = (VS, TNS, DVN, RV, RC)
_NORTH_BC = (VS, TNS, DVN, RC, RV)  # the last: r_v(L) = 0, or P + eta_V r_v(L) = 0


class TrapezoidBVP:
    """The sparse trapezoidal collocation system on n nodes: the sparsity pattern is built
    once, each solve fills the values, builds the CSC matrix and factors it with splu.

    Unknowns: y_i (8 per node, node-major), then P, f^c. Rows: the 5 south conditions,
    8 per interval (y_{i+1} - y_i - h_i/2 (f_i + f_{i+1}) = 0), the 5 north conditions."""

    def __init__(self, n: int):
        self.n = n
        m = n - 1
        self.size = 8 * n + 2
        kA, lA = np.nonzero(_AMASK)
        kB, mB = np.nonzero(_BMASK)
        i = np.arange(m)[:, None]
        rA = 5 + 8 * i + kA[None]
        rB = 5 + 8 * i + kB[None]
        rows = [rA, rA, rB]
        cols = [8 * i + lA[None], 8 * (i + 1) + lA[None], 8 * n + mB[None] + 0 * i]
        self.kA, self.lA, self.kB, self.mB = kA, lA, kB, mB
        self.eye = (kA == lA).astype(float)
        bc_r = np.arange(5)
        bc_rows = [bc_r, 5 + 8 * m + bc_r, [5 + 8 * m + 4]]
        bc_cols = [np.array(_SOUTH_BC), 8 * (n - 1) + np.array(_NORTH_BC), [8 * n]]
        self.rows = np.concatenate([np.ravel(r) for r in rows] + [np.ravel(r) for r in bc_rows])
        self.cols = np.concatenate([np.ravel(c) for c in cols] + [np.ravel(c) for c in bc_cols])
        self.rhs_rows = (5 + 8 * i + np.arange(8)[None]).ravel()

    def solve(self, s, A, B, g, fixed_volume=True, eta_V=1e-4):
        """Returns (y (n, 8), P, f^c, assembly seconds, LU seconds)."""
        t0 = time.perf_counter()
        n = self.n
        h2 = 0.5 * np.diff(s)[:, None]
        Aa = A[:, self.kA, self.lA]
        Ba = B[:, self.kB, self.mB]
        data = np.concatenate(
            [
                (-self.eye[None] - h2 * Aa[:-1]).ravel(),
                (self.eye[None] - h2 * Aa[1:]).ravel(),
                (-h2 * (Ba[:-1] + Ba[1:])).ravel(),
                np.ones(10),
                [0.0 if fixed_volume else 1.0],
            ]
        )
        if not fixed_volume:
            data[-2] = eta_V  # the last north row: eta_V r_v(L) + P = 0
        M = sparse.csc_matrix((data, (self.rows, self.cols)), shape=(self.size, self.size))
        rhs = np.zeros(self.size)
        rhs[self.rhs_rows] = (h2 * (g[:-1] + g[1:])).ravel()
        t1 = time.perf_counter()
        # natural column order: the matrix is banded (interval by interval) but for the
        # two columns of (P, f^c); COLAMD reorders for no gain in fill, at 2x the time
        sol = splu(M, permc_spec="NATURAL").solve(rhs)
        t2 = time.perf_counter()
        return sol[: 8 * n].reshape(n, 8), sol[8 * n], sol[8 * n + 1], t1 - t0, t2 - t1


_SYSTEMS: dict[int, TrapezoidBVP] = {}


def solve_velocity(s, Y, p, amp, fixed_volume=True, zc=None):
    """The velocity on the surface (s, Y) at ramp amplitude `amp`. Returns a dict: y
    (n, 8), P, fc, rs (n,) the rate of arclength, zc, and the assembly / LU seconds
    (the coefficients count as assembly)."""
    t0 = time.perf_counter()
    n = s.size
    sys_ = _SYSTEMS.get(n)
    if sys_ is None:
        sys_ = _SYSTEMS[n] = TrapezoidBVP(n)
    x = Y[:, X]
    if zc is None:
        zc = np.trapezoid(x * Y[:, Z], s) / np.trapezoid(x, s)
    du = CubicSpline(s, Y[:, U])(s, 1)
    A, B, g = coefficients(Y, du, p, amp, zc)
    t_coef = time.perf_counter() - t0
    y, P, fc, t_asm, t_lu = sys_.solve(s, A, B, g, fixed_volume, p["eta_V"])
    # d_s r_s = v_n C_s^s + d_s v^s, r_s(0) = 0, by the same trapezoid rule
    f = y[:, VN] * (Y[:, C_] - Y[:, CP]) + y[:, DVS]
    rs = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(s) * (f[1:] + f[:-1]))])
    return dict(y=y, P=P, fc=fc, rs=rs, zc=zc, t_asm=t_coef + t_asm, t_lu=t_lu)


# ------------------------------------------------------------------------------------------
# surface update


def ramp(t, mu_t, sigma_t):
    """1 - f(t, mu_t, sigma_t) (eq:profile_smooth_zetac): the activity switches on."""
    return 0.5 * (1.0 + math.tanh(0.5 * (t - mu_t) / sigma_t))


def sphere(s0):
    """The unit sphere on nodes at arclengths s0 (0 ... pi)."""
    one = np.ones_like(s0)
    Y = np.stack([np.sin(s0), 1 - np.cos(s0), s0, 2 * one, 0 * one, one, 0 * one, s0], axis=-1)
    Y[[0, -1], X] = 0.0
    return s0.copy(), Y


def initial_nodes(n, p, graded=False):
    """Node arclengths on the unit sphere: uniform, or (graded) equidistributing the
    density 1 + 7 w |d chi / d s0| L0-normalised, ~8x denser at the sigmoid transition."""
    s = np.linspace(0.0, L0, n)
    if not graded:
        return s
    sf = np.linspace(0.0, L0, 20001)
    w = p["width"] * L0
    rho = 1.0 + 7.0 * 4.0 * w * np.abs(dsigmoid(sf, p["la"] * L0, w))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(sf))])
    s = np.interp(np.linspace(0, cum[-1], n), cum, sf)
    s[0], s[-1] = 0.0, L0
    return s


def volume_area(s, Y):
    """pi int x^2 sin psi ds and 2 pi int x ds: 3-point Gauss quadrature on CubicSplines
    of x (clamped, d_s x = +1 / -1 at the poles) and psi (not-a-knot)."""
    h = np.diff(s)
    sg = (s[:-1, None] + h[:, None] * GAUSS_C).ravel()
    wq = (h[:, None] * GAUSS_W).ravel()
    x = CubicSpline(s, Y[:, X], bc_type=((1, 1.0), (1, -1.0)))(sg)
    psi = CubicSpline(s, Y[:, PSI])(sg)
    return np.pi * np.sum(wq * x**2 * np.sin(psi)), 2 * np.pi * np.sum(wq * x)


def euler_update(s, Y, vel, p, amp, dt):
    """One explicit Euler step of the fields at the material nodes (App. "Time update of
    the surface"), then s' = s + dt r_s and d_s' C = (ds / ds') d_s C."""
    x, z, psi, C, dC, Cp, u, s0 = Y.T
    n = s.size
    pole = _poles(n)
    xs = np.where(pole, 1.0, x)
    cot = np.where(pole, 0.0, np.cos(psi) / xs)
    sinp, cosp = np.sin(psi), np.cos(psi)
    Css = C - Cp
    vs, dvs, tns, mss, vn, dvn = vel["y"][:, :6].T
    _, zc_, _, dchi_zc = activity(p, s0, amp)
    # d zeta_c / d s = d zeta_c / d s0 * x / (sin s0 (1 + u)); 0 at the poles (symmetry)
    ds0 = xs / (np.sin(np.where(pole, 1.0, s0)) * (1 + u))
    dzc = np.where(pole, 0.0, dchi_zc * ds0)
    ecb = p["eta_cb"]
    cot_vs = np.where(pole, dvs, cot * vs)  # cot v^s -> d_s v^s at the poles
    new = np.empty_like(Y)
    new[:, X] = np.where(pole, 0.0, x + dt * (vn * sinp + vs * cosp))
    new[:, Z] = z + dt * (vs * sinp - vn * cosp)
    new[:, PSI] = psi + dt * (-dvn + vs * Css)
    new[0, PSI], new[-1, PSI] = 0.0, np.pi
    new[:, C_] = C + dt * (mss - 2 * KAPPA * C - zc_) / ecb
    stretch = 1.0 + dt * (vn * Css + dvs)
    new[:, DC] = (dC + dt * (tns - 2 * KAPPA * dC - dzc) / ecb) / stretch
    new[:, CP] = np.where(
        pole, 0.5 * new[:, C_], Cp + dt * (-dvn * cot - vn * Cp**2 + vs * cot * (Css - Cp))
    )
    new[:, U] = u + dt * (1.0 + u) * (dvs + cot_vs + C * vn)
    new[:, S0] = s0
    return s + dt * vel["rs"], new


def curvature_from_shape(s, Y):
    """C_s^s = d_s psi (not-a-knot spline), C_phi^phi = sin psi / x (C_s^s at the poles),
    C = C_s^s + C_phi^phi, d_s C from the spline of C (0 at the poles)."""
    Y = Y.copy()
    pole = _poles(s.size)
    Css = CubicSpline(s, Y[:, PSI])(s, 1)
    Cp = np.where(pole, Css, np.sin(Y[:, PSI]) / np.where(pole, 1.0, Y[:, X]))
    C = Css + Cp
    dC = CubicSpline(s, C)(s, 1)
    dC[[0, -1]] = 0.0
    Y[:, C_], Y[:, CP], Y[:, DC] = C, Cp, dC
    return s, Y


def project_volume(s, Y, V0):
    """V = V0 by the uniform normal displacement d = (V0 - V) / A (fields to first order
    in d, arclength by d_s s' = 1 + d C_s^s)."""
    V, Ar = volume_area(s, Y)
    d = (V0 - V) / Ar
    pole = _poles(s.size)
    x, z, psi, C, dC, Cp, u, s0 = Y.T
    Css = C - Cp
    new = Y.copy()
    new[:, X] = np.where(pole, 0.0, x + d * np.sin(psi))
    new[:, Z] = z - d * np.cos(psi)
    Cn = C - d * (Css**2 + Cp**2)
    new[:, C_] = Cn
    new[:, CP] = np.where(pole, 0.5 * Cn, Cp - d * Cp**2)
    new[:, U] = u + d * (1.0 + u) * C
    f = 1.0 + d * Css
    s_new = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(s))])
    return s_new, new


def step_error(Ya, Yb):
    """eps_t: max over interior nodes of the relative differences of x, z, d_s C_k^k,
    leaving out reference values with |.| <= 1e-3."""
    e = 0.0
    for i in (X, Z, DC):
        ref, oth = Ya[1:-1, i], Yb[1:-1, i]
        ok = np.abs(ref) > 1e-3
        if ok.any():
            e = max(e, float(np.max(np.abs(ref[ok] - oth[ok]) / np.abs(ref[ok]))))
    return e if math.isfinite(e) else math.inf


def run(
    nodes=400,
    tol_t=1e-3,
    t_end=1.0,
    max_steps=None,
    p=None,
    graded=False,
    fixed_volume=True,
    mu_t=0.01,
    sigma_t=0.002,
    dt0=1e-4,
    dt_max=0.05,
    relax_tol=1e-4,
    dt_min=1e-12,
    s_nodes=None,
    verbose=False,
):
    """Fig. Bending h from the unit sphere until relaxation (or t_end, max_steps accepted
    steps, failure). Returns a dict: steps (accepted), rejected, wall (s), t (at stop),
    relaxed, stop, final (s, x, z and the other fields at the nodes), P, fc, max_vn, and
    timings (seconds: assembly = coefficients + sparse matrix, lu = splu + solve, update =
    Euler updates, step error, volume projection, curvature). `s_nodes`: explicit initial
    node arclengths on the sphere (overrides nodes / graded)."""
    p = dict(FIGH if p is None else p)
    s_init = initial_nodes(nodes, p, graded) if s_nodes is None else np.asarray(s_nodes, float)
    nodes = s_init.size
    s, Y = sphere(s_init)
    V0 = volume_area(s, Y)[0]
    lam = 2 * p["K"] / p["eta_b"] + 2 * KAPPA / p["eta_cb"]
    dt_cap = min(dt_max, 1.0 / lam)
    t, dt, acc, rej = 0.0, dt0, 0, 0
    tim = dict(assembly=0.0, lu=0.0, update=0.0)
    stop, v0 = None, None

    def vel(s_, Y_, amp):
        v = solve_velocity(s_, Y_, p, amp, fixed_volume)
        tim["assembly"] += v["t_asm"]
        tim["lu"] += v["t_lu"]
        return v

    t_start = time.perf_counter()
    while stop is None:
        dt_prev = dt
        dt = min(dt, dt_cap, t_end - t)
        amp0 = ramp(t, mu_t, sigma_t)
        amph = ramp(t + 0.5 * dt, mu_t, sigma_t)
        v0 = vel(s, Y, amp0)
        tu = time.perf_counter()
        full = euler_update(s, Y, v0, p, amp0, dt)
        half = euler_update(s, Y, v0, p, amp0, 0.5 * dt)
        tim["update"] += time.perf_counter() - tu
        vh = vel(*half, amph)
        tu = time.perf_counter()
        two = euler_update(*half, vh, p, amph, 0.5 * dt)
        err = step_error(full[1], two[1])
        ok = err <= tol_t
        fac = 0.9 * math.sqrt(tol_t / max(err, 1e-300))
        dt_new = dt * (min(max(fac, 0.3), 2.0) if ok else min(max(fac, 0.1), 0.7))
        if ok and dt < dt_prev:  # a step shortened to land on t_end does not shrink the next
            dt_new = max(dt_new, dt_prev)
        dt_new = min(dt_new, dt_cap)
        max_vn = float(np.max(np.abs(v0["y"][:, VN])))
        if ok:
            if fixed_volume:
                two = project_volume(*two, V0)
            s_n, Y_n = curvature_from_shape(*two)
            if not (np.all(np.isfinite(Y_n)) and np.all(np.isfinite(s_n))):
                stop = "failed"
            else:
                relaxed = t > mu_t + 10 * sigma_t and max_vn < relax_tol
                s, Y, t, acc = s_n, Y_n, t + dt, acc + 1
                if relaxed:
                    stop = "relaxed"
                elif max_steps is not None and acc >= max_steps:
                    stop = "max_steps"
                elif t >= t_end:
                    stop = "t_end"
        else:
            rej += 1
        tim["update"] += time.perf_counter() - tu
        if stop is None and dt_new < dt_min:
            stop = "failed"
        dt = dt_new
        if verbose and ok and acc % 100 == 0:
            print(
                f"  step {acc} t {t:.4f} dt {dt:.2e} max|vn| {max_vn:.2e} rejected {rej}",
                flush=True,
            )
    wall = time.perf_counter() - t_start
    final = {k: Y[:, i].copy() for i, k in enumerate(FIELDS)}
    final["s"] = s.copy()
    return dict(
        steps=acc,
        rejected=rej,
        wall=wall,
        t=t,
        relaxed=stop == "relaxed",
        stop=stop,
        final=final,
        P=float(v0["P"]),
        fc=float(v0["fc"]),
        max_vn=max_vn,
        timings=tim,
        nodes=nodes,
        tol_t=tol_t,
    )


# ------------------------------------------------------------------------------------------
# checks


#: the test problem of tests/test_dynamics.py and benchmarks/dynamics.py (tension and
#: bending gradients, both with smooth sigmoids, so that d_s zeta and the pole limits enter)
ISO = dict(
    la=0.3,
    zeta0=0.5,
    dzeta=2.0,
    zeta_c0=0.0,
    dzeta_c=5.0,
    width=0.02,
    K=1000.0,
    eta_b=1.0,
    eta_cb=1e-2,
    eta_V=1e-4,
)


class _Captured(Exception):
    pass


def _reference_fun(s, Y, p, fixed_volume=True):
    """The right-hand side `fun` (and z_c) that tests/_velocity_reference.py builds for
    solve_bvp on the surface (s, Y), captured without solving (check of `coefficients`)."""
    got = {}

    def capture(fun, bc, x, y, p=None, **kw):
        got["fun"] = fun
        raise _Captured

    orig = R.solve_bvp
    R.solve_bvp = capture
    try:
        solve_reference(s, Y, p, fixed_volume)
    except _Captured:
        pass
    finally:
        R.solve_bvp = orig
    return got["fun"]


def check_velocity(n_list=(100, 200, 400, 800), tol=1e-6):
    """The trapezoidal velocity solve on the analytic surface of
    tests/_velocity_reference.py (psi = s + 0.12 sin 2s) against scipy solve_bvp (tol
    `tol`) on the spline surface of the finest node set; the coarser node sets are subsets
    of it. Prints per-component errors (relative to each component's max) and the orders."""
    warnings.simplefilter("ignore")
    nmax = max(n_list)
    s_f, Y_f = analytic_surface(nmax + 1)
    # 1. the matrix form equals the reference's right-hand side (same surface data)
    sub = 8
    s_c, Y_c = s_f[::sub], Y_f[::sub]
    fun = _reference_fun(s_c, Y_c, ISO)
    xq = CubicSpline(s_c, Y_c[:, :2], axis=0, bc_type=((1, [1.0, 0.0]), (1, [-1.0, 0.0])))
    from scipy.integrate import quad

    zc = (
        quad(lambda r: xq(r)[0] * xq(r)[1], 0, s_c[-1], epsabs=1e-13, limit=200)[0]
        / quad(lambda r: xq(r)[0], 0, s_c[-1], epsabs=1e-13, limit=200)[0]
    )
    rng = np.random.default_rng(0)
    yr, th = rng.standard_normal((8, s_c.size)), rng.standard_normal(2)
    A, B, g = coefficients(Y_c, CubicSpline(s_c, Y_c[:, U])(s_c, 1), ISO, 1.0, zc)
    mine = np.einsum("nij,jn->in", A, yr) + (B @ th).T + g.T
    ref = fun(s_c, yr, th)
    print(
        f"coefficients vs tests/_velocity_reference.py fun ({s_c.size} nodes, random y, "
        f"theta): max |diff| / max |f| = {np.max(np.abs(mine - ref)) / np.max(np.abs(ref)):.1e}"
    )
    # 2. convergence against solve_bvp
    t0 = time.perf_counter()
    sol, zc_ref = solve_reference(s_f, Y_f, ISO, True, tol=tol, max_nodes=200000)
    t_ref = time.perf_counter() - t0
    print(
        f"solve_bvp reference (tol {tol:g}): status {sol.status}, {sol.x.size} mesh points, "
        f"{t_ref:.1f} s; P = {sol.p[0]:.8f}, f^c = {sol.p[1]:.3e}"
    )
    names = ("vs", "dvs", "tns", "mss", "vn", "dvn")
    print(
        f"{'N':>5} {'solve ms':>8} "
        + " ".join(f"{k:>9}" for k in names)
        + f" {'max':>9} {'order':>6} {'|dP|/P':>9} {'order':>6} {'dfc':>9}"
    )
    prev = None
    rows = []
    for N in sorted(n_list):
        step = nmax // N
        s, Y = s_f[::step], Y_f[::step]
        v = solve_velocity(s, Y, ISO, 1.0, True)
        t0 = time.perf_counter()
        reps = 5
        for _ in range(reps):
            solve_velocity(s, Y, ISO, 1.0, True)
        ms = 1e3 * (time.perf_counter() - t0) / reps
        yref = sol.sol(s)[:6].T
        errs = np.max(np.abs(v["y"][:, :6] - yref), axis=0) / np.max(np.abs(yref), axis=0)
        e, eP = errs.max(), abs(v["P"] - sol.p[0]) / abs(sol.p[0])
        efc = abs(v["fc"] - sol.p[1])
        o = "" if prev is None else f"{math.log2(prev[0] / e):6.2f}"
        oP = "" if prev is None else f"{math.log2(prev[1] / eP):6.2f}"
        print(
            f"{N:>5} {ms:>8.2f} "
            + " ".join(f"{x:>9.2e}" for x in errs)
            + f" {e:>9.2e} {o:>6} {eP:>9.2e} {oP:>6} {efc:>9.2e}"
        )
        prev = (e, eP)
        rows.append((N, e, eP))
    Ns = np.array([r[0] for r in rows], float)
    fit = -np.polyfit(np.log(Ns), np.log([r[1] for r in rows]), 1)[0]
    fitP = -np.polyfit(np.log(Ns), np.log([r[2] for r in rows]), 1)[0]
    print(f"fitted order: max field error {fit:.2f}, P {fitP:.2f}")
    return rows


def _row(res, dshape):
    n = res["steps"]
    return (
        f"{res['nodes']:>6} {n:>6} ({res['rejected']}) {res['wall']:>8.1f} "
        f"{1e3 * res['wall'] / max(n, 1):>8.2f} {res['t']:>8.4f} {dshape:>12.2e}"
    )


def main(argv):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", nargs="?", default="run", choices=("run", "check"))
    ap.add_argument("--nodes", type=int, default=400)
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--tol-t", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--graded", action="store_true")
    ap.add_argument("--no-steady", action="store_true", help="skip Delta_shape")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    if a.mode == "check":
        check_velocity()
        return
    res = run(
        nodes=a.nodes,
        tol_t=a.tol_t,
        t_end=a.t_end,
        max_steps=a.max_steps,
        graded=a.graded,
        verbose=a.verbose,
    )
    tim = res["timings"]
    attempts = res["steps"] + res["rejected"]
    print(
        f"Fig. Bending h, numpy/scipy trapezoid + splu, {a.nodes} nodes "
        f"({'graded' if a.graded else 'uniform'}), tol_t {a.tol_t:g}: stop {res['stop']} at "
        f"t = {res['t']:.4f}, max|v_n| {res['max_vn']:.2e}, P {res['P']:.5f}, "
        f"f^c {res['fc']:.2e}"
    )
    print(
        f"per attempted step ({attempts}, 2 velocity solves each): assembly "
        f"{1e3 * tim['assembly'] / attempts:.2f} ms, LU {1e3 * tim['lu'] / attempts:.2f} ms, "
        f"update {1e3 * tim['update'] / attempts:.2f} ms (wall "
        f"{1e3 * res['wall'] / attempts:.2f} ms)"
    )
    dshape = float("nan")
    if not a.no_steady:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from dynamics import _steady_reference  # (sets jax x64)

        import epishell_jax as es
        from epishell_jax._dynamics.evolve import delta_shape
        from epishell_jax._model.equations import IDX

        sc = es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid", volume="fixed")
        sv = np.asarray(sc.values())
        for k, v in (
            ("la", FIGH["la"]),
            ("zeta_c", FIGH["dzeta_c"]),
            ("width", FIGH["width"]),
            ("K", FIGH["K"]),
            ("eta_b", FIGH["eta_b"]),
            ("eta_cb", FIGH["eta_cb"]),
            ("zeta", FIGH["dzeta"]),
            ("zeta0", FIGH["zeta0"]),
            ("zeta_c0", FIGH["zeta_c0"]),
        ):
            assert abs(float(sv[IDX[k]]) - v) < 1e-15, (k, sv[IDX[k]], v)
        st = _steady_reference(sc)
        dshape = delta_shape(res["final"], st)
    print(
        f"{'nodes':>6} {'steps (rej)':>12} {'wall s':>8} {'ms/step':>8} {'t_relax':>8} "
        f"{'Delta_shape':>12}"
    )
    print(_row(res, dshape))


if __name__ == "__main__":
    main(sys.argv[1:])
