"""Fig. orderparameter: the nematic order parameter on the undeformed sphere (R0 = 1),
the solution of eq:nematicMinimiser with q = 0 at the poles (the +1 defects):
(a) the two alignments, circumferential (q > 0) and meridional (q < 0), as director
lines on the sphere; (b) q(s) for lc = 0.1 (and 0.05, 0.2), against the defect core's
linearisation: near a pole eq:nematicMinimiser becomes Bessel's equation of order 2,
q ~ A J_2(s / (sqrt(2) lc)), and q -> 1 away from the poles.
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from .._plot.style import ACTIVE
from .common import save_png, with_provenance
from .registry import Panel

LCS = (0.05, 0.1, 0.2)
POINTS = 4001


def _sphere_q(quick: bool, work: str):
    from scipy.special import jv

    from .._model.scene import Scene
    from .._steady.solve import solve_steady

    lcs = (0.1,) if quick else LCS
    qs, scenes, core = [], [], {}
    s = None
    for lc in lcs:
        scene = Scene(la=1.0, lc=lc, nematic=True)  # no activity: the sphere, with q
        st = solve_steady(scene)
        p = st.sample(POINTS)
        s = p["s"]
        qs.append(p["q"])
        scenes.append(scene)
        # the core: q / J_2(s / (sqrt 2 lc)) is constant for s << lc
        near = (s > 0) & (s <= 0.3 * lc)
        ratio = p["q"][near] / jv(2, s[near] / (np.sqrt(2) * lc))
        core[f"lc={lc:g}"] = {
            "A (q ~ A J_2)": float(ratio[0]),
            "max |ratio / ratio(s->0) - 1| on s <= 0.3 lc": float(
                np.max(np.abs(ratio / ratio[0] - 1))
            ),
            "q at the equator": float(np.interp(np.pi / 2, s, p["q"])),
        }
    ds = xr.Dataset(
        {"q": (("lc", "s"), np.stack(qs))},
        coords={"lc": list(lcs), "s": s},
    )
    return with_provenance(ds, scenes, {"la": 1.0, "activity": 0.0}, core), {}


def _draw_alignments(ds, groups, path):
    """Director lines on the sphere's section: circumferential (q > 0, seen as lines
    across the meridian plane) and meridional (q < 0, along the meridians), their
    length ~ |q|; the defects at the poles."""
    import matplotlib.pyplot as plt

    k = int(np.argmin(np.abs(ds["lc"].values - 0.1)))
    s, q = ds["s"].values, ds["q"][k].values
    fig, axes = plt.subplots(1, 2, figsize=(6, 3.2))
    th = np.linspace(0, np.pi, 200)
    cases = ((axes[0], -1, "meridional ($q<0$)"), (axes[1], 1, "circumferential ($q>0$)"))
    for ax, sign, title in cases:
        for side in (1, -1):
            ax.plot(side * np.sin(th), -np.cos(th), color="0.3", lw=1)
        for t in np.linspace(0.08, np.pi - 0.08, 17):
            qq = float(np.interp(t, s, q))
            x, z = np.sin(t), -np.cos(t)
            for side in (1, -1):
                if sign > 0:  # along phi: seen edge-on, a short horizontal bar
                    dx, dz = 0.12 * qq, 0.0
                else:  # along the meridian's tangent
                    dx, dz = 0.12 * qq * np.cos(t) * side, 0.12 * qq * np.sin(t)
                ax.plot([side * x - dx, side * x + dx], [z - dz, z + dz], color=ACTIVE, lw=1.5)
        ax.plot([0, 0], [-1, 1], "k.", ms=6)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.set_title(title, fontsize=9)
    save_png(fig, path)


def _draw_q(ds, groups, path):
    import matplotlib.pyplot as plt
    from scipy.special import jv

    fig, ax = plt.subplots(figsize=(5, 3.5))
    checks = json.loads(ds.attrs.get("checks", "{}"))
    for k, lc in enumerate(ds["lc"].values):
        s, q = ds["s"].values, ds["q"][k].values
        (line,) = ax.plot(s, q, label=rf"$l_c$ = {lc:g}")
        A = checks.get(f"lc={lc:g}", {}).get("A (q ~ A J_2)")
        if A is not None:
            near = s <= 2.5 * lc
            core = A * jv(2, s[near] / (np.sqrt(2) * lc))
            ax.plot(s[near], core, "k:", lw=1.2)
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel(r"$s$")
    ax.set_ylabel(r"$q$ (dotted: $A J_2(s/\sqrt{2} l_c)$)")
    ax.legend(fontsize=7)
    save_png(fig, path)


PANELS = (
    Panel(
        "orderparameter-a",
        "orderparameter",
        "meridional and circumferential alignment on the sphere (lc = 0.1)",
        "sphere-q",
        _sphere_q,
        _draw_alignments,
    ),
    Panel(
        "orderparameter-b",
        "orderparameter",
        "q(s) on the sphere against the defect core's Bessel J_2",
        "sphere-q",
        _sphere_q,
        _draw_q,
    ),
)
