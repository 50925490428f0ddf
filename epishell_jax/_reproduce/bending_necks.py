"""Fig. supplefig_Bending (a, b): the surface quantities of a nearly closed neck made by
isotropic bending moments, la/L0 = 0.9, free (a) and conserved (b) volume.

Each panel follows the isotropic-bending branch from the sphere until its neck closes
(`neck_stop`, the default 1e-3) and draws t_s^s, t_n^s, u, the bending moment
m_s^s = 2 kappa C_k^k + zeta_c (bar: without the passive part) and C_phi^phi along s at
its last row, the neck (where C_phi^phi is largest) marked by a grey line. The checks
are the appendix's: for free volume t_s^s = t_n^s = u = 0 and m_s^s constant across the
neck (App. "Analytical solution for the free volume case"); for conserved volume t_s^s
changes sign across the neck while m_s^s stays continuous.
"""

from __future__ import annotations

import numpy as np

from .._plot.style import ACTIVE, PASSIVE
from .common import save_png, with_provenance
from .registry import Panel

LA = 0.9
#: the control range: the necks close at ~21.5 (free, the ideal-neck curve) and below
#: the conserved-volume diagram's range
TO = {"free": 40.0, "fixed": 120.0}


def _neck_profiles(volume: str):
    def compute(quick: bool, work: str):
        # no shorter version: the panel is the branch's last row (`quick` is the same)
        import xarray as xr

        from .._continuation.continue_branch import continue_branch
        from .._model.equations import activity_profile
        from .._model.scene import Scene

        scene = Scene(la=LA, volume=volume)
        br = continue_branch(scene, "zeta_c", TO[volume], max_steps=400, throw=False)
        state = br.state(-1)
        p = state.sample(4001)
        zc = activity_profile(state.scene, p["s0"])["zeta_c"]
        m = 2.0 * p["C"] + zc  # kappa = 1
        j = int(np.argmax(p["Cpp"]))
        ds = xr.Dataset(
            {k: ("s", np.asarray(p[k])) for k in ("tss", "tns", "u", "Cpp", "C", "x", "z", "s0")},
            coords={"s": np.asarray(p["s"])},
        )
        ds["mss"] = ("s", np.asarray(m))
        ds.attrs.update(
            zeta_c=float(br.control[-1]),
            neck_s=float(p["s"][j]),
            neck_radius=float(br.neck_radius[-1]),
            stop_reason=br.stop_reason,
        )
        # just before and after the neck: 0.01 of the arclength from it
        L = float(p["s"][-1])
        before = int(np.searchsorted(p["s"], p["s"][j] - 0.01 * L))
        after = int(np.searchsorted(p["s"], p["s"][j] + 0.01 * L))
        tss = np.asarray(p["tss"])
        checks = {
            "stop": br.stop_reason,
            "zeta_c at the last row": float(br.control[-1]),
            "neck radius": float(br.neck_radius[-1]),
            "max |t_s^s|": float(np.max(np.abs(tss))),
            "max |t_n^s|": float(np.max(np.abs(p["tns"]))),
            "max |u|": float(np.max(np.abs(p["u"]))),
            "spread of m_s^s": float(np.ptp(m)),
            "t_s^s just before and after the neck": [float(tss[before]), float(tss[after])],
            "m_s^s just before and after the neck": [float(m[before]), float(m[after])],
        }
        settings = {"la": LA, "volume": volume, "to": TO[volume], "max_steps": 400}
        return with_provenance(ds, [scene], settings, checks), {}

    return compute


def _draw(ds, groups, path):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    s = ds["s"].values
    active = ds["s0"].values <= LA * np.pi
    ax = axes[0]
    x, z = ds["x"].values, ds["z"].values
    for mask, color in ((active, ACTIVE), (~active, PASSIVE)):
        for sign in (1.0, -1.0):
            ax.plot(sign * np.where(mask, x, np.nan), np.where(mask, z, np.nan), color=color)
    ax.set_aspect("equal")
    ax.set_xlabel("$x$")
    ax.set_ylabel("$z$")
    ax.set_title(rf"$\delta\zeta_c = {ds.attrs['zeta_c']:.3f}$", fontsize=9)
    for key, label in (("tss", r"$t_s^s$"), ("tns", r"$t_n^s$"), ("u", "$u$")):
        axes[1].plot(s, ds[key], label=label)
    axes[2].plot(s, ds["mss"], label=r"$\bar m_s^s$")
    axes[2].plot(s, ds["Cpp"], label=r"$C_\phi^\phi$")
    axes[2].set_yscale("symlog", linthresh=10.0)
    for ax in axes[1:]:
        ax.axvline(ds.attrs["neck_s"], color="0.6", lw=1)
        ax.set_xlabel("$s$")
        ax.legend(fontsize=8)
    save_png(fig, path)


PANELS = (
    Panel(
        "supplefig_bending-a",
        "supplefig_Bending",
        "a nearly closed neck, la = 0.9, free volume: t_s^s = t_n^s = u = 0, m_s^s constant",
        "bending-neck-free",
        _neck_profiles("free"),
        _draw,
    ),
    Panel(
        "supplefig_bending-b",
        "supplefig_Bending",
        "a nearly closed neck, la = 0.9, conserved volume: t_s^s changes sign at the neck",
        "bending-neck-fixed",
        _neck_profiles("fixed"),
        _draw,
    ),
)
