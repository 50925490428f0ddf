"""The continuation options and la values that `branch` and `diagram` share."""

from __future__ import annotations

import typer


def continuation_kwargs(ds, ds_min, ds_max, max_steps, neck_stop, rtol, max_folds=None):
    """The keywords of `continue_branch` / `phase_diagram` from their flags."""
    return dict(
        ds=ds,
        ds_min=ds_min,
        ds_max=ds_max,
        max_steps=max_steps,
        neck_stop=neck_stop,
        rtol=rtol,
        max_folds=max_folds,
    )


def parse_floats(flag: str, text: str) -> list[float]:
    """Comma-separated numbers (at least one), or a ValueError naming the flag."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values:
        raise ValueError(f"{flag} must be one number or comma-separated numbers, got {text!r}")
    return values


def parse_la(la: str | None, la_min: float, la_max: float, n_la: int):
    """The la values of a diagram: `--la-values` (comma-separated), else `n_la` evenly
    spaced from `la_min` to `la_max`."""
    if la is not None:
        try:
            return [float(v) for v in la.split(",") if v.strip()]
        except ValueError as e:
            raise typer.BadParameter(f"--la must be comma-separated numbers: {la}") from e
    import numpy as np

    return list(np.linspace(la_min, la_max, n_la))
