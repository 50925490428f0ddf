"""Throughput of stacked steady batches and of a diagram on whatever device JAX finds.

    python benchmarks/gpu.py [--lanes 64,256,1024,4096] [--diagram-lanes 64] [--quick]

For each batch size: a stacked batch of isotropic-bending scenes (fixed volume, la and
zeta_c spread over a grid) solved from the sphere at the defaults, its first call
(compile, or a load of the stored kernel) apart from the warm calls; throughput in
solves per second, and device memory (the accelerator's peak bytes in use where JAX
reports them, else the process's peak resident memory). Then a diagram of
`--diagram-lanes` lanes (rows per second, warm). The baseline is sequential scipy
`solve_bvp` solves at tol 1e-6 of the same scenes (on this machine's CPU, in the same
run, a sample of 16), in solves per second; every ratio is against it.

The CPU-only settings of the package (the XLA:CPU scheduler flag in XLA_FLAGS, host
devices from --xla_force_host_platform_device_count) act only on the CPU backend; on a
GPU the lanes of a batch are one vmapped computation on the device, sharded over the
GPUs when there are several.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from scipy_baseline import solve_scipy  # noqa: E402

import epishell_jax as es  # noqa: E402


def _cases(n: int) -> list[dict]:
    side = int(np.ceil(np.sqrt(n)))
    la = np.linspace(0.2, 0.8, side)
    zc = np.linspace(0.5, 4.0, side)
    grid = [(float(a), float(b)) for a in la for b in zc][:n]
    return [dict(la=a, zeta_c=b, volume="fixed") for a, b in grid]


def _memory(device) -> str:
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "peak_bytes_in_use" in stats:
        return f"device peak {stats['peak_bytes_in_use'] / 2**20:.0f} MiB"
    return f"process peak {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"


def main():
    import jax

    ap = argparse.ArgumentParser()
    ap.add_argument("--lanes", default="64,256,1024,4096")
    ap.add_argument("--diagram-lanes", type=int, default=64)
    ap.add_argument("--quick", action="store_true", help="64 and 256 lanes, a 16-lane diagram")
    a = ap.parse_args()
    sizes = [64, 256] if a.quick else [int(v) for v in a.lanes.split(",")]
    n_diagram = 16 if a.quick else a.diagram_lanes
    dev = jax.devices()[0]
    print(
        f"# device: {dev.platform} {dev.device_kind} x {jax.device_count()}, jax {jax.__version__}"
    )
    sample = _cases(16)
    t0 = time.perf_counter()
    for c in sample:
        solve_scipy(**c, tol=1e-6)
    scipy_rate = len(sample) / (time.perf_counter() - t0)
    print(f"sequential scipy (CPU, tol 1e-6): {scipy_rate:.2f} solves/s (16 scenes)")
    for n in sizes:
        stacked = es.stack_scenes([es.Scene(**c) for c in _cases(n)])
        t0 = time.perf_counter()
        sol = es.solve_steady(stacked)
        first = time.perf_counter() - t0
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            sol = es.solve_steady(stacked)
            jax.block_until_ready(sol.L)
            best = min(best, time.perf_counter() - t0)
        ok = int(np.sum(np.asarray(sol.success)))
        rate = n / best
        print(
            f"{n:>5} lanes: {best:.3f} s warm ({first:.1f} s first call), {rate:.0f} solves/s, "
            f"{ok}/{n} ok, mesh {sol.mesh.segments} x {sol.mesh.steps}, "
            f"{rate / scipy_rate:.0f}x scipy; {_memory(dev)}"
        )
    la = np.linspace(0.05, 0.95, n_diagram)
    run = lambda: es.phase_diagram(es.Scene(volume="fixed"), "zeta_c", la, 6.0, progress=False)
    t0 = time.perf_counter()
    run()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    d = run()
    t = time.perf_counter() - t0
    rows = sum(len(b) for b in d.branches)
    print(
        f"diagram, {n_diagram} lanes to zeta_c 6: {t:.2f} s warm ({first:.1f} s first), "
        f"{rows} rows, {rows / t:.0f} rows/s, {rows / t / scipy_rate:.0f}x scipy solves; "
        f"{_memory(dev)}"
    )


if __name__ == "__main__":
    main()
