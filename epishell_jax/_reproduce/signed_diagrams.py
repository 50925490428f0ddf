"""The shape diagrams with both signs of the activity: Fig. Nematic a (nematic tension,
free volume), f (conserved volume), Fig. NematicBending a (nematic bending, free volume),
d (conserved volume). Each is four `phase_diagram`s: la < 1 and la = 1 (a homogeneous
shell is another kind of scene for step profiles), each towards a positive and a
negative end value, all drawn on one axis. The "details" panels (Fig. Nematic b, g,
NematicBending b, e) draw a few of the same lanes in the (control, V) or (control, P)
plane, and Fig. Nematic d the total curvature at the south pole along the extensile
lanes of the free-volume diagram. Parameters: K = 1e3, eta_cb = 1e-2, eta_V = 1e-4,
lc = 0.1 (the Scene's defaults), step profiles.
"""

from __future__ import annotations

import numpy as np

from .bending import DIAGRAM_LA, MAX_FOLDS
from .common import (
    checkpoint_path,
    diagram_cluster,
    diagram_from,
    diagrams_at_once,
    save_png,
    with_provenance,
)
from .registry import Panel

#: the paper gives neither the la grid nor the ends of the activity axes: these reach the
#: events its text describes. Free volume: the fold of the contractile la = 1 tension at
#: zeta_n ~ 1.4 (la 0.3: 7.36), the flattening disc, the tubes of a negative nematic
#: bending moment, the self-contact of a positive one. Conserved volume (measured on
#: single branches, la 0.2 / 0.3 / 0.5): the nematic tension folds at 42.9 / - / 35.7,
#: the nematic bending moment folds at 39.0 and 37.4 (zeta_cn > 0) and at -121.9 and
#: -130.8, then self-contact at -78.5 and -80.2 (zeta_cn < 0)
ENDS = {
    ("zeta_n", "free"): (10.0, -20.0),
    ("zeta_n", "fixed"): (80.0, -20.0),
    ("zeta_cn", "free"): (40.0, -40.0),
    ("zeta_cn", "fixed"): (60.0, -160.0),
}
QUICK_LA = (0.3, 0.7)
QUICK_ENDS = {"zeta_n": (1.0, -2.0), "zeta_cn": (4.0, -4.0)}
QUICK_STEPS = 12
PARTS = ("pos", "neg", "pos1", "neg1")
#: the la < 1 lanes the details panels draw (the diagram's lanes nearest to these): a
#: small and a large active region; with la = 1 (both signs)
DETAIL_LA = (0.3, 0.7)


def _signed(param: str, volume: str, pole_curvature: bool = False):
    def compute(quick: bool, work: str):
        import xarray as xr

        from .._continuation.diagram import phase_diagram
        from .._model.scene import Scene

        la = np.asarray(QUICK_LA if quick else DIAGRAM_LA, dtype=float)
        up, down = QUICK_ENDS[param] if quick else ENDS[param, volume]
        kw = {"max_folds": MAX_FOLDS}
        if quick:
            kw["max_steps"] = QUICK_STEPS
        scene = Scene(volume=volume)
        parts = {
            "pos": (la, up),
            "neg": (la, down),
            "pos1": (np.array([1.0]), up),
            "neg1": (np.array([1.0]), down),
        }

        def part(name):
            lanes, to = parts[name]
            return phase_diagram(
                scene,
                param,
                la=lanes,
                to=to,
                checkpoint=checkpoint_path(
                    work, name, {"la": list(map(float, lanes)), "to": to, **kw}
                ),
                resume=True,
                progress=not quick,
                **diagram_cluster(),
                **kw,
            )

        # on a cluster the la = 1 parts (the tubes: hundreds of rows on up to 1024
        # segments) start first
        order = ("pos1", "neg1", "pos", "neg") if diagram_cluster() else PARTS
        done = diagrams_at_once(part, order)
        groups = {}
        for name in PARTS:
            d = done[name]
            groups[name] = d.to_xarray()
            groups.update({f"{name}/lane{i}": b.to_xarray() for i, b in enumerate(d.branches)})
        settings = {"param": param, "la": [*map(float, la), 1.0], "to": [up, down], **kw}
        settings["range_note"] = "la grid and activity range chosen (not given in the paper)"
        checks = None
        if pole_curvature:
            groups["neg_pole"], checks = _south_pole_curvature(groups, param)
        ds = with_provenance(xr.Dataset(), [scene], settings, checks)
        return ds, groups

    return compute


