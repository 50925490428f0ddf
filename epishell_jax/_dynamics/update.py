"""The time update of the surface (App. "Time update of the surface"): the explicit
Euler update of the fields at the material nodes with the arclength reparametrisation,
the curvature reset from the shape, the volume projection, and the step-doubling error.

The nodes are material points (Lagrangian): after a step they keep their identity, their
arclength becomes s' = s + dt r_s(s), and all fields are splines on the new s'. The
step-doubling error of the paper (x, z, d_s C_k^k compared between one full step and two
half steps on a grid of X(t) projected onto both results) is evaluated at the nodes,
which are exactly such a projected grid.
"""

from __future__ import annotations

import interpax
import jax
import jax.numpy as jnp

from .._collocation.coefficients import activity_at
from .._collocation.gauss import GAUSS_B, GAUSS_C
from .._collocation.surface import SF, Surface, at_nodes
from .._collocation.velocity import VF, Velocity
from .._model.equations import IDX, KAPPA
from .._model.scene import Kind


def ramp(t, mu_t, sigma_t):
    """1 - f(t, mu_t, sigma_t) of eq:profile_smooth_zetac: the activity switches on."""
    return 0.5 * (1.0 + jnp.tanh(0.5 * (t - mu_t) / sigma_t))


def _node_geometry(surf: Surface):
    y = surf.y
    g = {k: y[:, i] for k, i in SF.items()}
    n = y.shape[0]
    pole = jnp.zeros(n, bool).at[0].set(True).at[-1].set(True)
    xs = jnp.where(pole, 1.0, g["x"])
    g["x_safe"] = xs
    g["pole"] = pole
    g["cot"] = jnp.where(pole, 0.0, jnp.cos(g["psi"]) / xs)
    return g


def node_activity(kind: Kind, sv, surf: Surface, amp):
    g = _node_geometry(surf)
    s0 = g["s0"]
    gg = {"s0": jnp.where(g["pole"], 1.0, s0), "x": g["x_safe"], "u": g["u"]}
    a = activity_at(kind, sv, gg, amp)
    full = activity_at(kind, sv, {"s0": s0, "x": g["x_safe"], "u": g["u"]}, amp)
    # the values at the poles from s0 itself; the derivatives vanish there (symmetry)
    out = {k: full[k] for k in ("zeta", "zeta_c", "zeta_n", "zeta_cn")}
    out.update({k: jnp.where(g["pole"], 0.0, v) for k, v in a.items() if k.startswith("d")})
    return out


def _rates(surf: Surface, vel: Velocity, kind: Kind, sv, amp, nem=None):
    """The rates of change of the fields at the material nodes (a dict), and the rate of
    the arclength element, d_t ln(ds) = v_n C_s^s + d_s v^s."""
    g = _node_geometry(surf)
    a = node_activity(kind, sv, surf, amp)
    v = {k: vel.y[:, i] for k, i in VF.items()}
    ecb = sv[IDX["eta_cb"]]
    psi, C, dC, Cp, u = g["psi"], g["C"], g["dC"], g["Cp"], g["u"]
    sinp, cosp = jnp.sin(psi), jnp.cos(psi)
    Css = C - Cp
    cot, pole = g["cot"], g["pole"]
    vs, dvs, tns, mss, vn, dvn = (v[k] for k in ("vs", "dvs", "tns", "mss", "vn", "dvn"))
    # cot v^s -> d_s v^s at the poles (v^s = 0 there)
    cot_vs = jnp.where(pole, dvs, cot * vs)
    if nem is not None:
        q, w = nem.q, nem.w
        m_n = a["zeta_cn"] * q
        dm_n = 2 * a["zeta_cn"] * q * cot + a["dzeta_cn"] * q + a["zeta_cn"] * w
    else:
        m_n = dm_n = 0.0
    rate = {
        "x": vn * sinp + vs * cosp,
        "z": vs * sinp - vn * cosp,
        "psi": -dvn + vs * Css,
        "C": (mss - 2 * KAPPA * C - a["zeta_c"] + m_n) / ecb,
        "dC": (tns - 2 * KAPPA * dC - a["dzeta_c"] + dm_n) / ecb,
        "Cp": -dvn * cot - vn * Cp**2 + vs * cot * (Css - Cp),
        "u": (1.0 + u) * (dvs + cot_vs + C * vn),
    }
    return g, rate, vn * Css + dvs


def euler_update(surf: Surface, vel: Velocity, kind: Kind, sv, amp, dt, nem=None) -> Surface:
    """One explicit Euler step of the surface fields at the material nodes, then the
    arclength reparametrisation s' = s + dt r_s and d_s' C = (ds/ds') d_s C.

    `nem`: the `NematicField` on `surf` (nematic scenes): eq:bending_constitutive gives
    eta_cb D C_k^k / Dt = mbar_s^s - 2 kappa C_k^k - zeta_c + zeta_cn q, and its s-derivative
    (with d_s mbar_s^s = t_n^s + 2 zeta_cn q cos psi / x, eq:dyneq_mss) the update of
    d_s C_k^k (both only matter for curvature="carried")."""
    g, rate, stretch_rate = _rates(surf, vel, kind, sv, amp, nem)
    new = {k: g[k] + dt * r for k, r in rate.items()}
    new["s0"] = g["s0"]
    stretch = 1.0 + dt * stretch_rate
    new["dC"] = new["dC"] / stretch
    # exact pole values: on the axis, normal along -+e_z, isotropic curvature
    pole = g["pole"]
    new["x"] = jnp.where(pole, 0.0, new["x"])
    new["psi"] = new["psi"].at[0].set(0.0).at[-1].set(jnp.pi)
    new["Cp"] = jnp.where(pole, 0.5 * new["C"], new["Cp"])
    y = jnp.stack([new[k] for k in SF], axis=-1)
    s = surf.s + dt * vel.rs
    return Surface(s=s, y=y)


