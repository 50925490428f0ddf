"""Stationary shape equations as pure JAX vector fields (App. "Numerical methods to
determine steady state shapes").

The state is y = (tss, tns, C, psi, x, z, s0, [q, w], I, [v]) with C = C_k^k; q, w exist
only for nematic scenes and v only for fixed volume. Units: R0 = kappa = 1, L0 = pi.
Conventions: outward normal, south pole at z = 0, q > 0 circumferential order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import jax.numpy as jnp
import numpy as np

from .scene import NUMERIC_FIELDS, Kind, Scene

KAPPA = 1.0
L0 = math.pi
V0 = 4.0 * math.pi / 3.0
IDX = {name: i for i, name in enumerate(NUMERIC_FIELDS)}


@dataclass(frozen=True)
class Layout:
    """Names and positions of the state components and of the global unknowns."""

    kind: Kind

    @cached_property
    def state(self) -> tuple[str, ...]:
        names = ["tss", "tns", "C", "psi", "x", "z", "s0"]
        if self.kind.nematic:
            names += ["q", "w"]
        names += ["I"]
        if self.kind.fixed_volume:
            names += ["v"]
        return tuple(names)

    @cached_property
    def params(self) -> tuple[str, ...]:
        """Global unknowns: arclength(s), dummy force, pressure, nematic pole curvatures."""
        names = ["L", "fc"]
        if self.kind.split:
            names += ["L1"]
        if self.kind.fixed_volume:
            names += ["P"]
        if self.kind.nematic:
            names += ["W0", "WL"]
        return tuple(names)

    south_free = ("tss", "C")
    north_free = ("tss", "tns", "C", "z")

    @property
    def n(self) -> int:
        return len(self.state)

    def i(self, name: str) -> int:
        return self.state.index(name)

    def p(self, name: str) -> int:
        return self.params.index(name)


def _sigmoid(x, mu, sigma):
    """f(x, mu, sigma) of eq:sigmoidal and its derivative (overflow-safe)."""
    a = (x - mu) / sigma
    f = 0.5 * (1.0 - jnp.tanh(0.5 * a))
    df = -0.25 / sigma / jnp.cosh(0.5 * a) ** 2
    return f, df


def sigmoids_shape(s0, c):
    """Free-form profile chi(s0) = sum_k c_k f(s0, mu_k, L0 / 2N), mu_k = (k + 1/2) L0 / N,
    and d chi / d s0 (the d_s zeta terms of eq:ode_C need it). `c`: (N,)."""
    N = c.shape[-1]
    mu = (jnp.arange(N, dtype=jnp.float64) + 0.5) * (L0 / N)
    f, df = _sigmoid(jnp.asarray(s0)[..., None], mu, 0.5 * L0 / N)
    return jnp.sum(c * f, axis=-1), jnp.sum(c * df, axis=-1)


def profile_shape(kind: Kind, s0, region, sv):
    """Shape chi(s0) of the activity profile and d chi / d s0.

    `region` is 1 in the active interval and 0 in the passive one (step profiles).
    """
    la = sv[IDX["la"]]
    if kind.profile == "step":
        chi = jnp.asarray(region, dtype=jnp.float64) * jnp.ones_like(s0)
        return chi, jnp.zeros_like(s0)
    if kind.profile == "sigmoid":
        return _sigmoid(s0, la * L0, sv[IDX["width"]] * L0)
    if kind.profile == "sigmoids":
        return sigmoids_shape(s0, sv[len(NUMERIC_FIELDS) :])
    # gaussian: antisymmetric pair centred on the poles, width la (fraction of L0)
    r = s0 / L0
    w2 = la**2
    g_n = jnp.exp(-((1.0 - r) ** 2) / (2 * w2))
    g_s = jnp.exp(-(r**2) / (2 * w2))
    chi = g_n - g_s
    dchi = (g_n * (1.0 - r) / w2 + g_s * r / w2) / L0
    return chi, dchi


def activities(kind: Kind, s0, region, sv):
    """(zeta, zeta_c, zeta_n, zeta_cn) at s0 and their derivatives with respect to s0."""
    chi, dchi = profile_shape(kind, s0, region, sv)
    out, dout = [], []
    for jump, base in (
        ("zeta", "zeta0"),
        ("zeta_c", "zeta_c0"),
        ("zeta_n", "zeta_n0"),
        ("zeta_cn", "zeta_cn0"),
    ):
        out.append(sv[IDX[base]] + sv[IDX[jump]] * chi)
        dout.append(sv[IDX[jump]] * dchi)
    return tuple(out), tuple(dout)


def activity_profile(scene: Scene, s0) -> dict:
    """The active profiles of `scene` at reference arclengths `s0` (0 south pole ... pi
    north pole): numpy arrays `zeta`, `zeta_c`, `zeta_n`, `zeta_cn` (eq:profile,
    eq:profile_smooth_zetac; for a step, the active region s0 <= la L0)."""
    if scene.batched:
        raise ValueError("scene: index a stacked batch first")
    s0 = jnp.asarray(s0, dtype=jnp.float64)
    sv = scene.values()
    region = (s0 <= sv[IDX["la"]] * L0).astype(jnp.float64)
    vals, _ = activities(scene.kind, s0, region, sv)
    return {
        k: np.asarray(v) for k, v in zip(("zeta", "zeta_c", "zeta_n", "zeta_cn"), vals, strict=True)
    }


def unpack(layout: Layout, y):
    d = {name: y[..., i] for i, name in enumerate(layout.state)}
    if not layout.kind.nematic:
        d["q"] = jnp.zeros_like(y[..., 0])
        d["w"] = jnp.zeros_like(y[..., 0])
    return d


def strain(layout: Layout, y, region, sv):
    """Area strain u = (tss - zeta + zeta_n q) / (2K)."""
    d = unpack(layout, y)
    (zeta, _, zeta_n, _), _ = activities(layout.kind, d["s0"], region, sv)
    return (d["tss"] - zeta + zeta_n * d["q"]) / (2.0 * sv[IDX["K"]])


def shape_rhs(layout: Layout, y, theta, region, sv):
    """d y / d s, eq:ode_tss ... eq:ode_I and eq:volume, away from the poles (x != 0)."""
    kind = layout.kind
    d = unpack(layout, y)
    tss, tns, C, psi, x, s0, q, w, I = (
        d[k] for k in ("tss", "tns", "C", "psi", "x", "s0", "q", "w", "I")
    )
    fc = theta[layout.p("fc")]
    P = theta[layout.p("P")] if kind.fixed_volume else 0.0
    K = sv[IDX["K"]]
    (zeta, _zc, zeta_n, zeta_cn), (_dz, dzc, _dzn, dzcn) = activities(kind, s0, region, sv)
    sinp, cosp = jnp.sin(psi), jnp.cos(psi)
    cphi = sinp / x
    css = C - cphi
    cot = cosp / x
    u = (tss - zeta + zeta_n * q) / (2.0 * K)
    ds0 = x / (jnp.sin(s0) * (1.0 + u))
    out = {
        "tss": 2.0 * cot * zeta_n * q - css * tns - fc * sinp,
        "tns": 2.0 * cphi * zeta_n * q + css * tss - 0.5 * P - I / x**2 + fc * cosp,
        "C": (tns - dzc * ds0 + dzcn * ds0 * q + zeta_cn * (w + 2.0 * cot * q)) / (2 * KAPPA),
        "psi": css,
        "x": cosp,
        "z": sinp,
        "s0": ds0,
        "I": x * fc,
    }
    if kind.nematic:
        lc = sv[IDX["lc"]]
        out["q"] = w
        out["w"] = q * (q**2 - 1.0) / (2.0 * lc**2) + cot * (4.0 * cot * q - w)
    if kind.fixed_volume:
        out["v"] = jnp.pi * x**2 * sinp
    return jnp.stack([out[k] for k in layout.state], axis=-1)


def _pole_state(layout: Layout, vals: dict, like):
    z = jnp.zeros_like(like)
    return jnp.stack(
        [jnp.asarray(vals.get(k, z), dtype=jnp.float64) + z for k in layout.state], axis=-1
    )


def south_series(layout: Layout, free, theta, e, region, sv):
    """The regular solution at s = e from the south pole (eq:limit_SP), to O(e^2).

    `free` = (tss(0), C(0)). Odd quantities (tns, psi, x, s0, w) carry their first-order
    term; of the even ones, z, q, I carry the known second-order term and tss, C, v are
    O(e^2) accurate.
    """
    kind = layout.kind
    tss0, C0 = free[0], free[1]
    fc = theta[layout.p("fc")]
    P = theta[layout.p("P")] if kind.fixed_volume else 0.0
    zero = jnp.zeros(())
    (zeta, _, _, _), (_, dzc, _, _) = activities(kind, zero, region, sv)
    u0 = (tss0 - zeta) / (2.0 * sv[IDX["K"]])
    ds0 = 1.0 / jnp.sqrt(1.0 + u0)
    vals = {
        "tss": tss0,
        "tns": 0.5 * e * (C0 * tss0 - P + fc),
        "C": C0 - e * dzc * ds0 / (2 * KAPPA),
        "psi": 0.5 * C0 * e,
        "x": e - C0**2 * e**3 / 24.0,
        "z": 0.25 * C0 * e**2,
        "s0": ds0 * e,
        "I": 0.5 * fc * e**2,
    }
    if kind.nematic:
        W0 = theta[layout.p("W0")]
        vals["q"] = 0.5 * W0 * e**2
        vals["w"] = W0 * e
    if kind.fixed_volume:
        vals["v"] = jnp.pi * C0 * e**4 / 8.0
    return _pole_state(layout, vals, zero)


def north_series(layout: Layout, free, theta, e, region, sv):
    """The regular solution at s = L - e from the north pole (eq:limit_NP), to O(e^2).

    `free` = (tss(L), tns(L), C(L), z(L)). t_n^s(L) is not imposed: the general limits
    d_s t_s^s = -C t_n^s / 2 and d_s C = t_n^s / (2 kappa) are used, and t_n^s(L) = 0
    follows from I(0) = I(L) = 0 and t_n^s(0) = 0 at the solution.
    """
    kind = layout.kind
    tssL, tnsL, CL, zL = free[0], free[1], free[2], free[3]
    fc = theta[layout.p("fc")]
    P = theta[layout.p("P")] if kind.fixed_volume else 0.0
    s0L = jnp.asarray(L0)
    (zeta, _, _, _), (_, dzc, _, _) = activities(kind, s0L, region, sv)
    uL = (tssL - zeta) / (2.0 * sv[IDX["K"]])
    ds0 = 1.0 / jnp.sqrt(1.0 + uL)
    vals = {
        "tss": tssL + e * 0.5 * CL * tnsL,
        "tns": tnsL - e * 0.5 * (CL * tssL - P - fc),
        "C": CL - e * (tnsL - dzc * ds0) / (2 * KAPPA),
        "psi": jnp.pi - 0.5 * CL * e,
        "x": e - CL**2 * e**3 / 24.0,
        "z": zL - 0.25 * CL * e**2,
        "s0": L0 - ds0 * e,
        "I": -0.5 * fc * e**2,
    }
    if kind.nematic:
        WL = theta[layout.p("WL")]
        vals["q"] = 0.5 * WL * e**2
        vals["w"] = -WL * e
    if kind.fixed_volume:
        vals["v"] = V0 - jnp.pi * CL * e**4 / 8.0
    return _pole_state(layout, vals, jnp.zeros(()))


def jump_C(layout: Layout, y_minus, sv):
    """Jump of C_k^k across L1 (active -> passive) that keeps m_s^s continuous."""
    q = y_minus[layout.i("q")] if layout.kind.nematic else 0.0
    dC = (sv[IDX["zeta_c"]] - sv[IDX["zeta_cn"]] * q) / (2 * KAPPA)
    return y_minus.at[layout.i("C")].add(dC)
