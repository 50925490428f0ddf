"""What the panels share: results as (Dataset, groups), provenance attributes, and
saving a figure as PNG."""

from __future__ import annotations

import json

import xarray as xr

#: the Dask client the panels' shape diagrams send their lanes to (None: this process);
#: set in the child process of a `reproduce(client=)` task, from its scheduler's address
_CLIENT = [None]


def diagram_cluster():
    """`dict(client=...)` for a panel's `phase_diagram` when a cluster is in use, else {}."""
    return {} if _CLIENT[0] is None else {"client": _CLIENT[0]}


def diagrams_at_once(part, names) -> dict:
    """name -> part(name) for each of `names`. On a cluster all at once, a thread each:
    their chunks share the workers, so a worker is not left idle while one diagram's
    single lane or last chunks run alone; Dask starts tasks in the order they came, so
    the diagrams are started in the order of `names`. Without a cluster one after the
    other, in that order."""
    names = list(names)
    if _CLIENT[0] is None:
        return {n: part(n) for n in names}
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(names)) as pool:
        return dict(zip(names, pool.map(part, names), strict=True))


def use_cluster(client) -> None:
    _CLIENT[0] = client


def checkpoint_path(work: str, name: str, settings: dict) -> str:
    """A checkpoint file in `work` for one computation: named by a hash of its settings,
    so that a panel whose settings changed starts afresh instead of meeting another
    computation's checkpoint."""
    import hashlib

    key = hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()
    # on a cluster the checkpoint is a folder of chunks (`phase_diagram(client=)`)
    return f"{work}/{name}-{key[:12]}" + (".chunks" if _CLIENT[0] is not None else ".ckpt")


def with_provenance(ds: xr.Dataset, scenes, settings: dict, checks: dict | None = None):
    """Attach the panel's scenes, settings and (where the paper gives a number) the
    checks against it, as JSON attributes."""
    from .._io import scene_to_dict  # imports JAX (through Scene): not for `--list`

    ds.attrs["scenes"] = json.dumps([scene_to_dict(s) for s in scenes])
    ds.attrs["settings"] = json.dumps(settings)
    if checks is not None:
        ds.attrs["checks"] = json.dumps(checks)
    return ds


def diagram_data(d, scenes, settings: dict, checks: dict | None = None):
    """A `Diagram` as a panel's data: its dataset and its lanes as groups (so that
    `epishell_jax.load` reads the panel's NetCDF back as the Diagram)."""
    groups = {f"lane{i}": b.to_xarray() for i, b in enumerate(d.branches)}
    return with_provenance(d.to_xarray(), scenes, settings, checks), groups


def diagram_from(ds: xr.Dataset, groups: dict):
    from .._continuation.diagram import Diagram

    return Diagram.from_xarray(ds, groups)


def save_png(fig, path: str) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, format="png", dpi=130)
    plt.close(fig)
