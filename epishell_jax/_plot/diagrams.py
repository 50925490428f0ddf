"""Shape diagrams (small shapes at their (la, control) positions, the event lines, the
ideal-neck curve, stable bands), fold lines, and branch plots."""

from __future__ import annotations

import numpy as np

from ..analytic import ideal_neck_curve
from .shapes import draw_shape
from .style import LABELS, LINE_STYLE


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
            draw_shape(ax, mer, la[b], la[b], c[i], size, br.scene.profile, stretch)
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
