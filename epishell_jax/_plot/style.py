"""The paper's figure style: the colours of the active and passive regions, mathtext
labels, event-line styles, and saving a figure."""

from __future__ import annotations

import numpy as np

ACTIVE = "#d62728"
PASSIVE = "#1f77b4"

#: mathtext axis labels in the paper's notation (the activities as differences)
LABELS = {
    "zeta": r"$\delta\zeta$",
    "zeta_c": r"$\delta\zeta_c$",
    "zeta_n": r"$\delta\zeta_{\rm n}$",
    "zeta_cn": r"$\delta\zeta_{c{\rm n}}$",
    "la": r"$l_a/L_0$",
    "volume": r"$V$",
    "P": r"$P$",
    "area": r"$A$",
    "neck_radius": r"$r_{\rm neck}$",
}

LINE_STYLE = {
    "fold": ("k", "-", "fold"),
    "neck": ("m", "--", "neck constriction"),
    "self_contact": ("0.4", ":", "self-contact"),
}


def active_mask(sol, prof) -> np.ndarray:
    scene = sol.scene
    la = float(scene.la) * np.pi
    if scene.profile == "gaussian":
        return np.zeros_like(prof["s0"], dtype=bool) | (prof["s0"] > np.pi * (1 - float(scene.la)))
    return prof["s0"] <= la


def save(ax, path: str) -> None:
    """The figure of `ax` written to `path` (PNG), and closed."""
    import matplotlib.pyplot as plt

    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=130)
    plt.close(ax.figure)
