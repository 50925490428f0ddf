"""Panels of the appendices: the exact rescaling of the active region by a tension
jump (Fig. rescalingtension, App. "Patterned isotropic tension") and the convergence of
the dynamics to the steady state (Fig. convergence, App. "Numerical convergence to steady
state")."""

from __future__ import annotations

import numpy as np
import xarray as xr

from .._plot.style import LABELS
from ..analytic import rescaled_active_fraction
from .common import save_png, with_provenance
from .registry import Panel

RESCALE_LA = (0.1, 0.3, 0.5, 0.7, 0.9)  # the caption's curves
RESCALE_DZETA = (200.0, 600.0, 1000.0, 1400.0)  # computed points (dzeta < 2K)


def _measured_fraction(st) -> float:
    """l_a' / L of a steady state: the arclength where s0 = l_a, over L. s(s0) has a kink
    there (the strain jumps), so it is extrapolated from the cap's side alone (a cubic
    through its last four samples)."""
    prof = st.sample(4001)
    la0 = np.pi * float(st.scene.la)
    cap = np.flatnonzero(prof["s0"] <= la0)[-4:]
    fit = np.polyfit(prof["s0"][cap] - la0, prof["s"][cap], 3)
    return float(fit[-1] / prof["s"][-1])


def _rescaling(quick: bool, work: str):
    from .._model.scene import Scene
    from .._steady.solve import solve_steady

    las = (0.5,) if quick else RESCALE_LA
    dz = RESCALE_DZETA[:2] if quick else RESCALE_DZETA
    measured = np.full((len(las), len(dz)), np.nan)
    scenes = []
    for i, la in enumerate(las):
        # a warm walk in steps of <= 100 (a jump of several hundred in zeta can land on
        # a state whose s0 turns back, which the solver rejects as invalid)
        guess, z_now = None, 0.0
        for j, z in enumerate(dz):
            scene = Scene(la=la, zeta=z, volume="free")
            scenes.append(scene)
            for zz in np.linspace(z_now, z, int(np.ceil((z - z_now) / 100.0)) + 1)[1:]:
                st = solve_steady(scene.replace(zeta=float(zz)), guess=guess, throw=False)
                if not bool(st.success):
                    break
                guess = st
            z_now = z
            if bool(st.success):
                measured[i, j] = _measured_fraction(st)
    grid = np.linspace(0.0, 1990.0, 200)
    curves = np.stack([rescaled_active_fraction(la, grid) for la in las])
    analytic = np.stack([rescaled_active_fraction(la, np.asarray(dz)) for la in las])
    err = float(np.nanmax(np.abs(measured - analytic)))
    ds = xr.Dataset(
        {
            "analytic": (("la", "dzeta_curve"), curves),
            "measured": (("la", "dzeta"), measured),
            "analytic_at_measured": (("la", "dzeta"), analytic),
        },
        coords={"la": list(las), "dzeta_curve": grid, "dzeta": list(dz)},
    )
    checks = {"max |measured - eq:tension_la| in l_a'/L": err}
    return with_provenance(ds, scenes, {"volume": "free", "K": float(scenes[0].K)}, checks), {}