def surface_rates(surf: Surface, vel: Velocity, kind: Kind, sv, amp, nem=None) -> Surface:
    """d/dt of the surface at its material nodes (a Surface of rates: s holds r_s): the
    limit dt -> 0 of (euler_update(dt) - surf) / dt, the right-hand side F of the
    Runge-Kutta-Chebyshev scheme."""
    g, rate, stretch_rate = _rates(surf, vel, kind, sv, amp, nem)
    pole = g["pole"]
    rate["dC"] = rate["dC"] - g["dC"] * stretch_rate
    rate["x"] = jnp.where(pole, 0.0, rate["x"])
    rate["psi"] = jnp.where(pole, 0.0, rate["psi"])
    rate["Cp"] = jnp.where(pole, 0.5 * rate["C"], rate["Cp"])
    rate["s0"] = jnp.zeros_like(g["s0"])
    y = jnp.stack([rate[k] for k in SF], axis=-1)
    return Surface(s=vel.rs, y=y)


def curvature_from_shape(surf: Surface) -> Surface:
    """Reset C_k^k, d_s C_k^k and C_phi^phi from the meridian angle: C_s^s = d_s psi,
    C_phi^phi = sin psi / x (C_s^s at the poles), d_s C from the spline of C.

    The paper carries C_k^k and its derivative by their own updates. Those drift away
    from d_s psi + sin psi / x at O(dt h^p) per step and nothing pulls them back: a run
    then creeps on with max |v_n| ~ 1e-3 instead of relaxing (measured, zeta_c = 10,
    la = 0.3, 65 nodes). Re-deriving them from psi after each step keeps the velocity
    problem on a consistent geometry, whose fixed points are exactly the steady shapes.
    """
    s, y = surf.s, surf.y
    with jax.numpy_dtype_promotion("standard"):
        sp_psi = interpax.CubicSpline(s, y[:, SF["psi"]], check=False)
        Css = at_nodes(sp_psi, nu=1)
    n = y.shape[0]
    pole = jnp.zeros(n, bool).at[0].set(True).at[-1].set(True)
    x = jnp.where(pole, 1.0, y[:, SF["x"]])
    Cp = jnp.where(pole, Css, jnp.sin(y[:, SF["psi"]]) / x)
    C = Css + Cp
    with jax.numpy_dtype_promotion("standard"):
        dC = at_nodes(interpax.CubicSpline(s, C, check=False), nu=1)
    dC = jnp.where(pole, 0.0, dC)
    y = y.at[:, SF["C"]].set(C).at[:, SF["Cp"]].set(Cp).at[:, SF["dC"]].set(dC)
    return Surface(s=s, y=y)


def volume_area(surf: Surface):
    """Enclosed volume pi int x^2 sin psi ds and area 2 pi int x ds (Gauss quadrature of
    the splines, 3 points per interval)."""
    s = surf.s
    h = jnp.diff(s)
    vals = surf.spline().on_intervals(GAUSS_C)
    x, psi = vals[..., SF["x"]], vals[..., SF["psi"]]
    wq = h[:, None] * jnp.asarray(GAUSS_B)[None]
    return jnp.pi * jnp.sum(wq * x**2 * jnp.sin(psi)), 2 * jnp.pi * jnp.sum(wq * x)


def project_volume(surf: Surface, V0) -> Surface:
    """Restore V = V0 by a uniform normal displacement delta = (V0 - V) / A.

    The Lagrangian Euler update conserves the volume only to O(dt^2) per step (dV/dt = 0
    holds for the velocity, not for the secant step); delta is of that order. Fields are
    moved consistently to first order in delta (eq:var_Cij with a uniform v_n)."""
    V, A = volume_area(surf)
    d = (V0 - V) / A
    g = _node_geometry(surf)
    psi, C, Cp, u = g["psi"], g["C"], g["Cp"], g["u"]
    Css = C - Cp
    new = {
        "x": jnp.where(g["pole"], 0.0, g["x"] + d * jnp.sin(psi)),
        "z": g["z"] - d * jnp.cos(psi),
        "psi": psi,
        "C": C - d * (Css**2 + Cp**2),
        "dC": g["dC"],
        "Cp": jnp.where(g["pole"], 0.5 * (C - d * (Css**2 + Cp**2)), Cp - d * Cp**2),
        "u": u + d * (1.0 + u) * C,
        "s0": g["s0"],
    }
    # arclength: d_s s' = 1 + delta C_s^s (trapezoid between nodes)
    f = 1.0 + d * Css
    s = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (f[1:] + f[:-1]) * jnp.diff(surf.s))])
    return Surface(s=s, y=jnp.stack([new[k] for k in SF], axis=-1))


def step_error(a: Surface, b: Surface):
    """The relative step-doubling error eps_t of App. "Time update of the surface":
    max over interior nodes of |x1 - x2| / |x1|, |z1 - z2| / |z1| and the same for
    d_s C_k^k, leaving out values below 1e-3."""
    ya, yb = a.y[1:-1], b.y[1:-1]

    def rel(i):
        ref = ya[:, i]
        ok = jnp.abs(ref) > 1e-3
        return jnp.max(
            jnp.where(ok, jnp.abs(ref - yb[:, i]) / jnp.where(ok, jnp.abs(ref), 1.0), 0.0)
        )

    e = jnp.maximum(jnp.maximum(rel(SF["x"]), rel(SF["z"])), rel(SF["dC"]))
    return jnp.where(jnp.isfinite(e), e, jnp.inf)
