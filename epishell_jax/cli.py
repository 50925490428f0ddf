"""Command line: `epishell steady ...` (typer)."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from ._cli.continuation_flags import continuation_kwargs, parse_floats, parse_la
from ._cli.report import echo_summary, fail
from ._cli.scene_flags import DEFAULT_SCENE, scene_from, scene_options, title

# the defaults of `evolve` (a dataclass of plain numbers: importing it loads no JAX)
from ._distributed.client import SCHEDULER_HELP, WORKERS_HELP, cluster
from ._dynamics.options import EvolveOptions
from ._reproduce.command import reproduce_command

_EVOLVE = EvolveOptions()
#: ContinuationOptions().max_steps (that module loads JAX; a test keeps them equal)
BRANCH_MAX_STEPS = 400

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    help="Mechanics of active epithelial shells.",
)


@app.callback()
def _main() -> None:
    """epishell_jax command line."""


@app.command()
@scene_options
def steady(
    scene_args: dict,
    scene_file: str | None,
    rtol: Annotated[float, typer.Option(help="target error estimate")] = 1e-6,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the state")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of the meridian")] = None,
) -> None:
    """Solve one steady shape (default scene: isotropic bending, la = 0.3, zeta_c = 4,
    fixed volume)."""
    import epishell_jax as es

    try:
        sc = scene_from(scene_args, scene_file)
        sol = es.solve_steady(sc, rtol=rtol, throw=False)
    except ValueError as e:
        raise fail(e) from e
    echo_summary(sol.summary(), as_json)
    if out:
        sol.to_netcdf(out)
    if plot:
        es.plot.save_meridian(sol, plot, title=title(sc))
    if not sol.success:
        typer.echo(f"solver failed: {sol.message}", err=True)
        raise typer.Exit(1)


@app.command()
@scene_options
def stability(
    scene_args: dict,
    scene_file: str | None,
    n: Annotated[int, typer.Option(help="terms of each displacement series")] = 32,
    nodes: Annotated[int, typer.Option(help="the dynamics' nodes")] = 129,
    rtol: Annotated[float, typer.Option(help="target error estimate of the steady shape")] = 1e-6,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the spectrum")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of the leading modes")] = None,
) -> None:
    """The growth rates of the axisymmetric perturbations of one steady shape (default
    scene: isotropic bending with a sigmoid profile, la = 0.3, zeta_c = 4, fixed volume)."""
    import epishell_jax as es
    from epishell_jax._stability.spectrum import check_resolution

    try:
        check_resolution(n, nodes)  # before the solve compiles anything
        sc = scene_from(scene_args, scene_file, default={**DEFAULT_SCENE, "profile": "sigmoid"})
        sol = es.solve_steady(sc, rtol=rtol, throw=False)
        if not sol.success:
            typer.echo(f"solver failed: {sol.message}", err=True)
            raise typer.Exit(1)
        spec = es.stability(sol, n=n, nodes=nodes)
    except ValueError as e:
        raise fail(e) from e
    echo_summary(spec.summary(), as_json)
    if out:
        spec.to_netcdf(out)
    if plot:
        es.plot.save(spec.plot(), plot)


@app.command()
@scene_options
def branch(
    scene_args: dict,
    scene_file: str | None,
    param: Annotated[
        str,
        typer.Option(
            help="control parameter: zeta, zeta_c, zeta_n, zeta_cn (or a background), K, lc"
        ),
    ] = "zeta_c",
    to: Annotated[float, typer.Option(help="end value of the control parameter")] = 15.0,
    ds: Annotated[float, typer.Option(help="initial step (arclength)")] = 0.2,
    ds_min: Annotated[float, typer.Option(help="smallest step")] = 1e-5,
    ds_max: Annotated[float, typer.Option(help="largest step")] = 1.0,
    max_steps: Annotated[int, typer.Option(help="most accepted steps")] = BRANCH_MAX_STEPS,
    neck_stop: Annotated[float, typer.Option(help="neck radius that ends the branch")] = 1e-3,
    rtol: Annotated[float, typer.Option(help="target error estimate")] = 1e-6,
    max_folds: Annotated[
        int | None, typer.Option(help="end a branch at its n-th fold (default: no limit)")
    ] = None,
    stability: Annotated[
        bool, typer.Option("--stability", help="the linear stability of every row")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the branch")] = None,
    plot: Annotated[
        str | None, typer.Option(help="PNG: the branch in the (control, V) and (control, P) planes")
    ] = None,
) -> None:
    """Follow a solution branch from the sphere (through folds) until an event or `to`."""
    import epishell_jax as es

    try:
        sc = scene_from(scene_args, scene_file, default={"la": 0.3, "volume": "fixed"})
        br = es.continue_branch(
            sc,
            param,
            to,
            progress=True,
            throw=False,
            stability=stability,
            **continuation_kwargs(ds, ds_min, ds_max, max_steps, neck_stop, rtol, max_folds),
        )
    except ValueError as e:
        raise fail(e) from e
    if len(br) == 0:
        typer.echo(f"no point of the branch converged ({br.stop_reason})", err=True)
        raise typer.Exit(1)
    echo_summary(br.summary(), as_json)
    if out:
        br.to_netcdf(out)
    if plot:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(9, 4))
        es.plot.branches([br], "volume", ax=axes[0])
        es.plot.branches([br], "P", ax=axes[1])
        es.plot.save(axes[0], plot)


@app.command(name="fold-line")
@scene_options
def fold_line(
    scene_args: dict,
    scene_file: str | None,
    param: Annotated[str, typer.Option(help="control parameter of the branch")] = "zeta_c",
    to: Annotated[float, typer.Option(help="end value of the branch that finds the fold")] = 40.0,
    fold: Annotated[int, typer.Option(help="which fold of the branch (0: the first)")] = 0,
    along: Annotated[str, typer.Option(help="the second parameter (a Scene field)")] = "la",
    along_to: Annotated[
        str,
        typer.Option(
            help="end value of the second parameter; comma-separated values give one "
            "line each from the same fold, computed concurrently (e.g. 0.4,0.7)"
        ),
    ] = "0.6",
    max_steps: Annotated[int, typer.Option(help="most points of the fold line")] = 200,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the fold line")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of the fold line")] = None,
) -> None:
    """Continue a fold of a branch in a second parameter (default: the first fold of the
    free-volume isotropic bending branch at la = 0.5, along la to 0.6). Several end
    values: a line to each (a list of summaries; the NetCDF has one group a line, and
    the plot draws them all)."""
    import epishell_jax as es
    from epishell_jax._continuation.fold_line import check_along

    try:
        sc = scene_from(scene_args, scene_file, default={"la": 0.5, "volume": "free"})
        if isinstance(fold, bool) or fold < 0:
            raise ValueError(f"--fold must be >= 0, got {fold}")
        ends = parse_floats("--along-to", along_to)
        for end in ends:
            check_along(sc, param, along, end)  # before the branch compiles anything
        br = es.continue_branch(sc, param, to, max_folds=fold + 1, progress=True, throw=False)
        if len(br.folds) <= fold:
            typer.echo(
                f"the branch has {len(br.folds)} folds up to {param} = {to} ({br.stop_reason})",
                err=True,
            )
            raise typer.Exit(1)
        lines = es.fold_line(br, fold, along, ends, max_steps=max_steps, progress=True, throw=False)
    except ValueError as e:
        raise fail(e) from e
    if len(lines) == 1:
        echo_summary(lines[0].summary(), as_json)
        if out:
            lines[0].to_netcdf(out)
    else:
        import json

        import xarray as xr

        summaries = [fl.summary() for fl in lines]
        if as_json:
            typer.echo(json.dumps(summaries))
        else:
            for i, summary in enumerate(summaries):
                typer.echo(f"line {i} (to {along} = {ends[i]:g}):")
                echo_summary(summary, False)
        if out:
            from epishell_jax._io import write_netcdf_atomic

            groups = {f"line{i}": fl.to_xarray() for i, fl in enumerate(lines)}
            write_netcdf_atomic(xr.Dataset(), out, groups=groups)
    if plot:
        es.plot.save(es.plot.fold_lines(lines), plot)
    if any(fl.stop_reason == "newton_failed" for fl in lines):
        raise typer.Exit(1)


@app.command()
@scene_options
def diagram(
    scene_args: dict,
    scene_file: str | None,
    param: Annotated[str, typer.Option(help="control parameter (as for branch)")] = "zeta_c",
    to: Annotated[float, typer.Option(help="end value of the control parameter")] = 15.0,
    la_values: Annotated[
        str | None,
        typer.Option(
            "--la-values", help="comma-separated la values (else --la-min/--la-max/--n-la)"
        ),
    ] = None,
    la_min: Annotated[float, typer.Option(help="smallest la")] = 0.05,
    la_max: Annotated[float, typer.Option(help="largest la")] = 0.95,
    n_la: Annotated[int, typer.Option(help="number of la values")] = 16,
    ds: Annotated[float, typer.Option(help="initial step (arclength)")] = 0.2,
    ds_min: Annotated[float, typer.Option(help="smallest step")] = 1e-5,
    ds_max: Annotated[float, typer.Option(help="largest step")] = 1.0,
    max_steps: Annotated[int, typer.Option(help="most accepted steps per lane")] = BRANCH_MAX_STEPS,
    neck_stop: Annotated[float, typer.Option(help="neck radius that ends a branch")] = 1e-3,
    rtol: Annotated[float, typer.Option(help="target error estimate")] = 1e-6,
    max_folds: Annotated[
        int | None, typer.Option(help="end a branch at its n-th fold (default: no limit)")
    ] = None,
    checkpoint: Annotated[
        str | None, typer.Option(help="checkpoint file (a folder of chunks on a cluster)")
    ] = None,
    resume: Annotated[bool, typer.Option(help="continue an existing checkpoint")] = True,
    stability: Annotated[
        bool,
        typer.Option("--stability", help="the linear stability of every row (shaded if stable)"),
    ] = False,
    scheduler: Annotated[str | None, typer.Option(help=SCHEDULER_HELP)] = None,
    workers: Annotated[int | None, typer.Option(help=WORKERS_HELP)] = None,
    chunk_size: Annotated[
        int | None, typer.Option(help="lanes per chunk (default: four chunks a worker, <= 16)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the diagram")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of the shape diagram")] = None,
) -> None:
    """A shape diagram: one branch per la, all lanes as one batched computation."""
    import epishell_jax as es

    if scene_args.get("la") is not None:
        typer.echo(
            "error: la is set per lane; use --la-values or --la-min/--la-max/--n-la", err=True
        )
        raise typer.Exit(2)
    try:
        sc = scene_from(scene_args, scene_file, default={"volume": "fixed"})
        la = parse_la(la_values, la_min, la_max, n_la)
        with cluster(scheduler, workers) as client:
            d = es.phase_diagram(
                sc,
                param,
                la,
                to,
                checkpoint=checkpoint,
                resume=resume,
                progress=True,
                stability=stability,
                client=client,
                chunk_size=chunk_size,
                **continuation_kwargs(ds, ds_min, ds_max, max_steps, neck_stop, rtol, max_folds),
            )
    except ValueError as e:
        raise fail(e) from e
    summary = {
        "param": param,
        "la": [float(v) for v in d.la],
        "stop_reason": d.stop_reasons,
        **{
            f"{k}_line": [None if v != v else float(v) for v in d.line(k)]
            for k in ("fold", "neck", "self_contact")
        },
    }
    if stability:
        summary["unstable_rows"] = [
            None if b.n_unstable is None else int((b.n_unstable > 0).sum()) for b in d.branches
        ]
    echo_summary(summary, as_json)
    if out:
        d.to_netcdf(out)
    if plot:
        es.plot.save(es.plot.diagram(d), plot)


@app.command()
@scene_options
def evolve(
    scene_args: dict,
    scene_file: str | None,
    t_end: Annotated[float, typer.Option(help="final time (tau_a)")] = 1.0,
    scheme: Annotated[
        str,
        typer.Option(help="time stepping: rkc (Runge-Kutta-Chebyshev) or doubling (Euler pair)"),
    ] = _EVOLVE.scheme,
    tol_t: Annotated[float, typer.Option(help="tolerance on the step error eps_t")] = _EVOLVE.tol_t,
    save_every: Annotated[float | None, typer.Option(help="interval of saved states")] = None,
    nodes: Annotated[int, typer.Option(help="number of nodes")] = _EVOLVE.nodes,
    remesh: Annotated[
        float,
        typer.Option(
            help="redistribute the nodes when an interval's share exceeds this factor "
            "(0: material nodes only)"
        ),
    ] = _EVOLVE.remesh,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    out: Annotated[str | None, typer.Option(help="NetCDF file of the trajectory")] = None,
    plot: Annotated[str | None, typer.Option(help="PNG of snapshot panels")] = None,
    movie: Annotated[str | None, typer.Option(help="animated GIF of the saved states")] = None,
    progress: Annotated[bool, typer.Option(help="progress bar")] = True,
) -> None:
    """Evolve a shell from the sphere (default profile sigmoid)."""
    import epishell_jax as es

    if movie is not None and not movie.lower().endswith(".gif"):
        typer.echo(f"error: --movie must end in .gif, got {movie!r}", err=True)
        raise typer.Exit(2)
    la = scene_args["la"]
    if scene_args["profile"] is None and scene_file is None:
        scene_args["profile"] = "sigmoid" if (la is None or la < 1) else "step"
    try:
        sc = scene_from(scene_args, scene_file)
        tr = es.evolve(
            sc,
            t_end=t_end,
            scheme=scheme,
            tol_t=tol_t,
            save_every=save_every,
            nodes=nodes,
            remesh=None if remesh == 0 else remesh,
            progress=progress and not as_json,
        )
    except ValueError as e:
        raise fail(e) from e
    echo_summary(tr.summary(), as_json)
    if out:
        tr.to_netcdf(out)
    if plot:
        es.plot.snapshots(tr, plot)
    if movie:
        es.plot.movie(tr, movie)
    if tr.stop_reason == "failed":
        raise typer.Exit(1)


app.command(name="reproduce")(reproduce_command)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