def _draw_rescaling(ds, groups, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    colors = plt.cm.cool(np.linspace(0, 1, ds.sizes["la"]))
    for k, la in enumerate(ds["la"].values):
        ax.plot(ds["dzeta_curve"], ds["analytic"][k], color=colors[k], label=f"$l_a/L_0$={la:g}")
        ax.plot(ds["dzeta"], ds["measured"][k], "o", color=colors[k], ms=4)
    ax.set_xlabel(LABELS["zeta"])
    ax.set_ylabel(r"$l_a'/L$")
    ax.set_title("lines: eq. tension_la; dots: steady states", fontsize=9)
    ax.legend(fontsize=7)
    save_png(fig, path)


#: Fig. rescalingtension b: two points of the la = 0.5 curve
SHAPES_DZETA = (500.0, 1500.0)


def _rescaled_shapes(quick: bool, work: str):
    from .._model.scene import Scene
    from .._steady.solve import solve_steady

    scenes, mers, fractions = [], [], []
    guess = None
    for z in SHAPES_DZETA:
        scene = Scene(la=0.5, zeta=z, volume="free")
        st = solve_steady(scene, guess=guess)
        guess = st
        p = st.sample(801)
        scenes.append(scene)
        mers.append(np.stack([p["x"], p["z"], p["s0"]], axis=-1))
        fractions.append(_measured_fraction(st))
    ds = xr.Dataset(
        {
            "meridian": (("dzeta", "point", "xzs0"), np.stack(mers)),
            "active_fraction": ("dzeta", fractions),
            "analytic_fraction": ("dzeta", rescaled_active_fraction(0.5, np.asarray(SHAPES_DZETA))),
        },
        coords={"dzeta": list(SHAPES_DZETA), "xzs0": ["x", "z", "s0"]},
    )
    return with_provenance(ds, scenes, {"la": 0.5, "volume": "free"}), {}


def _draw_rescaled_shapes(ds, groups, path):
    import matplotlib.pyplot as plt

    from .._plot.style import ACTIVE, PASSIVE

    fig, axes = plt.subplots(1, ds.sizes["dzeta"], figsize=(3 * ds.sizes["dzeta"], 3.2))
    for ax, k in zip(axes, range(ds.sizes["dzeta"]), strict=True):
        x, z, s0 = (ds["meridian"][k, :, i].values for i in range(3))
        act = s0 <= 0.5 * np.pi
        for sign in (1, -1):
            ax.plot(sign * np.where(act, x, np.nan), z, color=ACTIVE)
            ax.plot(sign * np.where(~act, x, np.nan), z, color=PASSIVE)
        ax.set_aspect("equal")
        ax.axis("off")
        frac = float(ds["active_fraction"][k])
        ax.set_title(
            rf"$\delta\zeta$ = {float(ds['dzeta'][k]):g}, $l_a'/L$ = {frac:.3f}", fontsize=9
        )
    save_png(fig, path)


#: App. "Numerical convergence to steady state": zeta_c = 80.73 (sigmoid), la = 0.3,
#: conserved volume, against the steady state continued to the same zeta_c
CONVERGENCE = dict(la=0.3, zeta_c=80.73, profile="sigmoid", volume="fixed")
CONVERGENCE_TOL = (1e-2, 1e-3, 1e-4)


def _convergence(quick: bool, work: str):
    from .._continuation.continue_branch import continue_branch
    from .._dynamics.evolve import delta_shape, evolve
    from .._dynamics.options import EvolveOptions
    from .._model.scene import Scene

    target = dict(CONVERGENCE, zeta_c=20.0) if quick else CONVERGENCE
    tols = CONVERGENCE_TOL[:2] if quick else CONVERGENCE_TOL
    nodes = 129 if quick else 257  # 65 nodes stall short of relaxation on this shape
    scene = Scene(**target)
    br = continue_branch(scene.replace(zeta_c=0.0), "zeta_c", target["zeta_c"])
    steady = br.state(len(br) - 1)
    P = float(steady.P)
    rows = []
    for tol in tols:
        tr = evolve(scene, t_end=2.0, tol_t=tol, nodes=nodes)
        fin = tr.final
        rows.append(
            (
                delta_shape(fin, steady),
                abs(float(tr.observables["fc"][-1]) / float(tr.observables["P"][-1])),
                abs(float(tr.observables["P"][-1]) - P) / abs(P),
                float(tr.t_stop),
                int(tr.steps),
                tr.stop_reason,
            )
        )
    a = np.asarray([r[:5] for r in rows], dtype=float)
    ds = xr.Dataset(
        {
            "delta_shape": ("tol_t", a[:, 0]),
            "fc_over_P": ("tol_t", a[:, 1]),
            "P_error": ("tol_t", a[:, 2]),
            "t_relax": ("tol_t", a[:, 3]),
            "steps": ("tol_t", a[:, 4]),
            "stop_reason": ("tol_t", [r[5] for r in rows]),
        },
        coords={"tol_t": list(tols)},
    )
    checks = {"delta_shape at the smallest tol_t": float(a[-1, 0]), "paper": "< 2e-4"}
    settings = {
        "nodes": nodes,
        "tol_t": list(tols),
        "scheme": EvolveOptions().scheme,
        "steady_P": P,
    }
    return with_provenance(ds, [scene], settings, checks), {}


def _draw_convergence(var: str, label: str):
    def draw(ds, groups, path):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(4, 3.2))
        ax.loglog(ds["tol_t"], np.abs(ds[var]), "o-", color="tab:blue")
        ax.set_xlabel(r"$tol_t$")
        ax.set_ylabel(label)
        save_png(fig, path)

    return draw


PANELS = (
    Panel(
        "rescalingtension-b",
        "rescalingtension",
        "shapes at two points of the la = 0.5 curve (active red)",
        "rescaling-shapes",
        _rescaled_shapes,
        _draw_rescaled_shapes,
    ),
    Panel(
        "rescalingtension-a",
        "rescalingtension",
        "l_a'/L against the tension jump: eq:tension_la and computed steady states",
        "rescaling",
        _rescaling,
        _draw_rescaling,
    ),
    Panel(
        "convergence-a",
        "convergence",
        "Delta_shape at relaxation against tol_t",
        "convergence",
        _convergence,
        _draw_convergence("delta_shape", r"$\Delta_{\rm shape}$"),
    ),
    Panel(
        "convergence-b",
        "convergence",
        "|f^c / P| at relaxation against tol_t",
        "convergence",
        _convergence,
        _draw_convergence("fc_over_P", r"$|f^c/P|$"),
    ),
)
