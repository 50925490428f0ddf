"""Fig. Bending: active bending moments in a spherical cap, free (a-d) and conserved (e-i)
volume. Parameters from the caption: K = 1e3, eta_cb = 1e-2, eta_V = 1e-4 (the Scene's
defaults); step profiles for the steady shapes, the sigmoid profile (sigma_s = 0.005 L0)
for the dynamics, as in App. "Numerical methods".
"""

from __future__ import annotations

import numpy as np

from .._plot.style import PASSIVE
from .common import (
    checkpoint_path,
    diagram_cluster,
    diagram_data,
    diagram_from,
    save_png,
    with_provenance,
)
from .registry import Panel

#: the paper does not give the diagrams' la grid or the top of the activity axis; these
#: resolve the lines of Fig. Bending a, e (at least 20 la, as the issue asks) and reach
#: the events the figure shows: with free volume the ideal neck lies below ~30 for la in
#: [0.1, 0.9]; with conserved volume the events come later (measured: la = 0.04 a neck
#: at delta zeta_c = 68.2, la = 0.3 a fold at 97.1, then self-contact at 67.3)
DIAGRAM_LA = np.round(np.linspace(0.04, 0.96, 24), 4)
DIAGRAM_TO = {"free": 40.0, "fixed": 120.0}
#: quick versions: three lanes, short branches
QUICK_LA = (0.2, 0.5, 0.8)
QUICK_TO = 8.0
QUICK_STEPS = 20
#: a lane that folds again and again (near la = 1/2 a chain of bubbles forms) ends at its
#: third fold: the figure shows the first fold and the turn after it
MAX_FOLDS = 3


def _diagram(volume: str, la, to: float, max_steps, work: str, quick: bool):
    from .._continuation.diagram import phase_diagram
    from .._model.scene import Scene

    scene = Scene(volume=volume)
    kw = {"max_folds": MAX_FOLDS}
    if max_steps is not None:
        kw["max_steps"] = max_steps
    d = phase_diagram(
        scene,
        "zeta_c",
        la=la,
        to=to,
        checkpoint=checkpoint_path(work, "diagram", {"la": list(map(float, la)), "to": to, **kw}),
        resume=True,
        progress=not quick,
        **diagram_cluster(),
        **kw,
    )
    settings = {"param": "zeta_c", "la": list(map(float, la)), "to": to, **kw}
    settings["range_note"] = "la grid and activity range chosen (not given in the paper)"
    return diagram_data(d, [scene], settings)


def _shape_diagram(volume):
    def compute(quick: bool, work: str):
        if quick:
            return _diagram(volume, QUICK_LA, QUICK_TO, QUICK_STEPS, work, quick)
        # the default budget (400 steps): the conserved-volume la = 0.3 lane, the longest,
        # needs ~270 to its self-contact
        return _diagram(volume, DIAGRAM_LA, DIAGRAM_TO[volume], None, work, quick)

    return compute


def _draw_diagram(ds, groups, path):
    from .. import plot

    ax = plot.diagram(diagram_from(ds, groups))
    save_png(ax.figure, path)


def _draw_details(ds, groups, path):
    """Fig. Bending b, f: the diagram's lines without the shapes, each lane's end marked
    by how it ended (the behaviours of the branches), and the ideal-neck curve (free
    volume)."""
    import matplotlib.pyplot as plt

    from .. import plot

    d = diagram_from(ds, groups)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    marker = {"neck": "v", "self_contact": "x", "reached": "^", "max_steps": "s"}
    for la, br, stop in zip(d.la, d.branches, d.stop_reasons, strict=True):
        if len(br):
            c = np.asarray(br.control)
            ax.plot([la, la], [0, c.max()], color="0.8", lw=0.8)
            ax.plot([la], [c[-1]], marker.get(stop, "o"), color="k", ms=5)
    for s, m in marker.items():
        ax.plot([], [], m, color="k", ms=5, label=f"lane ends: {s}")
    plot.diagram_lines(d, ax)
    ax.legend(fontsize=7)
    save_png(fig, path)


def _draw_area(ds, groups, path):
    """Fig. supplementaryfigarea: the largest relative area change along each lane of the
    conserved-volume diagram (the text: up to ~20 %)."""
    import matplotlib.pyplot as plt

    d = diagram_from(ds, groups)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(d.la, _max_area_change(d), "o-", color=PASSIVE)
    ax.set_xlabel(r"$l_a/L_0$")
    ax.set_ylabel(r"max $|A/A_0 - 1|$ along the branch")
    save_png(fig, path)


def _max_area_change(d) -> np.ndarray:
    """Per lane, max |A / A_0 - 1| over its rows (A_0: the first row's, the sphere)."""
    out = []
    for b in d.branches:
        a = np.asarray(b.area)
        out.append(np.max(np.abs(a / a[0] - 1)) if len(b) else np.nan)
    return np.asarray(out)


#: Fig. Bending c: four la from the four regions of (b) (the caption gives no values:
#: chosen in the neck, self-contact, looping and neck regions); g: three from (e)
BRANCHES_C = (0.1, 0.3, 0.5, 0.8)
BRANCHES_G = (0.04, 0.3, 0.6)


