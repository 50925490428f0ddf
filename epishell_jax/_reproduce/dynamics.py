"""The dynamics panels: snapshot strips and a movie of `evolve` from the sphere, for the
parameter values the paper names (its text and its tests' sources) or, where it only says
"indicated in the shape diagram", values that show the outcome it describes (recorded in
the NetCDF's settings). Sigmoid profiles for la < 1, the activity ramped in with the
paper's mu_t, sigma_t; K = 1e3, eta_cb = 1e-2, eta_V = 1e-4, lc = 0.1. Fig.
supplefig_Nematic a-c shows the last state of Fig. Nematic c, e, h along s (the neck, at
the largest C_phi^phi, marked) and, for the homogeneous shells (a, b), the equator radius,
volume and pole distance in time.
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
    "nematic-e": (
        "dynamics: la = 1, zeta_n = 2.5 (further above the fold), free volume (a tube at "
        "the equator, two necks)",
        [dict(la=1.0, zeta_n=2.5, volume="free")],
        10.0,
    ),
    "nematic-h": (
        "dynamics: la = 0.2, zeta_n = 50 (above the fold at 42.9), conserved volume (a "
        "small bubble separates)",
        [dict(la=0.2, zeta_n=50.0, profile="sigmoid", volume="fixed")],
        10.0,
    ),
    "nematic-i": (
        "dynamics: la = 0.5, zeta_n = 45 (above the fold at 35.7), conserved volume (a neck "
        "in the active region, a nematic bubble)",
        [dict(la=0.5, zeta_n=45.0, profile="sigmoid", volume="fixed")],
        10.0,
    ),
    "nematicbending-c": (
        "dynamics, free volume: la = 0.2, zeta_cn = -16 (a tube grows out of the shell) and "
        "zeta_cn = 16 (into it); both relax to steady shapes",
        [
            dict(la=0.2, zeta_cn=-16.0, profile="sigmoid", volume="free"),
            dict(la=0.2, zeta_cn=16.0, profile="sigmoid", volume="free"),
        ],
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

    trs = _trajectories(ds, groups)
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


def _trajectories(ds, groups):
    from .._dynamics.trajectory import Trajectory

    return [Trajectory.from_xarray(ds)] + [
        Trajectory.from_xarray(groups[k]) for k in sorted(groups) if k.startswith("run")
    ]


def _draw_details(in_time: bool):
    """Fig. supplefig_Nematic: the last saved state along s (C_s^s, C_phi^phi, q; the
    neck at the largest C_phi^phi marked in grey), the shape beside it, and with
    `in_time` the equator radius, volume and pole distance against t."""

    def draw(ds, groups, path):
        import matplotlib.pyplot as plt

        from .._plot.style import ACTIVE, PASSIVE

        (tr,) = _trajectories(ds, groups)[:1]
        k = int(np.flatnonzero(tr.saved)[-1])
        f = {name: v[k] for name, v in tr.fields.items()}
        s, cpp = tr.s[k], f["Cp"]
        css = f["C"] - cpp
        interior = slice(1, len(s) - 1)
        neck = s[interior][int(np.argmax(cpp[interior]))]
        ncol = 3 if in_time else 2
        fig, axes = plt.subplots(1, ncol, figsize=(3.6 * ncol, 3.4), width_ratios=(1, 2, 2)[:ncol])
        act = f["s0"] <= float(tr.scene.la) * np.pi
        for sign in (1, -1):
            axes[0].plot(sign * np.where(act, f["x"], np.nan), f["z"], color=ACTIVE)
            axes[0].plot(sign * np.where(~act, f["x"], np.nan), f["z"], color=PASSIVE)
        axes[0].set_aspect("equal")
        axes[0].axis("off")
        axes[0].set_title(f"t = {tr.t[k]:.3g} ({tr.stop_reason})", fontsize=9)
        a = axes[1]
        a.plot(s, css, label=r"$C_s^s$")
        a.plot(s, cpp, label=r"$C_\phi^\phi$")
        a.set_yscale("symlog", linthresh=10.0)
        a.set_xlabel(r"$s$")
        a.axvline(neck, color="0.6", lw=1.0)
        a2 = a.twinx()
        a2.plot(s, f["q"], color="k", lw=1.0, label=r"$q$")
        a2.set_ylabel(r"$q$")
        a.legend(fontsize=7, loc="upper left")
        if in_time:
            saved = np.flatnonzero(tr.saved)
            t, obs = tr.t[saved], tr.observables
            # the radius at the equator (s = L / 2 of the up-down symmetric shell), which
            # the neck of Fig. Nematic c closes; the observable `equator_radius` is max x
            eq = [np.interp(0.5 * tr.s[j][-1], tr.s[j], tr.fields["x"][j]) for j in saved]
            b = axes[2]
            b.plot(t, eq, label="radius at the equator")
            b.plot(t, np.asarray(obs["volume"])[saved], label=r"$V$")
            b.plot(t, np.asarray(obs["pole_distance"])[saved], label="pole distance")
            b.set_xlabel(r"$t$")
            b.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, format="png", dpi=120)
        plt.close(fig)

    return draw


#: Fig. supplefig_Nematic's panels: the dynamics panel whose run each shows, and whether
#: the shell is homogeneous (then the panel also draws the equator radius, volume and pole
#: distance in time)
DETAILS = {
    "supplefig_nematic-a": ("nematic-c", True),
    "supplefig_nematic-b": ("nematic-e", True),
    "supplefig_nematic-c": ("nematic-h", False),
}
_IN_TIME = ", equator radius, volume and pole distance in time"

FIGURE = {"bending": "Bending", "nematic": "Nematic", "nematicbending": "NematicBending"}
PANELS = tuple(
    Panel(name, FIGURE[name.split("-")[0]], title, f"dynamics-{name}", _runs(name), _draw)
    for name, (title, _, _) in RUNS.items()
) + tuple(
    Panel(
        name,
        "supplefig_Nematic",
        f"details of Fig. Nematic {run[-1]}: the last state along s" + (_IN_TIME if homog else ""),
        f"dynamics-{run}",
        _runs(run),
        _draw_details(in_time=homog),
    )
    for name, (run, homog) in DETAILS.items()
)
