"""A trajectory as a strip of snapshots and as a movie."""

from __future__ import annotations

import numpy as np

from .shapes import director_sign, directors
from .style import ACTIVE, PASSIVE


def snapshots(tr, path: str | None = None, n_panels: int = 5, arrows: bool = True):
    """Meridian sections at `n_panels` saved times, side by side (active region red)."""
    import matplotlib.pyplot as plt

    if tr.batched:
        raise TypeError("index a batched Trajectory first")
    idx = np.unique(np.linspace(0, tr.t.shape[0] - 1, n_panels).round().astype(int))
    fig, axes = plt.subplots(1, len(idx), figsize=(2.4 * len(idx), 3.0), squeeze=False)
    la = float(tr.scene.la) * np.pi
    # one arrow scale for all panels, so that arrow lengths compare across times
    vmax = max(float(np.max(np.hypot(tr.velocity["vn"][k], tr.velocity["vs"][k]))) for k in idx)
    scale = 8.0 * max(vmax, 1e-300)
    for ax, k in zip(axes[0], idx, strict=True):
        x, z, s0 = tr.fields["x"][k], tr.fields["z"][k], tr.fields["s0"][k]
        z = z - z[0]
        act = s0 <= la
        for sign in (1.0, -1.0):
            ax.plot(sign * np.where(act, x, np.nan), np.where(act, z, np.nan), color=ACTIVE)
            ax.plot(sign * np.where(~act, x, np.nan), np.where(~act, z, np.nan), color=PASSIVE)
        if "q" in tr.fields:
            sgn = director_sign(tr.scene)
            directors(ax, x, z, sgn * tr.fields["q"][k], n=16)
        if arrows:
            vn, vs, psi = (tr.velocity["vn"][k], tr.velocity["vs"][k], tr.fields["psi"][k])
            ux = vn * np.sin(psi) + vs * np.cos(psi)
            uz = vs * np.sin(psi) - vn * np.cos(psi)
            step = max(1, len(x) // 16)
            ax.quiver(
                x[::step],
                z[::step],
                ux[::step],
                uz[::step],
                color="0.3",
                width=0.006,
                scale=scale,
                scale_units="width",
            )
        ax.set_aspect("equal")
        ax.set_title(f"t = {tr.t[k]:.3g}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig


def movie(tr, path: str, fps: int = 10, arrows: bool = True) -> None:
    """An animated GIF of the meridian section over the saved states (matplotlib's
    PillowWriter: no ffmpeg needed): active region red, passive blue, flow arrows on one
    scale for all frames, fixed axes (south pole at z = 0)."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    if tr.batched:
        raise TypeError("index a batched Trajectory first")
    if not str(path).lower().endswith(".gif"):
        raise ValueError(f"path must end in .gif (PillowWriter), got {path!r}")
    if isinstance(fps, bool) or not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    frames = np.flatnonzero(tr.saved)
    la = float(tr.scene.la) * np.pi
    z_all = tr.fields["z"][frames] - tr.fields["z"][frames, :1]
    xmax = float(np.max(tr.fields["x"][frames])) * 1.1
    zlo, zhi = float(np.min(z_all)), float(np.max(z_all))
    pad = 0.05 * (zhi - zlo + 2 * xmax)
    vmax = max(
        float(np.max(np.hypot(tr.velocity["vn"][frames], tr.velocity["vs"][frames]))), 1e-300
    )
    fig, ax = plt.subplots(figsize=(4.0, 4.0 * (zhi - zlo + 2 * pad) / (2 * xmax + 2 * pad)))
    ax.set_xlim(-xmax - pad, xmax + pad)
    ax.set_ylim(zlo - pad, zhi + pad)
    ax.set_aspect("equal")
    ax.axis("off")
    lines = [ax.plot([], [], color=c)[0] for c in (ACTIVE, ACTIVE, PASSIVE, PASSIVE)]
    title = ax.set_title("")
    quiv = []

    def draw(k):
        x, z, s0 = tr.fields["x"][k], tr.fields["z"][k] - tr.fields["z"][k][0], tr.fields["s0"][k]
        act = s0 <= la
        for i, (sign, sel) in enumerate(((1, act), (-1, act), (1, ~act), (-1, ~act))):
            lines[i].set_data(sign * np.where(sel, x, np.nan), np.where(sel, z, np.nan))
        while quiv:
            quiv.pop().remove()
        if "q" in tr.fields:
            q = director_sign(tr.scene) * tr.fields["q"][k]
            quiv.extend(directors(ax, x, z, q, n=16))
        if arrows:
            vn, vs, psi = tr.velocity["vn"][k], tr.velocity["vs"][k], tr.fields["psi"][k]
            ux = vn * np.sin(psi) + vs * np.cos(psi)
            uz = vs * np.sin(psi) - vn * np.cos(psi)
            st = max(1, len(x) // 16)
            quiv.append(
                ax.quiver(
                    x[::st],
                    z[::st],
                    ux[::st],
                    uz[::st],
                    color="0.3",
                    width=0.006,
                    scale=8.0 * vmax,
                    scale_units="width",
                )
            )
        title.set_text(f"t = {tr.t[k]:.3g}")
        return [*lines, title, *quiv]

    anim = FuncAnimation(fig, draw, frames=list(frames), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