def _branches(volume: str, la_full):
    def compute(quick: bool, work: str):
        la = la_full[:1] + la_full[-1:] if quick else la_full
        if quick:
            return _diagram(volume, la, QUICK_TO, QUICK_STEPS, work, quick)
        return _diagram(volume, la, DIAGRAM_TO[volume], None, work, quick)

    return compute


def _draw_branches(y: str):
    def draw(ds, groups, path):
        from .. import plot

        d = diagram_from(ds, groups)
        ax = plot.branches(d.branches, y=y)
        save_png(ax.figure, path)

    return draw


#: Fig. Bending i: the la = 0.04 conserved-volume branch of (g) to its neck (measured:
#: the neck closes to neck_stop = 1e-3 at delta zeta_c = 68.2)
NECK_LA = 0.04


def _neck(quick: bool, work: str):
    import xarray as xr

    from .._continuation.continue_branch import continue_branch
    from .._model.scene import Scene

    scene = Scene(la=NECK_LA, volume="fixed")
    to = 60.0 if quick else DIAGRAM_TO["fixed"]  # the neck appears at ~53
    br = continue_branch(scene, "zeta_c", to, max_steps=400, throw=False)
    rows = []
    for i in range(len(br)):
        r = float(br.neck_radius[i])
        if not np.isfinite(r):
            continue
        p = br.state(i).sample(20001)
        x = p["x"]
        # the neck: the interior local minimum of x nearest the branch's neck radius
        mins = 1 + np.flatnonzero((x[1:-1] < x[:-2]) & (x[1:-1] <= x[2:]))
        if not mins.size:
            continue
        j = int(mins[np.argmin(np.abs(x[mins] - r))])
        rows.append((float(br.control[i]), r, p["Css"][j], p["Cpp"][j], p["C"][j]))
    a = np.asarray(rows, dtype=float).reshape(-1, 5)
    ds = xr.Dataset(
        {
            "neck_radius": ("row", a[:, 1]),
            "Css": ("row", a[:, 2]),
            "Cpp": ("row", a[:, 3]),
            "C": ("row", a[:, 4]),
        },
        coords={"zeta_c": ("row", a[:, 0])},
    )
    ds.attrs["stop_reason"] = br.stop_reason
    checks = {}
    if len(a):
        checks = {
            "last neck radius": float(a[-1, 1]),
            "C_s^s, C_phi^phi, C_k^k at the last neck": [float(v) for v in a[-1, 2:]],
            "stop": br.stop_reason,
        }
    settings = {"la": NECK_LA, "to": to, "max_steps": 400}
    return with_provenance(ds, [scene], settings, checks), {}


def _draw_neck(ds, groups, path):
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.5))
    z = ds["zeta_c"]
    a1.plot(z, ds["neck_radius"], "o-", ms=3, color=PASSIVE)
    a1.set_yscale("log")
    a1.set_xlabel(r"$\delta\zeta_c$")
    a1.set_ylabel(r"neck radius")
    for key, label in (("Css", r"$C_s^s$"), ("Cpp", r"$C_\phi^\phi$"), ("C", r"$C_k^k$")):
        a2.plot(z, ds[key], label=label)
    a2.set_yscale("symlog", linthresh=10.0)
    a2.set_xlabel(r"$\delta\zeta_c$")
    a2.set_ylabel("curvatures at the neck")
    a2.legend(fontsize=8)
    save_png(fig, path)


PANELS = (
    Panel(
        "bending-b",
        "Bending",
        "details of the free-volume diagram: its lines and how each lane ends",
        "bending-diagram-free",
        _shape_diagram("free"),
        _draw_details,
    ),
    Panel(
        "bending-f",
        "Bending",
        "details of the conserved-volume diagram: its lines and how each lane ends",
        "bending-diagram-fixed",
        _shape_diagram("fixed"),
        _draw_details,
    ),
    Panel(
        "supplementaryfigarea",
        "supplementaryfigarea",
        "largest relative area change along the conserved-volume bending branches",
        "bending-diagram-fixed",
        _shape_diagram("fixed"),
        _draw_area,
    ),
    Panel(
        "bending-a",
        "Bending",
        "shape diagram, isotropic bending, free volume",
        "bending-diagram-free",
        _shape_diagram("free"),
        _draw_diagram,
    ),
    Panel(
        "bending-e",
        "Bending",
        "shape diagram, isotropic bending, conserved volume",
        "bending-diagram-fixed",
        _shape_diagram("fixed"),
        _draw_diagram,
    ),
    Panel(
        "bending-c",
        "Bending",
        "branches in the (delta zeta_c, V) plane, free volume",
        "bending-branches-c",
        _branches("free", BRANCHES_C),
        _draw_branches("volume"),
    ),
    Panel(
        "bending-g",
        "Bending",
        "branches in the (delta zeta_c, P) plane, conserved volume",
        "bending-branches-g",
        _branches("fixed", BRANCHES_G),
        _draw_branches("P"),
    ),
    Panel(
        "bending-i",
        "Bending",
        "neck radius and curvatures at the neck, la = 0.04, conserved volume",
        "bending-neck",
        _neck,
        _draw_neck,
    ),
)
