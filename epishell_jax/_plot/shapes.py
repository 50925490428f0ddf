"""Meridian sections of one shape: active red, passive blue, director lines where the
nematic field is nonzero; a small shape in a diagram's cell; the leading modes of a
spectrum drawn on their shape."""

from __future__ import annotations

import math

import numpy as np

from .style import ACTIVE, PASSIVE, active_mask


def meridian(sol, ax=None, n: int = 400, title: str | None = None):
    """Draw the axisymmetric section (x, z) and its mirror image (-x, z)."""
    import matplotlib.pyplot as plt

    prof = sol.sample(n)
    if ax is None:
        _, ax = plt.subplots(figsize=(4, 4 * max(1.0, float(np.ptp(prof["z"])) / 2.2)))
    x, z = prof["x"], prof["z"]
    act = active_mask(sol, prof)
    for sign in (1, -1):
        for mask, color in ((act, ACTIVE), (~act, PASSIVE)):
            xs = np.where(mask, sign * x, np.nan)
            # keep the curve continuous across the boundary
            ax.plot(xs, np.where(mask, z, np.nan), color=color, lw=2.5)
    if sol.kind.nematic:
        directors(ax, x, z, director_sign(sol.scene) * prof["q"])
    ax.set_aspect("equal")
    ax.set_xlabel("x / R0")
    ax.set_ylabel("z / R0")
    if title:
        ax.set_title(title)
    return ax


def director_sign(scene) -> float:
    """-1 where the figure draws the director of -Q (the paper's convention for a
    negative nematic bending moment in the active region), else 1."""
    return -1.0 if float(scene.zeta_cn) + float(scene.zeta_cn0) < 0 else 1.0


def directors(ax, x, z, q, n: int = 24) -> list:
    """Director lines on a meridian section where |q| >= 0.2, as the surface's director
    lines look from the side: for q > 0 (circumferential order) rings, drawn as chords
    across the section at `n` points; for q < 0 (meridional order) meridians at five
    azimuths phi, drawn as (x cos phi, z). Returns the line artists."""
    out = []
    for i in np.linspace(0, len(x) - 1, n).astype(int)[1:-1]:
        if q[i] >= 0.2:
            out += ax.plot([-x[i], x[i]], [z[i], z[i]], color="k", lw=0.5, alpha=0.5)
    along = q <= -0.2
    if np.any(along):
        for c in np.cos(np.linspace(0.0, np.pi, 7)[1:-1]):
            xs = np.where(along, c * x, np.nan)
            out += ax.plot(xs, np.where(along, z, np.nan), color="k", lw=0.5, alpha=0.5)
    return out


def save_meridian(sol, path: str, title: str | None = None) -> None:
    """`meridian(sol)` written to the PNG `path`."""
    import matplotlib.pyplot as plt

    ax = meridian(sol, title=title)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=120)
    plt.close(ax.figure)


def draw_shape(ax, mer, la, cx, cy, size, profile, stretch=1.0):
    """A meridian section of width ~size (x data units) centred at (cx, cy); `stretch`
    converts x data units to y data units so the shape keeps its aspect ratio."""
    x, z, s0 = mer[:, 0], mer[:, 1], mer[:, 2]
    span = max(float(np.max(x)) * 2, float(np.ptp(z)), 1e-9)
    k = size / span
    zc = 0.5 * (z.max() + z.min())
    active = s0 <= la * math.pi if profile != "gaussian" else s0 >= math.pi * (1 - la)
    for sign in (1, -1):
        for mask, color in ((active, ACTIVE), (~active, PASSIVE)):
            # extend each part by one point so that the colours meet
            m = mask | np.r_[mask[1:], False] | np.r_[False, mask[:-1]]
            ax.plot(
                cx + sign * k * np.where(m, x, np.nan),
                cy + stretch * k * np.where(m, z - zc, np.nan),
                color=color,
                lw=1.0,
            )


def modes(spectrum, modes: int = 3, amplitude: float = 0.15, ax=None):
    """The steady meridian of a `Spectrum` (black) and the shape displaced by each of its
    leading `modes` (amplitude x the mode, mode scaled to max(|h|, |w|) = 1), labelled
    with their growth rates; unstable modes dashed."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(4, 4.5))
    x, z = spectrum.x, spectrum.z
    # outward normal n = (sin psi, -cos psi) and tangent t = (cos psi, sin psi) from the
    # meridian's own slope
    dx, dz = np.gradient(x, spectrum.s), np.gradient(z, spectrum.s)
    for sign in (1, -1):
        ax.plot(sign * x, z, color="k", lw=1.5)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k in range(min(modes, len(spectrum.eigenvalues))):
        h, w = spectrum.h[k], spectrum.w[k]
        xm = x + amplitude * (h * dz + w * dx)
        zm = z + amplitude * (-h * dx + w * dz)
        lam = spectrum.eigenvalues[k]
        style = "--" if lam.real > 0 else "-"
        label = f"{lam.real:.4g}" + (f" {lam.imag:+.3g}i" if abs(lam.imag) > 0 else "")
        for sign in (1, -1):
            ax.plot(
                sign * xm,
                zm,
                style,
                color=colors[k % len(colors)],
                lw=1,
                label=label if sign == 1 else None,
            )
    ax.set_aspect("equal")
    ax.set_xlabel("$x$")
    ax.set_ylabel("$z$")
    ax.legend(title="growth rate", fontsize=7)
    return ax
