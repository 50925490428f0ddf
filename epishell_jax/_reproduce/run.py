"""`reproduce(name)`: compute a panel of the paper, write its NetCDF (with provenance)
and its PNG; `name="all"` runs every computed panel and returns the table of them.

Files, for a panel `NAME` in the folder `out`: `NAME.nc` (the panel's data, attributes
`panel`, `figure`, `quick`, `epishell_jax_version`, `git_commit`, `created`,
`compute_time_s`, `wall_time_s`,
and the panel's own `scenes` and `settings` as JSON) and `NAME.png`, both written
atomically, the NetCDF last; `work/` holds checkpoints of long computations. With
`resume=True` a panel whose NetCDF and PNG exist for the same `quick` is skipped.
"""

from __future__ import annotations

import datetime
import os
import subprocess
import sys
import time
from dataclasses import dataclass

import xarray as xr

from .._atomic import atomic_write
from .._io import write_netcdf_atomic
from .registry import Panel, panels


@dataclass(frozen=True)
class PanelRun:
    """One line of `reproduce`'s table: `name`, `status` ("done", "resumed", "failed: ...",
    "not implemented", "drawing"), `wall_s` (this run's wall time, 0 when skipped), and the
    paths of its files (None when not written)."""

    name: str
    status: str
    wall_s: float
    netcdf: str | None = None
    png: str | None = None


def _git_commit() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(
            ["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def _done(nc: str, png: str, quick: bool) -> bool:
    if not (os.path.exists(nc) and os.path.exists(png)):
        return False
    try:
        with xr.open_dataset(nc, engine="h5netcdf") as ds:
            return bool(int(ds.attrs.get("quick", -1)) == int(quick))
    except (OSError, ValueError):
        return False


def _one(panel: Panel, quick: bool, out: str, resume: bool, memo: dict) -> PanelRun:
    if not panel.computed:
        return PanelRun(panel.name, "drawing", 0.0)
    if panel.compute is None:
        return PanelRun(panel.name, "not implemented", 0.0)
    nc, png = os.path.join(out, panel.name + ".nc"), os.path.join(out, panel.name + ".png")
    if resume and _done(nc, png, quick):
        return PanelRun(panel.name, "resumed", 0.0, nc, png)
    t0 = time.perf_counter()
    key = (panel.data or panel.name, quick)
    if key not in memo:
        work = os.path.join(out, "work", key[0] + ("-quick" if quick else ""))
        os.makedirs(work, exist_ok=True)
        memo[key] = (panel.compute(quick, work), time.perf_counter() - t0)
    (data, groups), compute_s = memo[key]
    ds = data.copy()
    ds.attrs.update(
        panel=panel.name,
        figure=panel.figure,
        title=panel.title,
        quick=int(quick),
        epishell_jax_version=_version(),
        git_commit=_git_commit(),
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        compute_time_s=float(compute_s),  # of its data (shared data: the first panel's)
    )
    atomic_write(png, lambda tmp: panel.draw(ds, groups, tmp), suffix=".png.tmp")
    ds.attrs["wall_time_s"] = float(time.perf_counter() - t0)  # this panel in this run
    write_netcdf_atomic(ds, nc, groups=groups)
    return PanelRun(panel.name, "done", time.perf_counter() - t0, nc, png)


def _version() -> str:
    from .. import __version__

    return __version__


def reproduce(
    name: str, quick: bool = False, out: str | os.PathLike = "reproduce", resume: bool = False
) -> list[PanelRun]:
    """Reproduce a panel of the paper (`name`, e.g. "bending-c"; see `epishell reproduce
    --list`), or every computed panel (`name="all"`), with default settings.

    - `quick`: a coarse version (few la, short branches, few nodes) that runs in seconds
      to a minute a panel, for a first look and for the tests.
    - `out`: the folder of the panels' NetCDF and PNG files (created).
    - `resume`: skip panels whose files exist (for the same `quick`); long computations
      (shape diagrams) also resume from their checkpoints in `out/work`.

    **Returns:** one `PanelRun` a panel (name, status, wall time, paths). A panel that
    fails is reported with status "failed: ..." and the others still run.
    """
    table = panels()
    if not isinstance(name, str) or (name != "all" and name not in table):
        raise ValueError(
            f"name: unknown panel {name!r}; `epishell reproduce --list` lists "
            f"{len(table)} (e.g. {', '.join(list(table)[:3])}) or 'all'"
        )
    if not isinstance(quick, bool):
        raise ValueError(f"quick must be True or False, got {quick!r}")
    out = os.fspath(out)
    os.makedirs(out, exist_ok=True)
    todo = list(table.values()) if name == "all" else [table[name]]
    memo: dict = {}
    runs = []
    for panel in todo:
        if name == "all":
            print(f"[reproduce] {panel.name} ...", file=sys.stderr, flush=True)
        try:
            runs.append(_one(panel, quick, out, resume, memo))
        except Exception as e:  # noqa: BLE001 (one failed panel must not stop `all`)
            if name != "all":
                raise
            runs.append(PanelRun(panel.name, f"failed: {type(e).__name__}: {e}", 0.0))
    return runs


def format_table(runs: list[PanelRun]) -> str:
    """The table `epishell reproduce` prints: panel, status, wall time."""
    width = max([len(r.name) for r in runs] + [5])
    lines = [f"{'panel':<{width}}  {'status':<16}  wall s"]
    for r in runs:
        wall = f"{r.wall_s:.1f}" if r.status == "done" else "-"
        lines.append(f"{r.name:<{width}}  {r.status:<16}  {wall}")
    return "\n".join(lines)
