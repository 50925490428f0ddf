"""An independent reference for the velocity BVP: scipy `solve_bvp` on the paper's
equations (eq:dyneq_vs ... eq:dyneq_vn, pole limits eq:dyn_limit_SP/NP, constraints
eq:volume_constraint_axial and eq:translation_constraint), written in numpy from the
paper, not from epishell_jax's code. Used by tests/test_dynamics.py and benchmarks."""

from __future__ import annotations

import numpy as np
from scipy.integrate import quad, solve_bvp
from scipy.interpolate import CubicSpline

FIELDS = ("x", "z", "psi", "C", "dC", "Cp", "u", "s0")

#: the sigmoid scene of the velocity checks (tests/test_dynamics.py, benchmarks/dynamics.py),
#: in the parameter names of `solve_reference`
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


def analytic_surface(n_nodes: int = 129, a: float = 0.12, du: float = 1e-4, dens=None):
    """An up-down symmetric non-spherical closed surface, psi(s) = s + a sin(2 s) on
    [0, pi] (closes exactly by symmetry), with a smooth non-uniform strain and s0 from the
    partial area. Returns node arclengths (n,) and fields (n, 8) in `FIELDS` order."""
    L = np.pi
    if dens is None:
        t = np.linspace(0.0, 1.0, n_nodes)
    else:
        tf = np.linspace(0, 1, 20001)
        cum = np.concatenate([[0], np.cumsum(0.5 * (dens(tf[1:]) + dens(tf[:-1])))])
        t = np.interp(np.linspace(0, cum[-1], n_nodes), cum, tf)
    s = L * t
    psi = s + a * np.sin(2 * s)
    dpsi = 1 + 2 * a * np.cos(2 * s)
    ddpsi = -4 * a * np.sin(2 * s)
    x = np.array(
        [
            quad(lambda r: np.cos(r + a * np.sin(2 * r)), 0, si, epsabs=1e-14, epsrel=1e-14)[0]
            for si in s
        ]
    )
    z = np.array(
        [
            quad(lambda r: np.sin(r + a * np.sin(2 * r)), 0, si, epsabs=1e-14, epsrel=1e-14)[0]
            for si in s
        ]
    )
    x[0] = x[-1] = 0.0
    pole = np.zeros_like(s, bool)
    pole[0] = pole[-1] = True
    xs = np.where(pole, 1.0, x)
    Cp = np.where(pole, dpsi, np.sin(psi) / xs)
    C = dpsi + Cp
    # d/ds (sin psi / x) = cos psi / x (Css - Cp); zero at the poles by symmetry
    dCp = np.where(pole, 0.0, np.cos(psi) / xs * (dpsi - Cp))
    dC = ddpsi + dCp
    # partial area / 2 pi by an accurate quadrature (independent of the node count)
    xf = lambda r: quad(lambda q: np.cos(q + a * np.sin(2 * q)), 0, r, epsabs=1e-14)[0]
    area = np.array([quad(xf, 0, si, epsabs=1e-13)[0] for si in s])
    # a smooth s0 with s0(0) = 0, s0(L) = pi; u consistent with eq:ode_s0 to O(h^2),
    # plus a smooth perturbation (the BVP is linear: any smooth u is a valid coefficient)
    s0 = np.arccos(np.clip(1 - 2 * area / area[-1], -1, 1))
    u = area[-1] / 2 - 1 + du * np.cos(s)
    Y = np.stack([x, z, psi, C, dC, Cp, u, s0], axis=-1)
    return s, Y


def sigmoid(x, mu, sigma):
    return 1.0 - 1.0 / (1.0 + np.exp(-(x - mu) / sigma))


def dsigmoid(x, mu, sigma):
    e = np.exp(-np.abs(x - mu) / sigma)
    return -e / (sigma * (1 + e) ** 2)


