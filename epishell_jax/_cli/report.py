"""What a command prints: a result's summary, and a usage error's one line and exit
status."""

from __future__ import annotations

import json

import typer


def echo_summary(summary: dict, as_json: bool) -> None:
    """A result's summary: one JSON line, or one aligned `key: value` line a field."""
    if as_json:
        typer.echo(json.dumps(summary))
        return
    width = max(len(k) for k in summary)
    for k, v in summary.items():
        typer.echo(f"{k:>{width}}: {v}")


def fail(e: Exception) -> typer.Exit:
    """A usage error: one line on stderr, exit status 2."""
    typer.echo(f"error: {e}", err=True)
    return typer.Exit(2)
