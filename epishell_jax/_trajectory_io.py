"""A `Trajectory` as an xarray Dataset / NetCDF file, and snapshot panels in the paper's
style (Fig. Bending d/h: shapes over time, active region red, passive blue, flow arrows)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ._io import scene_to_dict, write_netcdf_atomic
from ._plot import ACTIVE, PASSIVE


def trajectory_to_xarray(tr) -> xr.Dataset:
    """Dims (time, node): the material nodes keep their index; their arclength `s` is a
    variable of (time, node). Observables are variables of (time,)."""
    if tr.batched:
        raise TypeError("index a batched Trajectory first")
    data = {"s": (("time", "node"), tr.s)}
    data.update({k: (("time", "node"), v) for k, v in tr.fields.items()})
    data.update({"v_" + k: (("time", "node"), v) for k, v in tr.velocity.items()})
    data.update({k: ("time", np.asarray(v)) for k, v in tr.observables.items()})
    data["saved"] = ("time", tr.saved.astype(np.int8))
    ds = xr.Dataset(data, coords={"time": tr.t, "node": np.arange(tr.s.shape[-1])})
    ds.attrs.update(stop_reason=tr.stop_reason, t_stop=float(tr.t_stop),
                    steps=int(tr.steps), rejected=int(tr.rejected),
                    scene=json.dumps(scene_to_dict(tr.scene)))
    return ds


def write_trajectory(tr, path: str) -> None:
    write_netcdf_atomic(trajectory_to_xarray(tr), path)


def plot_snapshots(tr, path: str | None = None, n_panels: int = 5, arrows: bool = True):
    """Meridian sections at `n_panels` saved times, side by side (active region red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if tr.batched:
        raise TypeError("index a batched Trajectory first")
    idx = np.unique(np.linspace(0, tr.t.shape[0] - 1, n_panels).round().astype(int))
    fig, axes = plt.subplots(1, len(idx), figsize=(2.4 * len(idx), 3.0), squeeze=False)
    la = float(tr.scene.la) * np.pi
    # one arrow scale for all panels, so that arrow lengths compare across times
    vmax = max(float(np.max(np.hypot(tr.velocity["vn"][k], tr.velocity["vs"][k])))
               for k in idx)
    scale = 8.0 * max(vmax, 1e-300)
    for ax, k in zip(axes[0], idx, strict=True):
        x, z, s0 = tr.fields["x"][k], tr.fields["z"][k], tr.fields["s0"][k]
        z = z - z[0]
        act = s0 <= la
        for sign in (1.0, -1.0):
            ax.plot(sign * np.where(act, x, np.nan), np.where(act, z, np.nan), color=ACTIVE)
            ax.plot(sign * np.where(~act, x, np.nan), np.where(~act, z, np.nan),
                    color=PASSIVE)
        if arrows:
            vn, vs, psi = (tr.velocity["vn"][k], tr.velocity["vs"][k], tr.fields["psi"][k])
            ux = vn * np.sin(psi) + vs * np.cos(psi)
            uz = vs * np.sin(psi) - vn * np.cos(psi)
            step = max(1, len(x) // 16)
            ax.quiver(x[::step], z[::step], ux[::step], uz[::step], color="0.3", width=0.006,
                      scale=scale, scale_units="width")
        ax.set_aspect("equal")
        ax.set_title(f"t = {tr.t[k]:.3g}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