def _south_pole_curvature(groups: dict, param: str):
    """C_k^k at the south pole (s = 0, the centre of the active region) on every row of
    the la < 1 lanes towards the negative end (each row's state rebuilt by one warm
    solve): a Dataset of (lane, row), NaN-padded, and the checks (the last row's value
    of each lane against the sphere's 2)."""
    import xarray as xr

    lanes = dict(_parts(groups))["neg"]
    ctrl, curv = [], []
    for b in lanes.branches:
        ctrl.append(np.asarray(b.control, dtype=float))
        curv.append(np.array([b.state(i).sample(3)["C"][0] for i in range(len(b))]))
    n = max([len(c) for c in ctrl] + [1])
    pad = lambda rows: np.stack([np.pad(r, (0, n - len(r)), constant_values=np.nan) for r in rows])
    ds = xr.Dataset(
        {param: (("lane", "row"), pad(ctrl)), "C_south_pole": (("lane", "row"), pad(curv))},
        coords={"la": ("lane", np.asarray(lanes.la, dtype=float))},
    )
    checks = {
        f"la={float(la):g}": {param: float(c[-1]), "C_k^k(s=0)": float(k[-1])}
        for la, c, k in zip(lanes.la, ctrl, curv, strict=True)
        if len(c)
    }
    return ds, {"C_k^k at the south pole, last row of each extensile lane": checks}


def _parts(groups: dict):
    for name in PARTS:
        lanes = {k.split("/", 1)[1]: v for k, v in groups.items() if k.startswith(name + "/")}
        yield name, diagram_from(groups[name], lanes)


def _draw_signed(ds, groups, path):
    import matplotlib.pyplot as plt

    from .. import plot

    fig, ax = plt.subplots(figsize=(7, 7))
    parts = list(_parts(groups))
    ctrl = [np.asarray(b.control) for _, d in parts for b in d.branches if len(b)]
    lo, hi = min([0.0, *map(np.min, ctrl)]), max([0.0, *map(np.max, ctrl)])
    pad = 0.08 * (hi - lo)
    ylim, xlim = (lo - pad, hi + pad), (0.0, 1.06)
    # one shape size for all parts: the la = 1 parts are diagrams of one lane
    la = np.unique(np.concatenate([np.asarray(d.la, dtype=float) for _, d in parts]))
    width = float(np.min(np.diff(la))) if la.size > 1 else None
    for name, d in parts:
        # the sphere once: the negative parts leave out their first shape
        plot.diagram(
            d,
            ax=ax,
            shapes_per_lane=4,
            ylim=ylim,
            xlim=xlim,
            start_shape=name.startswith("pos"),
            lane_width=width,
        )
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        keep = dict(zip(labels, handles, strict=True))  # one legend entry a line kind
        ax.legend(keep.values(), keep.keys(), fontsize=7)
    save_png(fig, path)


