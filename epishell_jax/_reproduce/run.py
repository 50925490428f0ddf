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

import dataclasses
import datetime
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import xarray as xr

from .. import _ledger
from .._atomic import atomic_write
from .._distributed.client import check_client
from .._io import write_netcdf_atomic
from .common import use_cluster
from .registry import Panel, panels


@dataclass(frozen=True)
class PanelRun:
    """One line of `reproduce`'s table: `name`, `status` ("done", "resumed", "failed: ...",
    "not implemented", "drawing"), `wall_s` (this run's wall time, 0 when skipped), the
    paths of its files (None when not written), and `profile`: where the computation of
    its data went, seconds by kind (`_ledger`: compile, corrector, events, start,
    remesh, driver; `rest`: everything else, e.g. single solves and dynamics, or on a
    cluster the time spent waiting for the workers; the workers' own seconds are the
    `worker_` kinds, which may add up to more than the wall time), None when skipped."""

    name: str
    status: str
    wall_s: float
    netcdf: str | None = None
    png: str | None = None
    profile: dict | None = None


@functools.lru_cache(maxsize=1)
def _git_commit() -> str:
    """The commit of the checkout this package runs from, read once a process (at its
    first panel's start: the code it runs was imported then, and a commit made during a
    long panel must not be stamped on it)."""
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
    commit = _git_commit()
    key = (panel.data or panel.name, quick)
    if key not in memo:
        work = os.path.join(out, "work", key[0] + ("-quick" if quick else ""))
        os.makedirs(work, exist_ok=True)
        before = _ledger.snapshot()
        computed = panel.compute(quick, work)
        compute_s = time.perf_counter() - t0
        profile = _ledger.since(before)
        # the workers' seconds (`worker_` kinds) ran elsewhere: not part of this process's
        own = sum(v for k, v in profile.items() if not k.startswith(_ledger.WORKER))
        profile["rest"] = round(max(compute_s - own, 0.0), 1)
        memo[key] = (computed, compute_s, profile)
    (data, groups), compute_s, profile = memo[key]
    ds = data.copy()
    ds.attrs.update(
        panel=panel.name,
        figure=panel.figure,
        title=panel.title,
        quick=int(quick),
        epishell_jax_version=_version(),
        git_commit=commit,
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        compute_time_s=float(compute_s),  # of its data (shared data: the first panel's)
        compute_profile_s=json.dumps(profile),  # where compute_time_s went (`PanelRun`)
    )
    atomic_write(png, lambda tmp: panel.draw(ds, groups, tmp), suffix=".png.tmp")
    ds.attrs["wall_time_s"] = float(time.perf_counter() - t0)  # this panel in this run
    write_netcdf_atomic(ds, nc, groups=groups)
    return PanelRun(panel.name, "done", time.perf_counter() - t0, nc, png, profile)


def _version() -> str:
    from .. import __version__

    return __version__


def reproduce(
    name: str,
    quick: bool = False,
    out: str | os.PathLike = "reproduce",
    resume: bool = False,
    client=None,
) -> list[PanelRun]:
    """Reproduce a panel of the paper (`name`, e.g. "bending-c"; see `epishell reproduce
    --list`), or every computed panel (`name="all"`), with default settings.

    - `quick`: a coarse version (few la, short branches, few nodes) that runs in seconds
      to a minute a panel, for a first look and for the tests.
    - `out`: the folder of the panels' NetCDF and PNG files (created).
    - `resume`: skip panels whose files exist (for the same `quick`); long computations
      (shape diagrams) also resume from their checkpoints in `out/work`.

    **Returns:** one `PanelRun` a panel (name, status, wall time, paths). With `all`,
    each computation (the panels sharing its data) runs in a process of its own, and a
    panel that fails, or whose process dies, is reported with status "failed: ..." while
    the others still run; a single panel's failure raises.

    - `client`: a `dask.distributed.Client`: each computation (with `all`, each group of
      panels sharing its data) is a task, in a process of its own on a worker, whose
      shape diagrams send their lanes to the cluster in chunks (`phase_diagram(client=)`,
      checkpoints as chunk folders in `out/work`); the table is gathered in the paper's
      order. `out` must be a folder the workers can write (a shared file system). A lost
      worker's task is rerun by Dask.
    """
    table = panels()
    if not isinstance(name, str) or (name != "all" and name not in table):
        raise ValueError(
            f"name: unknown panel {name!r}; `epishell reproduce --list` lists "
            f"{len(table)} (e.g. {', '.join(list(table)[:3])}) or 'all'"
        )
    if not isinstance(quick, bool):
        raise ValueError(f"quick must be True or False, got {quick!r}")
    check_client(client)
    if client is not None and str(client.scheduler.address).startswith("inproc"):
        raise ValueError(
            "client: an in-process cluster (processes=False) cannot serve the panels' "
            "child processes; use worker processes"
        )
    out = os.path.abspath(os.fspath(out))  # the same folder for every worker
    os.makedirs(out, exist_ok=True)
    if client is not None:
        groups = _groups(table) if name == "all" else [[table[name]]]
        return _on_cluster(client, groups, quick, out, resume, raise_failed=name != "all")
    if name != "all":
        return [_one(table[name], quick, out, resume, {})]
    # `all`: each computation (the panels that share its data) in a fresh process, so
    # that one process does not accumulate the compiled kernels of every panel (a
    # single process ran out of memory mappings for LLVM's code after ~10 paper-scale
    # panels) and a crash costs only its panels
    runs = []
    for group in _groups(table):
        names = [p.name for p in group]
        print(f"[reproduce] {', '.join(names)} ...", file=sys.stderr, flush=True)
        if all(p.status != "ready" for p in group):
            runs += [_one(p, quick, out, resume, {}) for p in group]
            continue
        runs += _isolated(names, quick, out, resume)
    return runs


