"""The nematic order on the undeformed unit sphere (eq:ode_nematic_1/2 with psi = s,
x = sin s), the initial guess of every nematic solve.

Newton (and even the first shooting residual) from a crude q profile can fail: the
nematic equation, integrated as an initial-value problem across a segment, blows up
(its cubic term) when the start values lie off the q ~ 1 separatrix. The sphere profile
is cheap to get once, in numpy, with scipy's collocation (no compilation), and cached
per lc.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.integrate import solve_bvp


@functools.lru_cache(maxsize=16)
def sphere_nematic(lc: float):
    """(s, q, w = dq/ds, W0, WL) of the branch with q ~ 1 in the bulk, q(0) = q(pi) = 0
    (W0, WL: q''(0) and q''(pi)); None if it does not converge (lc >= 1/2 has only
    q = 0)."""

    def fun(s, y, p):
        q, w = y
        pole = (s == 0.0) | (s == math.pi)
        cot = np.where(pole, 0.0, np.cos(s) / np.where(pole, 1.0, np.sin(s)))
        bulk = q * (q * q - 1.0) / (2.0 * lc * lc) + cot * (4.0 * cot * q - w)
        # at the poles q'' is the free parameter W0 / WL (q ~ W s^2 / 2)
        return np.vstack([w, np.where(s == 0.0, p[0], np.where(s == math.pi, p[1], bulk))])

    def bc(ya, yb, p):
        return np.array([ya[0], ya[1], yb[0], yb[1]])

    s = np.linspace(0.0, math.pi, 401)
    ell = 2.0 * lc
    ga, gb = np.exp(-((s / ell) ** 2)), np.exp(-(((math.pi - s) / ell) ** 2))
    q = (1.0 - ga) * (1.0 - gb)
    w = 2 * s / ell**2 * ga * (1.0 - gb) - 2 * (math.pi - s) / ell**2 * gb * (1.0 - ga)
    sol = solve_bvp(
        fun, bc, s, np.vstack([q, w]), p=[2.0 / ell**2, 2.0 / ell**2], tol=1e-8, max_nodes=200000
    )
    if not sol.success or float(np.max(sol.sol(s)[0])) < 0.05:
        return None
    ss = np.linspace(0.0, math.pi, 4001)
    qq, ww = sol.sol(ss)
    return ss, qq, ww, float(sol.p[0]), float(sol.p[1])
