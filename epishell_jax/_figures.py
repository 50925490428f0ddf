"""Figures of branches and shape diagrams in the paper's style (Figs. Bending, Nematic,
NematicBending): small shapes at their (la, control) positions, active red, passive
blue, the event lines, and branch plots in the (control, V) and (control, P) planes."""

from __future__ import annotations

import math

import numpy as np

from ._plot import ACTIVE, PASSIVE

LINE_STYLE = {
    "fold": ("k", "-", "fold"),
    "neck": ("m", "--", "neck constriction"),
    "self_contact": ("0.4", ":", "self-contact"),
}


def ideal_neck_curve(la: np.ndarray) -> np.ndarray:
    """App. "Analytical solution for the free volume case": delta zeta_c R0 / kappa of
    the ideal neck, the outward branch for la > 1/2 and the inward one below."""
    c = np.cos(np.pi * np.asarray(la, dtype=float))
    a, b = np.sqrt(2 / (1 + c)), np.sqrt(2 / (1 - c))
    return np.where(np.asarray(la) > 0.5, 4 * (a - b), 4 * (a + b))


def _draw_shape(ax, mer, la, cx, cy, size, profile, stretch=1.0):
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


def plot_diagram(diagram, ax=None, shapes_per_lane: int = 5, ideal_neck: bool | None = None):
    """The shape diagram: small shapes placed at (la, control), the fold / neck /
    self-contact lines, and (isotropic bending, free volume) the ideal-neck curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    la = np.asarray(diagram.la, dtype=float)
    ctrl = [np.asarray(b.control) for b in diagram.branches if b is not None]
    ymax = max([float(np.max(c)) for c in ctrl] or [1.0])
    ymin = min([float(np.min(c)) for c in ctrl] or [0.0])
    dla = float(np.min(np.diff(la))) if len(la) > 1 else 0.1
    yr = max(ymax - ymin, 1e-9)
    size_x = 0.8 * dla
    xr = float(la.max() - la.min()) + 2 * dla
    w, h = ax.figure.get_size_inches() * ax.get_position().size
    stretch = (1.2 * yr / h) / (xr / w)
    for b, br in enumerate(diagram.branches):
        if br is None:
            ax.plot([la[b]], [0.0], "kx")
            continue
        c = np.asarray(br.control)
        picks = np.unique(np.linspace(0, len(br) - 1, shapes_per_lane).round().astype(int))
        for i in picks:
            mer = np.asarray(br.meridian[i])
            # shapes are drawn in data units of x; the y scale is matched by the aspect
            _draw_shape(ax, mer, la[b], la[b], c[i], size_x, br.scene.profile, stretch)
    for kind, (color, ls, label) in LINE_STYLE.items():
        v = diagram.line(kind)
        m = np.isfinite(v)
        if np.any(m):
            ax.plot(la[m], v[m], color=color, ls=ls, lw=1.5, label=label)
    scene = next((b.scene for b in diagram.branches if b is not None), None)
    if ideal_neck is None:
        ideal_neck = scene is not None and diagram.param == "zeta_c" and scene.volume == "free"
    if ideal_neck:
        ll = np.linspace(0.02, 0.98, 400)
        ll = ll[np.abs(ll - 0.5) > 0.02]
        curve = ideal_neck_curve(ll)
        keep = (curve > 0) & (curve < ymax * 1.3)
        ax.plot(ll[keep], curve[keep], color="g", lw=1.5, label="ideal neck (analytic)")
    ax.set_xlabel("la / L0")
    ax.set_ylabel(f"delta {diagram.param}")
    ax.set_xlim(la.min() - dla, la.max() + dla)
    ax.set_ylim(ymin - 0.1 * yr, ymax + 0.1 * yr)
    ax.legend(loc="best", fontsize=7)
    return ax


def plot_branches(branches, y: str = "volume", ax=None, labels=None):
    """Branches in the (control, y) plane (e.g. y = "volume" for Fig. Bending c, "P" for
    Fig. Bending g), with the folds and terminal events marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    for k, br in enumerate(branches):
        if br is None:
            continue
        label = labels[k] if labels is not None else f"la={float(br.scene.la):g}"
        c, v = np.asarray(br.control), np.asarray(getattr(br, y))
        (line,) = ax.plot(c, v, lw=1.5, label=label)
        for ev in br.events:
            i = min(ev.row + 1, len(br) - 1)
            marker = "o" if ev.kind == "fold" else "x"
            ax.plot([ev.value], [v[i]], marker, color=line.get_color())
    ax.set_xlabel(f"delta {branches[0].param if branches else ''}")
    ax.set_ylabel(y)
    ax.legend(fontsize=7)
    return ax


def save(ax, path: str) -> None:
    import matplotlib.pyplot as plt

    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=130)
    plt.close(ax.figure)