def solve_reference(
    s_nodes, Y, p: dict, fixed_volume: bool, tol: float = 1e-9, max_nodes: int = 200000
):
    """scipy solve_bvp of the velocity problem on the spline surface (s_nodes, Y).

    `p`: la, zeta0, dzeta, zeta_c0, dzeta_c, width (fractions of L0), K, eta_b, eta_cb,
    eta_V (sigmoid profiles in s0). Returns the scipy solution and a dict of callables.
    """
    spxz = CubicSpline(s_nodes, Y[:, :2], axis=0, bc_type=((1, [1.0, 0.0]), (1, [-1.0, 0.0])))
    sprest = CubicSpline(s_nodes, Y[:, 2:], axis=0)
    sp = lambda r: np.concatenate([spxz(r), sprest(r)], axis=-1)
    dsp = lambda r: np.concatenate([spxz(r, 1), sprest(r, 1)], axis=-1)
    L = s_nodes[-1]
    eta, kap = 1.0, 1.0
    K, eb, ecb, eV = p["K"], p["eta_b"], p["eta_cb"], p["eta_V"]
    mu, sig = p["la"] * np.pi, p["width"] * np.pi
    xq = lambda r: sp(r)[0]
    zc = (
        quad(lambda r: sp(r)[0] * sp(r)[1], 0, L, epsabs=1e-13, limit=200)[0]
        / quad(xq, 0, L, epsabs=1e-13, limit=200)[0]
    )

    def coeffs(r):
        v = sp(r).T
        x, z, psi, C, dC, Cp, u, s0 = v
        du = dsp(r)[:, 6]
        chi, dchi = sigmoid(s0, mu, sig), dsigmoid(s0, mu, sig)
        ze, zc_ = p["zeta0"] + p["dzeta"] * chi, p["zeta_c0"] + p["dzeta_c"] * chi
        pole = (r <= 0) | (r >= L)
        xs = np.where(pole, 1.0, x)
        ds0 = np.where(pole, 1.0, xs / (np.sin(np.where(pole, 1.0, s0)) * (1 + u)))
        dze = p["dzeta"] * dchi * ds0
        return x, z, psi, C, dC, Cp, u, du, ze, zc_, dze, pole, xs

    def fun(r, y, th):
        P, fc = th
        vs, dvs, tns, mss, vn, dvn, rv, rc = y
        x, z, psi, C, dC, Cp, u, du, ze, zc_, dze, pole, xs = coeffs(r)
        cot = np.cos(psi) / xs
        Css = C - Cp
        tss = (
            2 * K * u
            + ze
            + (eta + eb) * dvs
            + (eb - eta) * cot * vs
            + (eb * C + eta * (Css - Cp)) * vn
        )
        dt = 2 * eta * (cot * vs - dvs + (Cp - Css) * vn)
        d_dvs = (
            -cot * (dvs - cot * vs)
            - vn * dC
            - (eta - eb) / (eta + eb) * Css * Cp * vs
            - (eb * C + eta * (Css - Cp)) / (eta + eb) * dvn
            + (-2 * K * du - dze - Css * tns - fc * np.sin(psi)) / (eta + eb)
        )
        d_tns = Cp * dt + C * tss - cot * tns - P + fc * np.cos(psi)
        d_mss = tns
        bend = (mss - 2 * kap * C - zc_) / ecb
        d_dvn = -cot * dvn - (Cp**2 + Css**2) * vn + vs * dC - bend
        d_rv = 2 * np.pi * x * vn
        d_rc = x * vn * (C * (z - zc) - np.cos(psi))
        # pole limits eq:dyn_limit_SP / eq:dyn_limit_NP
        sgn = np.where(r <= 0, 1.0, -1.0)
        tss0 = 2 * K * u + ze + 2 * eb * dvs + eb * C * vn
        lim_tns = 0.5 * (C * tss0 - P + sgn * fc)
        lim_dvn = -0.25 * C**2 * vn - bend / 2
        # eq:dyn_limit_SP writes 0 for d_s^2 v^s: that is the limit for exactly symmetric
        # data; with v^s = a s + b s^2 the general limit is 2/3 of the regular forcing at
        # the pole (its terms in d_s C, d_s u, d_s zeta vanish for exact data, not for
        # splines), which keeps the reference consistent with its own interior equations
        lim_dvs = 2.0 / 3.0 * (-vn * dC + (-2 * K * du - dze) / (eta + eb))
        out = np.array(
            [
                dvs,
                np.where(pole, lim_dvs, d_dvs),
                np.where(pole, lim_tns, d_tns),
                np.where(pole, 0.0, d_mss),
                np.where(pole, 0.0, dvn),
                np.where(pole, lim_dvn, d_dvn),
                d_rv,
                d_rc,
            ]
        )
        return out

    def bc(ya, yb, th):
        P = th[0]
        last = yb[6] if fixed_volume else P + eV * yb[6]
        return np.array([ya[0], ya[2], ya[5], ya[6], ya[7], yb[0], yb[2], yb[5], yb[7], last])

    mesh = np.linspace(0, L, 401)
    sol = solve_bvp(
        fun, bc, mesh, np.zeros((8, mesh.size)), p=np.zeros(2), tol=tol, max_nodes=max_nodes
    )
    return sol, zc
