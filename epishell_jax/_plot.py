"""Figures in the paper's style: meridian section, active region red, passive blue,
director lines where the nematic field is nonzero."""

from __future__ import annotations

import numpy as np

ACTIVE = "#d62728"
PASSIVE = "#1f77b4"


def active_mask(sol, prof) -> np.ndarray:
    scene = sol.scene
    la = float(scene.la) * np.pi
    if scene.profile == "gaussian":
        return np.zeros_like(prof["s0"], dtype=bool) | (prof["s0"] > np.pi * (1 - float(scene.la)))
    return prof["s0"] <= la


def plot_meridian(sol, ax=None, n: int = 400, title: str | None = None):
    """Draw the axisymmetric section (x, z) and its mirror image (-x, z)."""
    import matplotlib

    matplotlib.use("Agg")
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
        q = prof["q"]
        for i in np.linspace(0, n - 1, 24).astype(int)[1:-1]:
            if abs(q[i]) < 0.2:
                continue
            if q[i] > 0:  # circumferential director: a chord across the section
                ax.plot([-x[i], x[i]], [z[i], z[i]], color="k", lw=0.5, alpha=0.5)
            else:  # meridional director: a tick along the meridian
                t = np.array([np.cos(prof["psi"][i]), np.sin(prof["psi"][i])]) * 0.06
                for sign in (1, -1):
                    ax.plot(
                        [sign * x[i] - sign * t[0], sign * x[i] + sign * t[0]],
                        [z[i] - t[1], z[i] + t[1]],
                        color="k",
                        lw=1.0,
                    )
    ax.set_aspect("equal")
    ax.set_xlabel("x / R0")
    ax.set_ylabel("z / R0")
    if title:
        ax.set_title(title)
    return ax


def save_meridian(sol, path: str, title: str | None = None) -> None:
    import matplotlib.pyplot as plt

    ax = plot_meridian(sol, title=title)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=120)
    plt.close(ax.figure)
