"""Throughput of a batched shape diagram against sequential scipy branches, same run.

    python benchmarks/diagram.py [--n-la 16] [--to 15] [--volume fixed] [--quick]

Isotropic bending, step profile: `es.phase_diagram` computes one branch per la as one
batched computation (first run: with compilation; second run: warm). The baseline
follows the same branches with scipy `solve_bvp`, warm-started from the previous point,
at exactly our accepted control values (natural-parameter steps, so only up to the
first fold: scipy has no arclength continuation). Throughput = accepted branch points
per second of wall time; the ratio compares the warm run to the baseline on the same
points. Also prints the peak memory of the process.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
# `--host-devices N`: N CPU devices (XLA_FLAGS, read when JAX starts), over which batches
# and diagrams shard their lanes: one core each
if "--host-devices" in sys.argv:
    _n = sys.argv[sys.argv.index("--host-devices") + 1]
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_n}"
    ).strip()
from scipy_baseline import solve_scipy  # noqa: E402

import epishell_jax as es  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-la", type=int, default=16)
    ap.add_argument("--to", type=float, default=15.0)
    ap.add_argument("--volume", default="fixed")
    ap.add_argument(
        "--max-steps", type=int, default=None, help="steps a lane (default: the package's)"
    )
    ap.add_argument("--quick", action="store_true", help="4 la, zeta_c to 6")
    ap.add_argument(
        "--rtol",
        type=float,
        default=1e-6,
        help="our error-estimate target (scipy runs at tol 1e-6)",
    )
    ap.add_argument(
        "--no-extrapolate",
        action="store_true",
        help="RK4 rows (the session 8 solver) instead of extrapolated ones",
    )
    ap.add_argument("--repeat", type=int, default=3, help="warm runs (the median counts)")
    ap.add_argument(
        "--host-devices",
        type=int,
        default=1,
        help="CPU devices to shard batches over (one core each)",
    )
    a = ap.parse_args()
    n_la, to = (4, 6.0) if a.quick else (a.n_la, a.to)
    la = np.round(np.linspace(0.05, 0.95, n_la), 4)
    scene = es.Scene(volume=a.volume)

    kw = dict(progress=False, rtol=a.rtol, extrapolate=not a.no_extrapolate)
    if a.max_steps is not None:
        kw["max_steps"] = a.max_steps
    t = time.perf_counter()
    d = es.phase_diagram(scene, "zeta_c", la, to, **kw)
    t_cold = time.perf_counter() - t
    warm = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        d = es.phase_diagram(scene, "zeta_c", la, to, **kw)
        warm.append(time.perf_counter() - t)
    t_warm = float(np.median(warm))
    rows = sum(len(b) for b in d.branches if b is not None)
    import jax

    print(
        f"phase_diagram: {n_la} la, zeta_c 0 -> {to}, {a.volume} volume, "
        f"{jax.device_count()} device(s), rtol {a.rtol:g}, "
        f"{'RK4' if a.no_extrapolate else 'extrapolated'} rows"
    )
    steps = sorted({int(m) for b in d.branches if b is not None for m in b.mesh_steps})
    print(
        f"  RK4 steps per segment used: {steps}; max error estimate "
        f"{max(float(np.max(b.error_estimate)) for b in d.branches if b is not None):.1e}"
    )
    print(
        f"  accepted points {rows}; cold {t_cold:.1f} s (compile {t_cold - t_warm:.1f} s), "
        f"warm {t_warm:.2f} s = {rows / t_warm:.2f} points/s (median of {a.repeat} runs: "
        f"{', '.join(f'{w:.2f}' for w in warm)} s)"
    )
    print(f"  stop reasons: {dict(zip(la.tolist(), d.stop_reasons, strict=True))}")
    for k in ("fold", "neck", "self_contact"):
        print(f"  {k} line: {np.round(d.line(k), 4).tolist()}")

    # baseline: the same points, scipy, sequential, up to each lane's first fold
    n_pts, t_sp, n_fail, dev = 0, 0.0, 0, []
    n_ours_same = 0
    for lv, br in zip(la, d.branches, strict=True):
        if br is None or len(br) == 0:
            continue
        c = np.asarray(br.control)
        stop = len(c)
        for i in range(1, len(c)):
            if c[i] <= c[i - 1]:
                stop = i
                break
        guess = None
        for i in range(stop):
            t = time.perf_counter()
            r = solve_scipy(
                la=float(lv), zeta_c=float(c[i]), volume=a.volume, tol=1e-6, guess=guess
            )
            t_sp += time.perf_counter() - t
            n_pts += 1
            if r["success"]:
                guess = r
                dev.append(abs(r["L"] - float(br.L[i])))
            else:
                n_fail += 1
        n_ours_same += stop
    print(
        f"scipy solve_bvp (tol 1e-6), sequential: {n_pts} points in {t_sp:.1f} s = "
        f"{n_pts / t_sp:.2f} points/s ({n_fail} failed)"
    )
    print(f"  max |L_scipy - L_ours| = {max(dev):.2e}")
    # accuracy of both against a tight reference (scipy at tol 1e-9) at the last point
    # of every lane: relative errors of L and P, max(|dv| / (1 + |v|))
    e_ours, e_sp = [], []
    for lv, br in zip(la, d.branches, strict=True):
        if br is None or len(br) == 0:
            continue
        c = float(br.control[-1])
        r6 = solve_scipy(la=float(lv), zeta_c=c, volume=a.volume, tol=1e-6)
        ref = solve_scipy(la=float(lv), zeta_c=c, volume=a.volume, tol=1e-9, guess=r6)
        rel = lambda v, w: abs(v - w) / (1 + abs(w))
        e_ours.append(max(rel(float(br.L[-1]), ref["L"]), rel(float(br.P[-1]), ref["P"])))
        e_sp.append(max(rel(r6["L"], ref["L"]), rel(r6["P"], ref["P"])))
    print(
        f"  error at each lane's last point against scipy tol 1e-9 (max over L, P, "
        f"relative): ours {max(e_ours):.1e}, scipy tol 1e-6 {max(e_sp):.1e}"
    )
    ours_rate = rows / t_warm
    print(
        f"throughput ratio (warm ours / scipy): {ours_rate / (n_pts / t_sp):.1f}x; "
        f"including compilation: {rows / t_cold / (n_pts / t_sp):.1f}x"
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory (RSS): {peak:.0f} MiB")


if __name__ == "__main__":
    main()
