"""Fig. NematicBending g (the tubes of a nematic bending moment zeta_cn < 0, free volume:
radius and length against eq:cylinder_radius and eq:cylinder_length) and Fig.
supplefig_NematicTorque (the tubes' profiles: t_s^s = t_n^s = u = 0 along them).
Parameters: K = 1e3, eta_cb = 1e-2, lc = 0.1 (the Scene's defaults), step profiles.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from .._plot.style import ACTIVE, LABELS, PASSIVE
from ..analytic import cylinder_length, cylinder_radius
from .common import checkpoint_path, diagram_cluster, diagrams_at_once, save_png, with_provenance
from .registry import Panel

#: la of the tubes: the closed cylinder (la = 1) and two appendages; la = 0.3 shows the
#: junction deficit of the length at lc = 0.1 (tests/test_paper_shapes.py)
TUBE_LA = (1.0, 0.7, 0.3)
TUBE_TO = -40.0
QUICK_TO = -8.0
#: a branch's default budget (`ContinuationOptions().max_steps`): the la = 1 tube reaches
#: -40 in ~250 rows
MAX_STEPS = 400
PROFILE_POINTS = 801


def _tube_measures(st, la: float):
    """The tube length s_tube = s(s0 = la L0) and its radius 1 / C_phi^phi(s_tube / 2)."""
    p = st.sample(20001)
    s_tube = float(np.interp(la * np.pi, p["s0"], p["s"]))
    cpp = float(np.interp(s_tube / 2, p["s"], p["Cpp"]))
    return s_tube, 1.0 / cpp


def _tube_branches(las, to: float, quick: bool, work: str) -> dict:
    """la -> the branch towards `to` from the sphere: the appendages (la < 1) one batched
    `phase_diagram`, the closed cylinder (la = 1, another kind of scene) another; on a
    cluster the two at once (each on a worker). Checkpointed in `work`."""
    from .._continuation.diagram import phase_diagram
    from .._model.scene import Scene

    parts = {
        "appendages": np.array(sorted(v for v in las if v < 1)),
        "closed": np.array([v for v in las if v == 1]),
    }
    parts = {name: lanes for name, lanes in parts.items() if len(lanes)}
    kw = {"max_steps": MAX_STEPS}

    def part(name):
        lanes = parts[name]
        settings = {"la": list(map(float, lanes)), "to": to, **kw}
        return phase_diagram(
            Scene(volume="free"),
            "zeta_cn",
            la=lanes,
            to=to,
            checkpoint=checkpoint_path(work, name, settings),
            resume=True,
            progress=not quick,
            **diagram_cluster(),
            **kw,
        )

    diagrams = diagrams_at_once(part, parts).values()
    return {
        float(v): b
        for d in diagrams
        for v, b in zip(np.asarray(d.la, dtype=float), d.branches, strict=True)
    }


def _tubes(quick: bool, work: str):
    las = TUBE_LA[:2] if quick else TUBE_LA
    to = QUICK_TO if quick else TUBE_TO
    branches = _tube_branches(las, to, quick, work)
    rows, profiles, scenes, stops = [], [], [], []
    for la in las:
        br = branches[float(la)]
        scenes.append(br.scene)
        stops.append(br.stop_reason)
        ctrl = np.asarray(br.control)
        keep = [i for i in range(len(br)) if ctrl[i] <= -2.0]
        states = {i: br.state(i) for i in keep}  # each a warm solve: the last is reused below
        m = [(float(ctrl[i]), *_tube_measures(states[i], la)) for i in keep]
        rows.append(np.asarray(m, dtype=float).reshape(-1, 3))
        last = len(br) - 1
        p = (states[last] if last in states else br.final).sample(PROFILE_POINTS)
        profiles.append({k: p[k] for k in ("s", "x", "z", "s0", "tss", "tns", "u", "q", "Cpp")})
    n = max(len(r) for r in rows)
    pad = np.full((len(las), n, 3), np.nan)
    for k, r in enumerate(rows):
        pad[k, : len(r)] = r
    data = {
        "zeta_cn": (("la", "row"), pad[..., 0]),
        "tube_length": (("la", "row"), pad[..., 1]),
        "tube_radius": (("la", "row"), pad[..., 2]),
    }
    for key in profiles[0]:
        data[f"profile_{key}"] = (("la", "point"), np.stack([p[key] for p in profiles]))
    ds = xr.Dataset(data, coords={"la": list(las)})
    ds["stop_reason"] = ("la", stops)
    checks = {}
    for k, la in enumerate(las):
        last = len(rows[k]) - 1
        z, s_tube, r = rows[k][last]
        checks[f"la={la:g}"] = {
            "zeta_cn": z,
            "radius / eq:cylinder_radius - 1": r / float(cylinder_radius(z)) - 1,
            "length / eq:cylinder_length - 1": s_tube / float(cylinder_length(z, la)) - 1,
        }
    settings = {"param": "zeta_cn", "to": to, "la": list(las), "max_steps": MAX_STEPS}
    return with_provenance(ds, scenes, settings, checks), {}


def _draw_tubes(ds, groups, path):
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.5))
    colors = plt.cm.viridis(np.linspace(0, 0.8, ds.sizes["la"]))
    zmin = float(np.nanmin(ds["zeta_cn"]))
    grid = np.linspace(zmin, -1.0, 200)
    for k, la in enumerate(ds["la"].values):
        z = ds["zeta_cn"][k]
        a1.plot(-z, ds["tube_radius"][k], "o", ms=3, color=colors[k], label=f"$l_a/L_0$ = {la:g}")
        a2.plot(-z, ds["tube_length"][k], "o", ms=3, color=colors[k], label=f"$l_a/L_0$ = {la:g}")
        a2.plot(-grid, cylinder_length(grid, la), ":", color=colors[k])
    a1.plot(-grid, cylinder_radius(grid), "k:", label="eq. cylinder_radius")
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.set_xlabel(r"$|\delta\zeta_{c{\rm n}}|$")
    a1.set_ylabel(r"$R_c$")
    a2.set_xlabel(r"$|\delta\zeta_{c{\rm n}}|$")
    a2.set_ylabel(r"$L_c$ (dotted: eq. cylinder_length)")
    a1.legend(fontsize=7)
    save_png(fig, path)


def _draw_torque(index: int):
    """The profiles of the last tube of lane `index`: the shape, and t_s^s, t_n^s, u along
    s (zero along the tube), the tube's end (s0 = la L0) marked."""

    def draw(ds, groups, path):
        import matplotlib.pyplot as plt

        la = float(ds["la"][index])
        g = {k[8:]: ds[k][index].values for k in ds.data_vars if k.startswith("profile_")}
        fig, (a0, a1) = plt.subplots(1, 2, figsize=(8, 3.5), width_ratios=(1, 2))
        act = g["s0"] <= la * np.pi + 1e-12
        for sign in (1, -1):
            a0.plot(sign * np.where(act, g["x"], np.nan), g["z"], color=ACTIVE)
            a0.plot(sign * np.where(~act, g["x"], np.nan), g["z"], color=PASSIVE)
        a0.set_aspect("equal")
        a0.axis("off")
        for key, label in (("tss", r"$t_s^s$"), ("tns", r"$t_n^s$"), ("u", r"$u$")):
            a1.plot(g["s"], g[key], label=label)
        a1.axvline(np.interp(la * np.pi, g["s0"], g["s"]), color="0.6", lw=0.8)
        a1.set_xlabel(r"$s$")
        a1.legend(fontsize=8)
        z = float(np.nanmin(ds["zeta_cn"][index]))
        a1.set_title(f"$l_a/L_0$ = {la:g}, {LABELS['zeta_cn']} = {z:.3g}", fontsize=9)
        save_png(fig, path)

    return draw


PANELS = (
    Panel(
        "nematicbending-g",
        "NematicBending",
        "tube radius and length against eq:cylinder_radius, eq:cylinder_length",
        "tubes",
        _tubes,
        _draw_tubes,
    ),
    Panel(
        "supplefig_nematictorque-a",
        "supplefig_NematicTorque",
        "closed cylinder (la = 1): t_s^s = t_n^s = u = 0 along the tube",
        "tubes",
        _tubes,
        _draw_torque(0),
    ),
    Panel(
        "supplefig_nematictorque-b",
        "supplefig_NematicTorque",
        "cylindrical appendage (la = 0.7): t_s^s = t_n^s = u = 0 along the tube",
        "tubes",
        _tubes,
        _draw_torque(1),
    ),
)
