"""Fig. supplementaryfigdisk: the bilayered disc of a homogeneous extensile nematic tension
(la = 1, free volume, zeta_n -> -inf), App. "Active nematic tension and bilayered disc":
(a) q(s), falling with |zeta_n|; (b) the pole distance 2h against zeta_n for two K, with
eq:appendix_flat_nematic_prediction; (c) psi(s), converging to a limit profile.
Parameters: lc = 0.1, eta_cb = 1e-2 (the Scene's defaults), K = 1e3 and 1e4.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..analytic import disc_radius, flat_nematic_prediction
from .common import save_png, with_provenance
from .registry import Panel

DISC_K = (1e3, 1e4)
#: zeta_n / K of the sampled shapes (the paper goes to large |zeta_n|; -64 K is where the
#: shape has converged to 1 %, tests/test_paper_shapes.py)
DISC_RATIOS = (-2.0, -4.0, -8.0, -16.0, -32.0, -64.0)
QUICK_RATIOS = (-2.0, -4.0, -8.0)
POINTS = 801


def _disc(quick: bool, work: str):
    from .._continuation.continue_branch import continue_branch
    from .._model.scene import Scene

    Ks = DISC_K[:1] if quick else DISC_K
    ratios = QUICK_RATIOS if quick else DISC_RATIOS
    shape = (len(Ks), len(ratios))
    meas = {k: np.full(shape, np.nan) for k in ("zeta_n", "two_h", "Rd", "ut", "qmax")}
    prof = {k: np.full((*shape, POINTS), np.nan) for k in ("s", "q", "psi", "x", "z")}
    scenes, stops = [], []
    for a, K in enumerate(Ks):
        scene = Scene(la=1.0, volume="free", K=K)
        scenes.append(scene)
        to = ratios[-1] * K
        br = continue_branch(scene, "zeta_n", to, ds_max=8.0 * K, max_steps=400, throw=False)
        stops.append(br.stop_reason)
        c = np.asarray(br.control)
        for b, r in enumerate(ratios):
            if len(br) == 0 or np.min(c) > 0.9 * r * K:  # not reached
                continue
            i = int(np.argmin(np.abs(c - r * K)))
            st = br.state(i)
            p = st.sample(POINTS)
            j = int(np.argmax(p["x"]))
            meas["zeta_n"][a, b] = c[i]
            meas["two_h"][a, b] = float(st.pole_distance)
            meas["Rd"][a, b] = p["x"][j]
            meas["ut"][a, b] = p["u"][j]
            meas["qmax"][a, b] = np.max(p["q"])
            for k in prof:
                prof[k][a, b] = p[k]
    pred = flat_nematic_prediction(meas["ut"], np.asarray(Ks)[:, None], 0.1) * meas["Rd"]
    data = {k: (("K", "ratio"), v) for k, v in meas.items()}
    data["two_h_prediction"] = (("K", "ratio"), pred)
    data.update({f"profile_{k}": (("K", "ratio", "point"), v) for k, v in prof.items()})
    ds = xr.Dataset(data, coords={"K": list(Ks), "ratio": list(ratios)})
    ds["stop_reason"] = ("K", stops)
    last = {
        f"K={K:g}": {
            "zeta_n": float(meas["zeta_n"][a, -1]),
            "2h / eq:appendix_flat_nematic_prediction - 1": float(
                meas["two_h"][a, -1] / pred[a, -1] - 1
            ),
            "R_d / (sqrt(2) lc beta0) - 1": float(meas["Rd"][a, -1] / disc_radius(0.1) - 1),
        }
        for a, K in enumerate(Ks)
    }
    settings = {"K": list(Ks), "zeta_n / K": list(ratios), "ds_max": "8 K", "max_steps": 400}
    return with_provenance(ds, scenes, settings, last), {}


def _draw_profiles(key: str, label: str):
    def draw(ds, groups, path):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        colors = plt.cm.plasma(np.linspace(0, 0.85, ds.sizes["ratio"]))
        for b, r in enumerate(ds["ratio"].values):
            s = ds["profile_s"][0, b]
            ax.plot(s, ds[f"profile_{key}"][0, b], color=colors[b], label=rf"$\zeta_n$ = {r:g} K")
        ax.set_xlabel(r"$s$")
        ax.set_ylabel(label)
        ax.set_title(f"K = {float(ds['K'][0]):g}", fontsize=9)
        ax.legend(fontsize=7)
        save_png(fig, path)

    return draw


def _draw_distance(ds, groups, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for a, K in enumerate(ds["K"].values):
        (line,) = ax.plot(-ds["zeta_n"][a], ds["two_h"][a], "o-", label=f"K = {K:g}")
        ax.plot(-ds["zeta_n"][a], ds["two_h_prediction"][a], ":", color=line.get_color())
    ax.set_xscale("log")
    ax.set_xlabel(r"$|\zeta_{\rm n}|$")
    ax.set_ylabel(r"$2h$ (dotted: eq. appendix_flat_nematic_prediction)")
    ax.legend(fontsize=7)
    save_png(fig, path)


PANELS = (
    Panel(
        "supplementaryfigdisk-a",
        "supplementaryfigdisk",
        "q(s) of the flattening shell, falling with |zeta_n|",
        "disc",
        _disc,
        _draw_profiles("q", r"$q$"),
    ),
    Panel(
        "supplementaryfigdisk-b",
        "supplementaryfigdisk",
        "pole distance 2h against zeta_n and eq:appendix_flat_nematic_prediction, two K",
        "disc",
        _disc,
        _draw_distance,
    ),
    Panel(
        "supplementaryfigdisk-c",
        "supplementaryfigdisk",
        "psi(s) of the flattening shell, converging to a limit profile",
        "disc",
        _disc,
        _draw_profiles("psi", r"$\psi$"),
    ),
)
