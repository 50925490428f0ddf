"""The dynamics panels: snapshot strips and a movie of `evolve` from the sphere, for the
parameter values the paper names (its text and its tests' sources) or, where it only says
"indicated in the shape diagram", values that show the outcome it describes (recorded in
the NetCDF's settings). Sigmoid profiles for la < 1, the activity ramped in with the
paper's mu_t, sigma_t; K = 1e3, eta_cb = 1e-2, eta_V = 1e-4, lc = 0.1.
"""

from __future__ import annotations

import io
import os

import numpy as np

from .._atomic import atomic_write
from .common import with_provenance
from .registry import Panel

#: panel -> (title, runs, t_end); each run a Scene's fields
RUNS = {
    "bending-d": (
        "dynamics: la = 0.35, zeta_c = 12.5, free volume (the cap indents, the poles touch)",
        [dict(la=0.35, zeta_c=12.5, profile="sigmoid", volume="free")],
        1.0,
    ),
    "bending-h": (
        "dynamics: la = 0.1, zeta_c = 40, conserved volume (relaxes to a bud)",
        [dict(la=0.1, zeta_c=40.0, profile="sigmoid", volume="fixed")],
        1.0,
    ),
    "nematic-c": (
        "dynamics: la = 1, zeta_n = 2 (above the fold), free volume (an equatorial neck)",
        [dict(la=1.0, zeta_n=2.0, volume="free")],
        10.0,
    ),
    "nematicbending-f": (
        "dynamics, conserved volume: la = 0.3, zeta_cn = -150 (self-contact along a "
        "circle) and la = 0.5, zeta_cn = 50 (the poles touch)",
        [
            dict(la=0.3, zeta_cn=-150.0, profile="sigmoid", volume="fixed"),
            dict(la=0.5, zeta_cn=50.0, profile="sigmoid", volume="fixed"),
        ],
        2.0,
    ),
}


def _runs(name: str):
    def compute(quick: bool, work: str):
        from .._dynamics.evolve import evolve
        from .._model.scene import Scene

        _, runs, t_end = RUNS[name]
        kw = dict(t_end=0.02, save_every=0.005, nodes=65) if quick else dict(t_end=t_end)
        if not quick:
            kw["save_every"] = t_end / 100
        scenes = [Scene(**r) for r in runs]
        trs = [evolve(sc, progress=not quick, **kw) for sc in scenes]
        ds = with_provenance(trs[0].to_xarray(), scenes, kw)
        ds.attrs["stop_reasons"] = ", ".join(str(t.stop_reason) for t in trs)
        return ds, {f"run{k}": t.to_xarray() for k, t in enumerate(trs) if k}

    return compute


def _draw(ds, groups, path):
    """A snapshot strip for each run, stacked; a movie of each (NAME.gif, NAME-2.gif)."""
    import matplotlib.pyplot as plt

    from .. import plot
    from .._dynamics.trajectory import Trajectory

    trs = [Trajectory.from_xarray(ds)] + [
        Trajectory.from_xarray(groups[k]) for k in sorted(groups) if k.startswith("run")
    ]
    strips = []
    for tr in trs:
        fig = plot.snapshots(tr, n_panels=6)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        buf.seek(0)
        strips.append(plt.imread(buf))
    width = max(a.shape[1] for a in strips)
    pad = [
        np.pad(a, ((0, 0), (0, width - a.shape[1]), (0, 0)), constant_values=1.0) for a in strips
    ]
    fig = plt.figure(figsize=(width / 110, sum(a.shape[0] for a in pad) / 110))
    fig.figimage(np.concatenate(pad, axis=0), 0, 0)
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)
    folder, panel = os.path.dirname(path), ds.attrs["panel"]
    for k, tr in enumerate(trs):
        gif = os.path.join(folder, f"{panel}.gif" if k == 0 else f"{panel}-{k + 1}.gif")
        atomic_write(gif, lambda tmp, tr=tr: plot.movie(tr, tmp), suffix=".tmp.gif")


FIGURE = {"bending": "Bending", "nematic": "Nematic", "nematicbending": "NematicBending"}
PANELS = tuple(
    Panel(name, FIGURE[name.split("-")[0]], title, f"dynamics-{name}", _runs(name), _draw)
    for name, (title, _, _) in RUNS.items()
)
