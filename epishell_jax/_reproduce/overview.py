"""Fig. figoverview: the shape changes of the four kinds of activity, each with both signs
in the active region (red), as steady shapes at the end of a branch from the sphere. The
paper draws the summary without values; these show the behaviours its text describes
(recorded in the NetCDF's settings): isotropic tension rescales the sphere, isotropic
bending moments bend the cap in or out, nematic tension elongates the shell (contractile)
or flattens it to a disc (extensile), nematic bending moments grow a tube out of the
active region or into the shell. K = 1e3, eta_cb = 1e-2, eta_V = 1e-4, lc = 0.1, step
profiles, free volume.
"""

from __future__ import annotations

import numpy as np

from .common import save_png, with_provenance
from .registry import Panel

#: (label, Scene fields, param, end value), in the figure's order
SHAPES = (
    ("isotropic tension, contractile", dict(la=0.5), "zeta", 20.0),
    ("isotropic tension, extensile", dict(la=0.5), "zeta", -20.0),
    ("isotropic bending", dict(la=0.3), "zeta_c", 12.0),
    ("isotropic bending, opposite sign", dict(la=0.3), "zeta_c", -12.0),
    ("nematic tension, contractile", dict(la=1.0), "zeta_n", 1.3),
    ("nematic tension, extensile", dict(la=1.0), "zeta_n", -10.0),
    ("nematic bending", dict(la=0.5), "zeta_cn", -20.0),
    ("nematic bending, opposite sign", dict(la=0.5), "zeta_cn", 20.0),
)
#: the quick version goes a quarter of the way, in at most this many steps
QUICK_FRACTION = 0.25
QUICK_STEPS = 12
POINTS = 400
PROFILE_KEYS = ("x", "z", "s0", "psi", "q")


def _compute(quick: bool, work: str):
    import xarray as xr

    from .._continuation.continue_branch import continue_branch
    from .._model.scene import Scene
    from .._plot.shapes import director_sign

    profiles, scenes, reached, stops = [], [], [], []
    for _, fields, param, to in SHAPES:
        scene = Scene(volume="free", **fields)
        end = QUICK_FRACTION * to if quick else to
        kw = {"max_steps": QUICK_STEPS} if quick else {}
        br = continue_branch(scene, param, end, throw=False, **kw)
        scenes.append(br.scene_at(len(br) - 1) if len(br) else scene)
        stops.append(br.stop_reason)
        reached.append(float(br.control[-1]) if len(br) else np.nan)
        p = (
            br.final.sample(POINTS)
            if len(br)
            else {k: np.full(POINTS, np.nan) for k in PROFILE_KEYS}
        )
        if not (len(br) and br.kind.nematic):
            p = {**p, "q": np.zeros(POINTS)}
        profiles.append({k: np.asarray(p[k], dtype=float) for k in PROFILE_KEYS})
    data = {k: (("shape", "point"), np.stack([p[k] for p in profiles])) for k in PROFILE_KEYS}
    ds = xr.Dataset(data, coords={"label": ("shape", [s[0] for s in SHAPES])})
    ds["param"] = ("shape", [s[2] for s in SHAPES])
    ds["value"] = ("shape", reached)
    ds["la"] = ("shape", [float(s[1]["la"]) for s in SHAPES])
    ds["stop_reason"] = ("shape", stops)
    ds["director_sign"] = ("shape", [director_sign(s) for s in scenes])
    settings = {
        "shapes": [dict(label=s[0], param=s[2], to=s[3], **s[1]) for s in SHAPES],
        "quick_fraction": QUICK_FRACTION if quick else 1.0,
        "range_note": "values chosen to show each behaviour (the figure gives none)",
    }
    return with_provenance(ds, scenes, settings), {}


def _draw(ds, groups, path):
    import matplotlib.pyplot as plt

    from .._plot.shapes import directors
    from .._plot.style import ACTIVE, LABELS, PASSIVE

    n = ds.sizes["shape"]
    fig, axes = plt.subplots(2, n // 2, figsize=(2.2 * (n // 2), 5.0), squeeze=False)
    for k, ax in enumerate(axes.T.ravel()):  # column by column: both signs of a kind
        g = {key: ds[key][k].values for key in PROFILE_KEYS}
        act = g["s0"] <= float(ds["la"][k]) * np.pi + 1e-12
        z = g["z"] - np.nanmin(g["z"])
        for sign in (1, -1):
            ax.plot(sign * np.where(act, g["x"], np.nan), np.where(act, z, np.nan), color=ACTIVE)
            ax.plot(sign * np.where(~act, g["x"], np.nan), np.where(~act, z, np.nan), color=PASSIVE)
        if np.any(g["q"] != 0):
            directors(ax, g["x"], z, float(ds["director_sign"][k]) * g["q"], n=16)
        param = str(ds["param"][k].values)
        ax.set_title(
            f"{ds['label'][k].values}\n{LABELS.get(param, param)} = {float(ds['value'][k]):.3g}",
            fontsize=7,
        )
        ax.set_aspect("equal")
        ax.axis("off")
    save_png(fig, path)


PANELS = (
    Panel(
        "figoverview",
        "figoverview",
        "summary of shape changes: the four kinds of activity, both signs",
        "overview",
        _compute,
        _draw,
    ),
)