def _draw_details(y: str):
    """A few lanes of the diagram in the (control, y) plane: the lanes nearest
    `DETAIL_LA` and la = 1, towards both ends (folds as circles, terminal events as
    crosses)."""

    def draw(ds, groups, path):
        from .. import plot

        parts = dict(_parts(groups))
        la = np.asarray(parts["pos"].la, dtype=float)
        pick = sorted({int(np.argmin(np.abs(la - v))) for v in DETAIL_LA})
        ax = None
        for sign in ("pos", "neg"):  # one colour an la, for both signs
            lanes = [(parts[sign], k) for k in pick] + [(parts[sign + "1"], 0)]
            labels = [f"$l_a/L_0$ = {float(d.la[k]):g}" for d, k in lanes]
            if ax is not None:
                ax.set_prop_cycle(None)
                labels = ["_nolegend_"] * len(lanes)
            ax = plot.branches([d.branches[k] for d, k in lanes], y=y, ax=ax, labels=labels)
        ax.axvline(0.0, color="0.8", lw=0.8, zorder=0)
        save_png(ax.figure, path)

    return draw


def _draw_pole_curvature(ds, groups, path):
    """Fig. Nematic d: C_k^k at the south pole along the extensile lanes (-> 0 as the
    active region flattens); every third lane, coloured by la."""
    import matplotlib.pyplot as plt

    from .._plot.style import LABELS

    g = groups["neg_pole"]
    fig, ax = plt.subplots(figsize=(5, 3.8))
    lanes = range(0, g.sizes["lane"], 3 if g.sizes["lane"] > 8 else 1)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(lanes)))
    param = next(k for k in g.data_vars if k != "C_south_pole")
    for color, k in zip(colors, lanes, strict=True):
        la = float(g["la"][k])
        ax.plot(g[param][k], g["C_south_pole"][k], color=color, label=f"$l_a/L_0$ = {la:g}")
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel(LABELS.get(param, param))
    ax.set_ylabel(r"$C_k^k$ at the south pole")
    ax.legend(fontsize=7)
    save_png(fig, path)


PANELS = (
    Panel(
        "nematic-a",
        "Nematic",
        "shape diagram, nematic tension, free volume (both signs)",
        "nematic-diagram-free",
        _signed("zeta_n", "free", pole_curvature=True),
        _draw_signed,
    ),
    Panel(
        "nematic-b",
        "Nematic",
        "branches of the free-volume nematic tension diagram in the (delta zeta_n, V) plane",
        "nematic-diagram-free",
        _signed("zeta_n", "free", pole_curvature=True),
        _draw_details("volume"),
    ),
    Panel(
        "nematic-d",
        "Nematic",
        "total curvature at the south pole for extensile nematic tension, free volume",
        "nematic-diagram-free",
        _signed("zeta_n", "free", pole_curvature=True),
        _draw_pole_curvature,
    ),
    Panel(
        "nematic-f",
        "Nematic",
        "shape diagram, nematic tension, conserved volume (both signs)",
        "nematic-diagram-fixed",
        _signed("zeta_n", "fixed"),
        _draw_signed,
    ),
    Panel(
        "nematic-g",
        "Nematic",
        "branches of the conserved-volume nematic tension diagram in the (delta zeta_n, P) plane",
        "nematic-diagram-fixed",
        _signed("zeta_n", "fixed"),
        _draw_details("P"),
    ),
    Panel(
        "nematicbending-a",
        "NematicBending",
        "shape diagram, nematic bending, free volume (both signs)",
        "nematicbending-diagram-free",
        _signed("zeta_cn", "free"),
        _draw_signed,
    ),
    Panel(
        "nematicbending-b",
        "NematicBending",
        "branches of the free-volume nematic bending diagram in the (delta zeta_cn, V) plane",
        "nematicbending-diagram-free",
        _signed("zeta_cn", "free"),
        _draw_details("volume"),
    ),
    Panel(
        "nematicbending-d",
        "NematicBending",
        "shape diagram, nematic bending, conserved volume (both signs)",
        "nematicbending-diagram-fixed",
        _signed("zeta_cn", "fixed"),
        _draw_signed,
    ),
    Panel(
        "nematicbending-e",
        "NematicBending",
        "branches of the conserved-volume nematic bending diagram in the (delta zeta_cn, P) plane",
        "nematicbending-diagram-fixed",
        _signed("zeta_cn", "fixed"),
        _draw_details("P"),
    ),
)
