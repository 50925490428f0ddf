"""Command line: `epishell steady ...` (typer)."""

from __future__ import annotations

import json
import sys
from typing import Annotated

import tomllib
import typer

app = typer.Typer(add_completion=False, pretty_exceptions_enable=False,
                  help="Mechanics of active epithelial shells.")

DEFAULT_SCENE = {"la": 0.3, "zeta_c": 4.0, "volume": "fixed"}


@app.callback()
def _main() -> None:
    """epishell_jax command line."""


def _scene_from(args: dict, scene_file: str | None):
    import epishell_jax as es

    fields: dict = {}
    if scene_file is not None:
        with open(scene_file, "rb") as f:
            data = tomllib.load(f)
        fields.update(data.get("scene", data))
    given = {k: v for k, v in args.items() if v is not None}
    if not fields and not given:
        fields = dict(DEFAULT_SCENE)
    fields.update(given)
    try:
        return es.Scene(**fields)
    except TypeError as e:
        raise typer.BadParameter(str(e)) from e


@app.command()
def steady(
    la: Annotated[float | None, typer.Option(help="active fraction la/L0 in (0, 1]")] = None,
    zeta: Annotated[float | None, typer.Option(help="isotropic tension jump")] = None,
    zeta_c: Annotated[float | None, typer.Option(help="isotropic bending jump")] = None,
    zeta_n: Annotated[float | None, typer.Option(help="nematic tension jump")] = None,
    zeta_cn: Annotated[float | None, typer.Option(help="nematic bending jump")] = None,
    zeta0: Annotated[float | None, typer.Option()] = None,
    zeta_c0: Annotated[float | None, typer.Option()] = None,
    zeta_n0: Annotated[float | None, typer.Option()] = None,
    zeta_cn0: Annotated[float | None, typer.Option()] = None,
    profile: Annotated[str | None, typer.Option(help="step | sigmoid | gaussian")] = None,
    width: Annotated[float | None, typer.Option(help="sigmoid width / L0")] = None,
    volume: Annotated[str | None, typer.Option(help="free | fixed")] = None,
    K: Annotated[float | None, typer.Option("--K", help="area modulus")] = None,
    lc: Annotated[float | None, typer.Option(help="nematic length")] = None,
    scene: Annotated[str | None, typer.Option("--scene", help="TOML scene file")] = None,
    rtol: Annotated[float, typer.Option(help="target error estimate")] = 1e-6,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the profiles")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of the meridian")] = None,
) -> None:
    """Solve one steady shape (default scene: isotropic bending, la = 0.3, zeta_c = 4,
    fixed volume)."""
    import epishell_jax as es

    args = dict(la=la, zeta=zeta, zeta_c=zeta_c, zeta_n=zeta_n, zeta_cn=zeta_cn, zeta0=zeta0,
                zeta_c0=zeta_c0, zeta_n0=zeta_n0, zeta_cn0=zeta_cn0, profile=profile,
                width=width, volume=volume, K=K, lc=lc)
    try:
        sc = _scene_from(args, scene)
        sol = es.solve_steady(sc, rtol=rtol, throw=False)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    summary = sol.summary()
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            typer.echo(f"{k:>16}: {v}")
    if out:
        from ._io import steady_to_xarray, write_netcdf_atomic

        write_netcdf_atomic(steady_to_xarray(sol), out)
    if plot:
        from ._plot import save_meridian

        save_meridian(sol, plot, title=_title(sc))
    if not sol.success:
        typer.echo(f"solver failed: {sol.message}", err=True)
        raise typer.Exit(1)


@app.command()
def evolve(
    la: Annotated[float | None, typer.Option(help="active fraction la/L0 in (0, 1]")] = None,
    zeta: Annotated[float | None, typer.Option(help="isotropic tension jump")] = None,
    zeta_c: Annotated[float | None, typer.Option(help="isotropic bending jump")] = None,
    zeta0: Annotated[float | None, typer.Option()] = None,
    zeta_c0: Annotated[float | None, typer.Option()] = None,
    profile: Annotated[str | None, typer.Option(help="sigmoid | gaussian | step (la=1)")
                       ] = None,
    width: Annotated[float | None, typer.Option(help="sigmoid width / L0")] = None,
    volume: Annotated[str | None, typer.Option(help="free | fixed")] = None,
    K: Annotated[float | None, typer.Option("--K", help="area modulus")] = None,
    scene: Annotated[str | None, typer.Option("--scene", help="TOML scene file")] = None,
    t_end: Annotated[float, typer.Option(help="final time (tau_a)")] = 1.0,
    tol_t: Annotated[float, typer.Option(help="step-doubling tolerance")] = 1e-4,
    save_every: Annotated[float | None, typer.Option(help="interval of saved states")
                          ] = None,
    nodes: Annotated[int, typer.Option(help="material nodes")] = 129,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the trajectory")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of snapshot panels")] = None,
    progress: Annotated[bool, typer.Option(help="progress bar")] = True,
) -> None:
    """Evolve a shell from the sphere (isotropic activities; default profile sigmoid)."""
    import epishell_jax as es

    args = dict(la=la, zeta=zeta, zeta_c=zeta_c, zeta0=zeta0, zeta_c0=zeta_c0,
                profile=profile, width=width, volume=volume, K=K)
    if profile is None and scene is None:
        args["profile"] = "sigmoid" if (la is None or la < 1) else "step"
    try:
        sc = _scene_from(args, scene)
        tr = es.evolve(sc, t_end=t_end, tol_t=tol_t, save_every=save_every, nodes=nodes,
                       progress=progress and not as_json)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    obs = {k: float(v[-1]) for k, v in tr.observables.items()}
    summary = {"stop_reason": tr.stop_reason, "t_stop": float(tr.t_stop),
               "steps": int(tr.steps), "rejected": int(tr.rejected), **obs}
    if as_json:
        typer.echo(json.dumps(summary))
    else:
        for k, v in summary.items():
            typer.echo(f"{k:>16}: {v}")
    if out:
        from ._trajectory_io import write_trajectory

        write_trajectory(tr, out)
    if plot:
        from ._trajectory_io import plot_snapshots

        plot_snapshots(tr, plot)
    if tr.stop_reason == "failed":
        raise typer.Exit(1)


def _title(sc) -> str:
    parts = [f"la={float(sc.la):g}"]
    for f in ("zeta", "zeta_c", "zeta_n", "zeta_cn"):
        v = float(getattr(sc, f))
        if v:
            parts.append(f"{f}={v:g}")
    parts.append(f"{sc.volume} volume")
    return ", ".join(parts)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
