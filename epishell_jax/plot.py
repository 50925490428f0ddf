"""Figures in the paper's style: meridian sections (active region red, passive blue,
director lines where the nematic field is nonzero), branch plots in the (control, V) and
(control, P) planes, shape diagrams with small shapes at their (la, control) positions and
the event lines, snapshot strips and movies of a trajectory.

    import epishell_jax as es
    from epishell_jax import plot
    ax = plot.meridian(es.solve_steady(es.Scene()))
    plot.save(ax, "shape.png")

matplotlib is imported inside the functions, so that `import epishell_jax` and the CLI
do not pay for it.
"""

from __future__ import annotations

import math

import numpy as np

from .analytic import ideal_neck_curve

__all__ = [
    "meridian",
    "save_meridian",
    "branches",
    "diagram",
    "diagram_lines",
    "fold_lines",
    "snapshots",
    "movie",
    "modes",
    "save",
]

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


def active_mask(sol, prof) -> np.ndarray:
    scene = sol.scene
    la = float(scene.la) * np.pi
    if scene.profile == "gaussian":
        return np.zeros_like(prof["s0"], dtype=bool) | (prof["s0"] > np.pi * (1 - float(scene.la)))
    return prof["s0"] <= la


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
        _directors(ax, x, z, _director_sign(sol.scene) * prof["q"])
    ax.set_aspect("equal")
    ax.set_xlabel("x / R0")
    ax.set_ylabel("z / R0")
    if title:
        ax.set_title(title)
    return ax


def _director_sign(scene) -> float:
    """-1 where the figure draws the director of -Q (the paper's convention for a
    negative nematic bending moment in the active region), else 1."""
    return -1.0 if float(scene.zeta_cn) + float(scene.zeta_cn0) < 0 else 1.0


def _directors(ax, x, z, q, n: int = 24) -> list:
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
    import matplotlib.pyplot as plt

    ax = meridian(sol, title=title)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=120)
    plt.close(ax.figure)


LINE_STYLE = {
    "fold": ("k", "-", "fold"),
    "neck": ("m", "--", "neck constriction"),
    "self_contact": ("0.4", ":", "self-contact"),
}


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


