"""A shape diagram on a local Dask cluster against one process, same run.

    python benchmarks/distributed.py [--n-la 32] [--workers 2] [--to 15] [--volume fixed]
                                     [--max-steps 200] [--quick]

Isotropic bending, step profile, la spread over (0, 1), defaults otherwise.
Rows:

- one process: `phase_diagram` as today (all lanes one vmapped batch), warm;
- the same lanes on the local cluster of `epishell diagram --workers N` (N processes, one
  thread and one core each), warm
  (each worker has compiled or loaded its kernel in a first, untimed run), for the
  default chunking (four chunks a worker), one chunk a worker ("naive": the lanes
  split in `workers` contiguous halves) and chunks of 1, 2 and 4 lanes;
- (extra) Dask's own LocalCluster, workers not pinned to cores;
- one process again with the default chunks run one after the other (the work a
  chunking saves: a vmapped chunk costs its slowest lane times its width);
- the task overhead per chunk (empty tasks, and a chunk's pickled size);
- the distribution of per-chunk wall times, and from it a model of a 100 x 100 diagram
  on 100 workers;
- peak memory of a fresh process computing one chunk, against lanes per chunk.

Ratios are against the one-process row of the same run.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import subprocess
import sys
import time

# this file's name is the Dask package's: take its folder off the import path first
sys.path = [p for p in sys.path if os.path.abspath(p or ".") != os.path.dirname(__file__)]

import numpy as np  # noqa: E402
from distributed import Client, LocalCluster  # noqa: E402

import epishell_jax as es  # noqa: E402
from epishell_jax._distributed.client import cluster as cluster_of  # noqa: E402

SETTINGS = {}  # volume and max_steps of the command line


def _diagram(la, to, **kw):
    return es.phase_diagram(
        es.Scene(volume=SETTINGS["volume"]),
        "zeta_c",
        la,
        to,
        progress=False,
        resume=False,
        max_steps=SETTINGS["max_steps"],
        **kw,
    )


def _rows(d) -> int:
    return sum(len(b) for b in d.branches)


def _max_diff(a, b) -> str:
    """How far two diagrams of the same lanes are apart: the largest difference of their
    event lines (fold, neck, self-contact; control values) and the lanes whose rows
    differ in number. (Where a chunk's lanes refine to another mesh than in the whole
    batch, their steps, and so their rows, are not the same: the lines compare.)"""
    diff = 0.0
    for k in ("fold", "neck", "self_contact"):
        x, y = a.line(k), b.line(k)
        both = np.isfinite(x) & np.isfinite(y)
        diff = max(diff, float(np.max(np.abs(x[both] - y[both]), initial=0.0)))
    rows = sum(len(x) != len(y) for x, y in zip(a.branches, b.branches, strict=True))
    return f"lines {diff:.1e}, {rows} lanes with other rows"


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


# the child's own peak (VmHWM starts afresh at exec; ru_maxrss would carry the parent's)
MEMORY_CHILD = """
import sys, numpy as np, epishell_jax as es
width = int(sys.argv[1]); to = float(sys.argv[2])
la = np.linspace(0.3, 0.45, width)
es.phase_diagram(es.Scene(volume="fixed"), "zeta_c", la, to, progress=False)
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0]
print(float(hwm.split()[1]) / 1024)
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-la", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--to", type=float, default=15.0)
    ap.add_argument("--volume", default="fixed")
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--quick", action="store_true", help="8 la, zeta_c to 6")
    a = ap.parse_args()
    SETTINGS.update(volume=a.volume, max_steps=a.max_steps)
    n_la, to = (8, 6.0) if a.quick else (a.n_la, a.to)
    la = np.linspace(0.05, 0.95, n_la)
    print(
        f"# {n_la}-lane diagram (isotropic bending, {a.volume} V, zeta_c to {to}, "
        f"max_steps {a.max_steps}), "
        f"{os.cpu_count()} cores, epishell_jax {es.__version__}"
    )
    _, t_cold = _timed(lambda: _diagram(la, to))
    one, t_one = _timed(lambda: _diagram(la, to))
    print(
        f"one process, one batch: {t_one:.2f} s warm ({t_cold:.2f} s first call), {_rows(one)} rows"
    )
    # Dask's own LocalCluster (workers unpinned): an extra row
    with (
        LocalCluster(
            n_workers=a.workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        _diagram(la, to, client=client)
        d, t = _timed(lambda: _diagram(la, to, client=client))
        print(
            f"(extra) Dask's LocalCluster, workers unpinned, default chunks: {t:.2f} s warm, "
            f"ratio {t_one / t:.2f}x"
        )
    # the local cluster of `epishell ... --workers N`: one core a worker
    with cluster_of(workers=a.workers) as client:
        # empty tasks: the scheduler's round trip per chunk
        client.submit(int, 0).result()
        t0 = time.perf_counter()
        client.gather(client.map(lambda i: i, range(200), pure=False))
        per_task = (time.perf_counter() - t0) / 200
        print(f"task overhead: {1e3 * per_task:.2f} ms per empty task (200 mapped)")
        plans = {
            "default (four chunks a worker)": None,
            f"naive ({a.workers} chunks, one a worker)": int(np.ceil(n_la / a.workers)),
            "chunks of 4": 4,
            "chunks of 2": 2,
            "chunks of 1": 1,
        }
        if a.quick:
            plans = dict(list(plans.items())[:2])
        for label, size in plans.items():
            _, t_first = _timed(lambda s=size: _diagram(la, to, client=client, chunk_size=s))
            d, t = _timed(lambda s=size: _diagram(la, to, client=client, chunk_size=s))
            walls = np.array([c["wall_s"] for c in d.chunks])
            print(
                f"{a.workers} workers, {label}: {len(d.chunks)} chunks of "
                f"{len(d.chunks[0]['lanes'])}, {t:.2f} s warm ({t_first:.2f} s first), "
                f"ratio {t_one / t:.2f}x, {_rows(d)} rows, against one batch: "
                f"{_max_diff(d, one)}; chunk wall s min/median/max "
                f"{walls.min():.2f}/{np.median(walls):.2f}/{walls.max():.2f}"
            )
            if size is None:
                default, t_default, t_first_default = d, t, t_first
    # the same default chunks in one process: what a chunking saves without a cluster
    size = len(default.chunks[0]["lanes"])
    _diagram(la, to, chunk_size=size)
    here, t_here = _timed(lambda: _diagram(la, to, chunk_size=size))
    print(
        f"one process, the default chunks one after the other: {t_here:.2f} s, "
        f"ratio {t_one / t_here:.2f}x; against the cluster: {_max_diff(here, default)}"
    )
    task = len(pickle.dumps((es.Scene(volume="fixed"),) * size))
    print(f"a chunk's task arguments: ~{task / 1024:.1f} KiB pickled")
    # a 100 x 100 diagram (10^4 lanes) on 100 one-core workers, from this run: chunks of
    # the default width drawn from the measured chunk wall times, handed out greedily
    # (Dask gives a free worker the next task); plus each worker's first call (its
    # kernel load) and the scheduler's serial overhead per task
    walls = np.array([c["wall_s"] for c in default.chunks])
    n_chunks = int(np.ceil(100 * 100 / size))
    costs = np.random.default_rng(0).choice(walls, size=n_chunks)
    free = np.full(100, t_first_default - t_default)  # kernel load, measured above
    for c in costs:
        free[np.argmin(free)] += c
    sched = n_chunks * per_task
    print(
        f"model, 100 x 100 diagram on 100 workers ({n_chunks} chunks of {size}): "
        f"{costs.sum():.0f} s of chunk time; makespan {free.max():.1f} s (ideal "
        f"{costs.sum() / 100:.1f} s + kernel load {t_first_default - t_default:.1f} s), "
        f"scheduler {sched:.1f} s serial; limits: the kernel load per worker and "
        f"{'the scheduler' if sched > free.max() else 'the chunk time per worker'}"
    )
    print("peak memory (fresh process, one chunk of n lanes):")
    for width in (1, 4, 16) if not a.quick else (1, 4):
        out = subprocess.run(
            [sys.executable, "-c", MEMORY_CHILD, str(width), str(min(to, 6.0))],
            capture_output=True,
            text=True,
            check=True,
        )
        print(f"  {width:>3} lanes: {float(out.stdout.split()[-1]):.0f} MiB")
    print(f"this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
