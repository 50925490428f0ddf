"""`epishell reproduce`: the command line of `reproduce` (registered by `cli`); it
answers `--list` without importing JAX."""

from __future__ import annotations

from typing import Annotated

import typer

from .._distributed.client import SCHEDULER_HELP, WORKERS_HELP, cluster


def reproduce_command(
    name: Annotated[
        str | None, typer.Argument(help="panel (e.g. bending-c), or 'all'; see --list")
    ] = None,
    list_panels: Annotated[bool, typer.Option("--list", help="list the panels and exit")] = False,
    quick: Annotated[bool, typer.Option(help="a coarse version of each panel")] = False,
    out: Annotated[str, typer.Option(help="folder of the NetCDF and PNG files")] = "reproduce",
    resume: Annotated[bool, typer.Option(help="skip panels whose files exist")] = False,
    scheduler: Annotated[str | None, typer.Option(help=SCHEDULER_HELP)] = None,
    workers: Annotated[int | None, typer.Option(help=WORKERS_HELP)] = None,
) -> None:
    """Regenerate a figure panel of the paper (NetCDF + PNG in --out), or all of them."""
    from .registry import panels

    table = panels()
    if list_panels:
        width = max(len(k) for k in table)
        for p in table.values():
            typer.echo(f"{p.name:<{width}}  {p.status:<15}  {p.title}")
        return
    if name is None:
        typer.echo("error: name a panel (see `epishell reproduce --list`) or 'all'", err=True)
        raise typer.Exit(2)
    import epishell_jax as es

    from .run import format_table

    try:
        with cluster(scheduler, workers) as client:
            runs = es.reproduce(name, quick=quick, out=out, resume=resume, client=client)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    typer.echo(format_table(runs))
    if any(r.status.startswith("failed") for r in runs):
        raise typer.Exit(1)