def diagram(
    diagram,
    ax=None,
    shapes_per_lane: int = 5,
    ideal_neck: bool | None = None,
    ylim: tuple[float, float] | None = None,
    xlim: tuple[float, float] | None = None,
    start_shape: bool = True,
    fold_lines=None,
    lane_width: float | None = None,
):
    """The shape diagram: small shapes placed at (la, control), the fold / neck /
    self-contact lines, (isotropic bending, free volume) the ideal-neck curve, and for a
    diagram with stability (`phase_diagram(..., stability=True)`) a light green band
    where the branch is stable.

    `ylim`, `xlim`: the axis ranges (default: the diagram's), which also set the shapes'
    aspect, so that several diagrams drawn on one axis (both signs of an activity) share
    it. `start_shape=False` leaves out each lane's first shape (the sphere, when another
    diagram on the axis draws it already). `fold_lines`: `FoldLine`s along la
    (`es.fold_line`) drawn over the lanes' fold points. `lane_width`: the spacing in la
    that sizes the shapes (default: the diagram's smallest; a diagram of one lane drawn
    beside others takes theirs)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    la = np.asarray(diagram.la, dtype=float)
    ctrl = [np.asarray(b.control) for b in diagram.branches if b is not None]
    ymax = max([float(np.max(c)) for c in ctrl] or [1.0])
    ymin = min([float(np.min(c)) for c in ctrl] or [0.0])
    if lane_width is not None:
        dla = float(lane_width)
    else:
        dla = float(np.min(np.diff(la))) if len(la) > 1 else 0.1
    if ylim is None:
        yr = max(ymax - ymin, 1e-9)
        ylim = (ymin - 0.1 * yr, ymax + 0.1 * yr)
    if xlim is None:
        xlim = (la.min() - dla, la.max() + dla)
    yr = (ylim[1] - ylim[0]) / 1.2
    size_x = 0.8 * dla
    xr = xlim[1] - xlim[0]
    w, h = ax.figure.get_size_inches() * ax.get_position().size
    stretch = (1.2 * yr / h) / (xr / w)
    for b, br in enumerate(diagram.branches):
        if br is None or len(br) == 0:
            ax.plot([la[b]], [0.0], "kx")
            continue
        c = np.asarray(br.control)
        # rows spread evenly in the control (a branch that folds back has several rows
        # at one control value: the first is drawn)
        targets = np.linspace(float(np.min(c)), float(np.max(c)), shapes_per_lane)
        picks = np.unique([int(np.argmin(np.abs(c - t))) for t in targets])
        if not start_shape:
            picks = picks[picks > 0]
        # each shape fits its cell: the lane's width, and the gap to its neighbours in
        # the control (in x units through `stretch`), so that shapes near a neck do not
        # overlap
        gaps = np.diff(np.sort(c[picks]))
        gap = float(np.min(np.abs(gaps))) if gaps.size else yr
        size = min(size_x, 0.9 * gap / stretch) if gap > 0 else size_x
        for i in picks:
            mer = np.asarray(br.meridian[i])
            # shapes are drawn in data units of x; the y scale is matched by the aspect
            _draw_shape(ax, mer, la[b], la[b], c[i], size, br.scene.profile, stretch)
    _stable_bands(ax, diagram, la, dla)
    diagram_lines(diagram, ax, ideal_neck, ymax)
    if fold_lines:
        _fold_lines([f for f in fold_lines if f.along_param == "la"], ax)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=7)
    return ax


def _stable_bands(ax, diagram, la, dla) -> None:
    """Where the lanes carry their rows' stability (`stability=True`): a light band along
    each run of consecutive stable rows (no unstable mode), over the control values the
    run covers, one lane wide."""
    labelled = False
    for b, br in enumerate(diagram.branches):
        if br is None or len(br) == 0 or br.n_unstable is None:
            continue
        stable = np.asarray(br.n_unstable) == 0
        c = np.asarray(br.control)
        start = None
        for i in range(len(c) + 1):
            if i < len(c) and stable[i]:
                start = i if start is None else start
                continue
            if start is not None:
                lo, hi = float(np.min(c[start:i])), float(np.max(c[start:i]))
                ax.fill_betweenx(
                    [lo, hi],
                    la[b] - 0.45 * dla,
                    la[b] + 0.45 * dla,
                    color="tab:green",
                    alpha=0.15,
                    lw=0,
                    label=None if labelled else "stable",
                )
                labelled = True
                start = None


def diagram_lines(diagram, ax=None, ideal_neck: bool | None = None, ymax: float | None = None):
    """The lines of a shape diagram: fold, neck and self-contact (broken where a lane has
    no such event), and (isotropic bending, free volume, or `ideal_neck=True`) the
    analytic ideal-neck curve up to 1.3 `ymax` (default: the diagram's largest control),
    with the paper's axis labels."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5))
    la = np.asarray(diagram.la, dtype=float)
    if ymax is None:
        ymax = max([float(np.max(b.control)) for b in diagram.branches if len(b)] or [1.0])
    for kind, (color, ls, label) in LINE_STYLE.items():
        v = diagram.line(kind)
        if np.any(np.isfinite(v)):
            # NaN where a lane has no such event: the line breaks there instead of
            # joining the lanes on either side
            ax.plot(la, v, color=color, ls=ls, lw=1.5, marker=".", ms=4, label=label)
    scene = next((b.scene for b in diagram.branches if b is not None), None)
    if ideal_neck is None:
        ideal_neck = scene is not None and diagram.param == "zeta_c" and scene.volume == "free"
    if ideal_neck:
        # two formulas, one on each side of la = 1/2 (the bud is the active or the
        # passive region): drawn apart, not joined through the jump
        for k, side in enumerate((np.linspace(0.02, 0.48, 200), np.linspace(0.52, 0.98, 200))):
            curve = ideal_neck_curve(side)
            keep = (curve > 0) & (curve < ymax * 1.3)
            ax.plot(
                np.where(keep, side, np.nan),
                np.where(keep, curve, np.nan),
                color="g",
                lw=1.5,
                label="ideal neck (analytic)" if k == 0 else None,
            )
    ax.set_xlabel(LABELS["la"])
    ax.set_ylabel(LABELS.get(diagram.param, diagram.param))
    return ax


def fold_lines(lines, ax=None):
    """Fold lines (`es.fold_line`) in the (second parameter, control) plane: each a thin
    black line through its points, the first point (the branch's fold) a circle, a turn
    (two folds meeting) a star."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    _fold_lines(lines, ax)
    if lines:
        ax.set_xlabel(LABELS.get(lines[0].along_param, lines[0].along_param))
        ax.set_ylabel(LABELS.get(lines[0].param, lines[0].param))
    return ax


def _fold_lines(lines, ax) -> None:
    for k, fl in enumerate(lines):
        label = "fold line (continued)" if k == 0 else None
        ax.plot(fl.along, fl.control, "k-", lw=0.9, label=label)
        ax.plot(fl.along[:1], fl.control[:1], "ko", ms=4, mfc="none")
        for ev in fl.events:
            ax.plot([ev.value], [fl.control[-1]], "k*", ms=8)


def branches(branches, y: str = "volume", ax=None, labels=None):
    """Branches in the (control, y) plane (e.g. y = "volume" for Fig. Bending c, "P" for
    Fig. Bending g), with the folds and terminal events marked. A branch computed with
    `stability=True` is drawn solid where its rows are stable and dashed where they have
    an unstable mode."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    for k, br in enumerate(branches):
        if br is None or len(br) == 0:
            continue
        label = labels[k] if labels is not None else f"$l_a/L_0$ = {float(br.scene.la):g}"
        c, v = np.asarray(br.control), np.asarray(getattr(br, y))
        if br.n_unstable is None:
            (line,) = ax.plot(c, v, lw=1.5, label=label)
        else:
            # rows of unknown stability (-1, at a fold) join the stable part
            unstable = np.asarray(br.n_unstable) > 0
            (line,) = ax.plot(c, np.where(unstable, np.nan, v), lw=1.5, label=label)
            # the dashed part overlaps one row into the solid one, so the curve is joined
            edge = unstable | np.roll(unstable, 1) | np.roll(unstable, -1)
            ax.plot(c, np.where(edge, v, np.nan), "--", lw=1.5, color=line.get_color())
        for ev in br.events:
            i = min(ev.row + 1, len(br) - 1)
            marker = "o" if ev.kind == "fold" else "x"
            ax.plot([ev.value], [v[i]], marker, color=line.get_color())
    param = branches[0].param if branches else ""
    ax.set_xlabel(LABELS.get(param, param))
    ax.set_ylabel(LABELS.get(y, y))
    ax.legend(fontsize=7)
    return ax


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


def save(ax, path: str) -> None:
    import matplotlib.pyplot as plt

    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=130)
    plt.close(ax.figure)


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
            sgn = _director_sign(tr.scene)
            _directors(ax, x, z, sgn * tr.fields["q"][k], n=16)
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
            q = _director_sign(tr.scene) * tr.fields["q"][k]
            quiv.extend(_directors(ax, x, z, q, n=16))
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
