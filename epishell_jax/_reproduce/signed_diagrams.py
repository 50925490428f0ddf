"""The shape diagrams with both signs of the activity: Fig. Nematic a (nematic tension,
free volume), f (conserved volume), Fig. NematicBending a (nematic bending, free volume),
d (conserved volume). Each is four `phase_diagram`s: la < 1 and la = 1 (a homogeneous
shell is another kind of scene for step profiles), each towards a positive and a
negative end value, all drawn on one axis. Parameters: K = 1e3, eta_cb = 1e-2,
eta_V = 1e-4, lc = 0.1 (the Scene's defaults), step profiles.
"""

from __future__ import annotations

import numpy as np

from .bending import DIAGRAM_LA, MAX_FOLDS
from .common import checkpoint_path, diagram_from, save_png, with_provenance
from .registry import Panel

#: the paper gives neither the la grid nor the ends of the activity axes: these reach the
#: events its text describes (the fold of the contractile la = 1 tension at zeta_n ~ 1.4,
#: the flattening disc, the tubes of a negative nematic bending moment, the self-contact
#: of a positive one)
ENDS = {"zeta_n": (10.0, -20.0), "zeta_cn": (40.0, -40.0)}
QUICK_LA = (0.3, 0.7)
QUICK_ENDS = {"zeta_n": (1.0, -2.0), "zeta_cn": (4.0, -4.0)}
QUICK_STEPS = 12
PARTS = ("pos", "neg", "pos1", "neg1")


def _signed(param: str, volume: str):
    def compute(quick: bool, work: str):
        import xarray as xr

        from .._continuation.diagram import phase_diagram
        from .._model.scene import Scene

        la = np.asarray(QUICK_LA if quick else DIAGRAM_LA, dtype=float)
        up, down = (QUICK_ENDS if quick else ENDS)[param]
        kw = {"max_folds": MAX_FOLDS}
        if quick:
            kw["max_steps"] = QUICK_STEPS
        scene = Scene(volume=volume)
        groups = {}
        for name, lanes, to in (
            ("pos", la, up),
            ("neg", la, down),
            ("pos1", np.array([1.0]), up),
            ("neg1", np.array([1.0]), down),
        ):
            d = phase_diagram(
                scene,
                param,
                la=lanes,
                to=to,
                checkpoint=checkpoint_path(
                    work, name, {"la": list(map(float, lanes)), "to": to, **kw}
                ),
                resume=True,
                progress=not quick,
                **kw,
            )
            groups[name] = d.to_xarray()
            groups.update({f"{name}/lane{i}": b.to_xarray() for i, b in enumerate(d.branches)})
        settings = {"param": param, "la": [*map(float, la), 1.0], "to": [up, down], **kw}
        settings["range_note"] = "la grid and activity range chosen (not given in the paper)"
        ds = with_provenance(xr.Dataset(), [scene], settings)
        return ds, groups

    return compute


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
    for name, d in parts:
        # the sphere once: the negative parts leave out their first shape
        plot.diagram(
            d, ax=ax, shapes_per_lane=4, ylim=ylim, xlim=xlim, start_shape=name.startswith("pos")
        )
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        keep = dict(zip(labels, handles, strict=True))  # one legend entry a line kind
        ax.legend(keep.values(), keep.keys(), fontsize=7)
    save_png(fig, path)


PANELS = (
    Panel(
        "nematic-a",
        "Nematic",
        "shape diagram, nematic tension, free volume (both signs)",
        "nematic-diagram-free",
        _signed("zeta_n", "free"),
        _draw_signed,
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
        "nematicbending-a",
        "NematicBending",
        "shape diagram, nematic bending, free volume (both signs)",
        "nematicbending-diagram-free",
        _signed("zeta_cn", "free"),
        _draw_signed,
    ),
    Panel(
        "nematicbending-d",
        "NematicBending",
        "shape diagram, nematic bending, conserved volume (both signs)",
        "nematicbending-diagram-fixed",
        _signed("zeta_cn", "fixed"),
        _draw_signed,
    ),
)
