"""The coefficients of the velocity problem (`velocity`): y' = A(s) y + B(s) theta + g(s)
for y = (v^s, d_s v^s, t_n^s, mbar_s^s, v_n, d_s v_n) and theta = (P, f^c), from the
force and torque balance of App. "Force and torque balance equations and boundary
conditions" (eq:dyneq_vs ... eq:dyneq_vn) with the constitutive laws substituted, at
interior points of the meridian; the activities there (`activity_at`); and the
integrand weights of the volume and centroid constraints. Units: R0 = kappa = eta = 1.
"""

from __future__ import annotations

import jax.numpy as jnp

from .._model.equations import IDX, KAPPA, activities
from .._model.scene import Kind

ETA = 1.0  # in-plane shear viscosity (units R0 = kappa = eta = 1)


def activity_at(kind: Kind, sv, g, amp):
    """Activities (zeta, zeta_c, zeta_n, zeta_cn) and their s-derivatives at the points of
    `g` (a geometry dict), scaled by the time ramp `amp` (eq:profile_smooth_zetac)."""
    s0 = g["s0"]
    (z, zc, zn, zcn), (dz, dzc, dzn, dzcn) = activities(kind, s0, 1.0, sv)
    # d s0 / d s = x / (x0 (1 + u)), eq:ode_s0
    ds0 = g["x"] / (jnp.sin(s0) * (1.0 + g["u"]))
    act = {"zeta": z, "zeta_c": zc, "zeta_n": zn, "zeta_cn": zcn}
    dact = {"zeta": dz, "zeta_c": dzc, "zeta_n": dzn, "zeta_cn": dzcn}
    out = {k: amp * v for k, v in act.items()}
    out.update({"d" + k: amp * v * ds0 for k, v in dact.items()})
    return out


def _from_entries(entries: dict, rows: int, cols: int, zeros):
    """The (..., rows, cols) array whose (i, j) entry is entries[(i, j)] (else zeros)."""
    out = jnp.zeros((*zeros.shape, rows, cols))
    for (i, j), v in entries.items():
        out = out.at[..., i, j].set(v)
    return out


def coefficient_entries(g, a, sv, zc):
    """The entries of A (.., 6, 6), B (.., 6, 2) and g (.., 6) of y' = A y + B theta + g
    at interior points, as dicts {(row, col): array} of the nonzero entries of A and B
    and a list of g's six rows; and the integrand weights of the two constraints.

    Rows: eq:dyneq_vs (second derivative of v^s), eq:dyneq_tns with t_s^s and
    t_phi^phi - t_s^s substituted, eq:dyneq_mss, eq:dyneq_vn, and the trivial rows.
    The nematic terms (zeta_n q in t_s^s and t_phi^phi - t_s^s, zeta_cn q in mbar) use
    q = g["q"], d_s q = g["w"] when the geometry carries them, else q = 0 (isotropic
    scenes). Also returns the integrand weights of the two constraints (multiplying v_n).
    """
    K, eb, ecb = sv[IDX["K"]], sv[IDX["eta_b"]], sv[IDX["eta_cb"]]
    x, psi, C, dC, Cp, u = g["x"], g["psi"], g["C"], g["dC"], g["Cp"], g["u"]
    sinp, cosp = jnp.sin(psi), jnp.cos(psi)
    cot = cosp / x
    Css = C - Cp
    es = ETA + eb
    q = g.get("q", jnp.zeros_like(x))
    w = g.get("w", jnp.zeros_like(x))
    zeros = jnp.zeros_like(x)
    one = jnp.ones_like(x)
    rows_A = {
        # v^s' = dv^s ; v_n' = dv_n
        (0, 1): one,
        (4, 5): one,
        # eq:dyneq_vs
        (1, 0): cot**2 - (ETA - eb) / es * Css * Cp,
        (1, 1): -cot,
        (1, 2): -Css / es,
        (1, 4): -dC,
        (1, 5): -(eb * C + ETA * (Css - Cp)) / es,
        # eq:dyneq_tns: Cp (t_phi - t_s) + C t_s - cot t_n - P + f^c cos psi
        (2, 0): 2 * ETA * Cp * cot + C * (eb - ETA) * cot,
        (2, 1): -2 * ETA * Cp + C * es,
        (2, 2): -cot,
        (2, 4): 2 * ETA * Cp * (Cp - Css) + C * (eb * C + ETA * (Css - Cp)),
        # eq:dyneq_mss
        (3, 2): one,
        # eq:dyneq_vn
        (5, 0): dC,
        (5, 3): -one / ecb,
        (5, 4): -(Cp**2 + Css**2),
        (5, 5): -cot,
    }
    rows_B = {(1, 1): -sinp / es, (2, 0): -one, (2, 1): cosp}
    zn, zcn = a["zeta_n"], a["zeta_cn"]
    g1 = (-2 * K * g["du"] - a["dzeta"] + a["dzeta_n"] * q + zn * w + 2 * zn * q * cot) / es
    g2 = 2 * Cp * zn * q + C * (2 * K * u + a["zeta"] - zn * q)
    g3 = 2 * zcn * q * cot
    g5 = (2 * KAPPA * C + a["zeta_c"] - zcn * q) / ecb
    w_vol = 2 * jnp.pi * x
    w_cen = x * (C * (g["z"] - zc) - cosp)
    return rows_A, rows_B, [zeros, g1, g2, g3, zeros, g5], w_vol, w_cen


def linear_coefficients(g, a, sv, zc):
    """A (.., 6, 6), B (.., 6, 2), g (.., 6) of y' = A y + B theta + g at interior points
    (`coefficient_entries`), and the constraints' integrand weights w_vol, w_cen."""
    rows_A, rows_B, rows_g, w_vol, w_cen = coefficient_entries(g, a, sv, zc)
    zeros = rows_g[0]
    A = _from_entries(rows_A, 6, 6, zeros)
    B = _from_entries(rows_B, 6, 2, zeros)
    return A, B, jnp.stack(rows_g, axis=-1), w_vol, w_cen


def applied_coefficients(g, a, sv, zc, y, theta):
    """A y + B theta + g (.., 6) at the points of `g` for given values y (.., 6) and
    theta (2,), from the entries (`coefficient_entries`) without forming A and B: the
    linearisation's directions need only this product, and forming A for each of them
    was most of its cost. Also returns w_vol, w_cen."""
    rows_A, rows_B, rows_g, w_vol, w_cen = coefficient_entries(g, a, sv, zc)
    out = list(rows_g)
    for (i, j), v in rows_A.items():
        out[i] = out[i] + v * y[..., j]
    for (i, j), v in rows_B.items():
        out[i] = out[i] + v * theta[j]
    return jnp.stack(out, axis=-1), w_vol, w_cen
