"""`load`: any result file of the package read back (the inverse of `to_netcdf`)."""

from __future__ import annotations

import os

from ._continuation.branch import Branch
from ._continuation.diagram import Diagram
from ._continuation.fold_line_result import FoldLine
from ._design.result import DesignResult
from ._dynamics.trajectory import Trajectory
from ._io import TYPE_ATTR, group_names, read_netcdf
from ._stability.spectrum import Spectrum
from ._steady.state import SteadyState

_PLAIN = {
    "SteadyState": SteadyState,
    "Branch": Branch,
    "FoldLine": FoldLine,
    "Trajectory": Trajectory,
    "Spectrum": Spectrum,
}
_WITH_GROUPS = {"Diagram": Diagram, "DesignResult": DesignResult}


def load(path: str | os.PathLike):
    """Read a `SteadyState`, `Branch`, `Diagram`, `FoldLine`, `Trajectory`, `Spectrum` or
    `DesignResult` written by its `to_netcdf(path)`. Arrays come back bit for bit; a
    loaded `SteadyState` warm-starts `solve_steady` as the original does.

    Raises `ValueError` naming `path` if the file is missing or holds no such result."""
    if not os.path.isfile(path):
        raise ValueError(f"path: no such file: {os.fspath(path)!r}")
    ds = read_netcdf(path)
    kind = ds.attrs.get(TYPE_ATTR)
    if kind in _PLAIN:
        return _PLAIN[kind].from_xarray(ds)
    if kind in _WITH_GROUPS:
        groups = {g: read_netcdf(path, group=g) for g in group_names(path)}
        return _WITH_GROUPS[kind].from_xarray(ds, groups)
    raise ValueError(f"path: {os.fspath(path)!r} holds no epishell_jax result ({kind=})")