def _on_cluster(client, groups, quick, out, resume, raise_failed) -> list[PanelRun]:
    """Each group that computes something as a task (`_group_task` on a worker), at most
    as many at once as the cluster has threads (the tasks secede from their pools, so
    the scheduler alone would start them all), the others here; the table in the
    groups' order, progress on stderr."""
    from distributed import as_completed

    from .._distributed.client import slots

    done, todo, owner = {}, [], {}
    for k, group in enumerate(groups):
        names = [p.name for p in group]
        if all(p.status != "ready" for p in group):
            done[k] = [_one(p, quick, out, resume, {}) for p in group]
        else:
            todo.append((k, names))
    todo.reverse()

    def submit():
        k, names = todo.pop()
        fut = client.submit(_group_task, names, quick, out, resume, pure=False)
        owner[fut.key] = (k, names)
        return fut

    n_tasks = len(todo)
    pending = as_completed([submit() for _ in range(min(slots(client), len(todo)))])
    for n, fut in enumerate(pending, start=1):
        k, names = owner.pop(fut.key)
        try:
            done[k] = fut.result()
        except Exception as e:  # noqa: BLE001 (a worker lost too often: KilledWorker)
            done[k] = [PanelRun(p, f"failed: {type(e).__name__}: {e}", 0.0) for p in names]
        print(f"[reproduce] {n}/{n_tasks} computations: {', '.join(names)}", file=sys.stderr)
        if todo:
            pending.add(submit())
    runs = [r for k in range(len(groups)) for r in done[k]]
    bad = [r for r in runs if r.status.startswith("failed")]
    if raise_failed and bad:
        raise RuntimeError(f"reproduce {bad[0].name}: {bad[0].status}")
    return runs


def _group_task(names, quick, out, resume) -> list[PanelRun]:
    """A group of panels as a Dask task: `_isolated` on the worker, its child process
    connected to the scheduler (at the address this worker uses), so that its shape
    diagrams send their lanes out in chunks. The task secedes from the worker's thread
    pool first: it only waits for its child, and the slot goes to the chunks (else two
    such tasks on two slots would wait for chunks that never get a slot)."""
    from distributed import get_worker, secede

    address = get_worker().scheduler.address
    secede()
    return _isolated(names, quick, out, resume, scheduler=address)


def _groups(table: dict) -> list[list[Panel]]:
    """The panels in the paper's order, those sharing a computation together."""
    groups: dict = {}
    for p in table.values():
        groups.setdefault(p.data or p.name, []).append(p)
    return list(groups.values())


def _isolated(
    names: list[str], quick: bool, out: str, resume: bool, scheduler: str | None = None
) -> list[PanelRun]:
    """Run `names` (one data group) in a child process; its table comes back as JSON.
    `scheduler`: the address of a Dask scheduler the child's diagrams send lanes to."""
    fd, result = tempfile.mkstemp(suffix=".json", dir=out)
    os.close(fd)
    cmd = [sys.executable, "-m", "epishell_jax._reproduce.run", result, out, str(int(quick))]
    cmd += [str(int(resume)), scheduler or "-", *names]
    try:
        code = subprocess.run(cmd).returncode
        with open(result) as f:
            got = json.load(f) if os.path.getsize(result) else []
    finally:
        os.remove(result)
    runs = [PanelRun(**r) for r in got]
    done = {r.name for r in runs}
    why = f"failed: the worker process exited with code {code}"
    return runs + [PanelRun(n, why, 0.0) for n in names if n not in done]


def _child(result: str, out: str, quick: bool, resume: bool, scheduler, names) -> None:
    """The child process of `_isolated`: the group's panels with one shared memo (the
    diagrams on the cluster of `scheduler` when it is not "-")."""
    table, memo, runs = panels(), {}, []
    if scheduler != "-":
        from distributed import Client

        try:
            use_cluster(Client(scheduler, timeout=30))
        except (OSError, TimeoutError) as e:  # every panel of the group, reported
            runs = [PanelRun(n, f"failed: scheduler {scheduler}: {e}", 0.0) for n in names]
            with open(result, "w") as f:
                json.dump([dataclasses.asdict(r) for r in runs], f)
            return
    for n in names:
        try:
            runs.append(_one(table[n], quick, out, resume, memo))
        except Exception as e:  # noqa: BLE001 (reported in the table, the others go on)
            runs.append(PanelRun(n, f"failed: {type(e).__name__}: {e}", 0.0))
        with open(result, "w") as f:  # after every panel: a crash keeps what was done
            json.dump([dataclasses.asdict(r) for r in runs], f)


def format_table(runs: list[PanelRun]) -> str:
    """The table `epishell reproduce` prints: panel, status, wall time, and where the
    computation of its data went (its largest kinds, seconds)."""
    width = max([len(r.name) for r in runs] + [5])
    lines = [f"{'panel':<{width}}  {'status':<16}  {'wall s':>8}  where (s)"]
    for r in runs:
        wall = f"{r.wall_s:.1f}" if r.status == "done" else "-"
        where = ""
        if r.profile:
            top = sorted(r.profile.items(), key=lambda kv: -kv[1])[:4]
            where = ", ".join(f"{k} {v:g}" for k, v in top if v > 0)
        lines.append(f"{r.name:<{width}}  {r.status:<16}  {wall:>8}  {where}".rstrip())
    return "\n".join(lines)


if __name__ == "__main__":  # the child process of `_isolated`
    a = sys.argv
    _child(a[1], a[2], bool(int(a[3])), bool(int(a[4])), a[5], a[6:])
