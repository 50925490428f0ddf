"""Work-precision of `solve_steady` against scipy `solve_bvp` (same equations), same run.

    python benchmarks/steady.py [--quick] [--only work|batch|extremes|cold]

Prints, for one scene per active effect: the error against a tight reference versus the
wall time of a warm-started solve, for our solver at several meshes and for scipy at
several tolerances; compile times apart; then a 64-scene vmapped batch against 64
sequential scipy solves; then which stiff / extreme scenes converge.
"""

from __future__ import annotations

import argparse
import os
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
from epishell_jax._solver.sharding import lanes_mode  # noqa: E402

SCENES = {
    "tension": dict(la=0.3, zeta=20.0, volume="free"),
    "bending": dict(la=0.3, zeta_c=4.0, volume="fixed"),
    "nematic tension": dict(la=0.5, zeta_n=2.0, volume="fixed"),
    "nematic bending": dict(la=1.0, zeta_cn=-2.0, volume="free"),
}
ACT = ("zeta", "zeta_c", "zeta_n", "zeta_cn")


def _near(case, f=0.98):
    return {k: (v * f if k in ACT else v) for k, v in case.items()}


def _err(L, P, ref):
    return max(abs(L - ref["L"]) / ref["L"], abs(P - ref["P"]) / (1 + abs(ref["P"])))


def _best(fn, repeat=5):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def work_precision(quick: bool):
    rows = []
    for name, case in SCENES.items():
        # tight reference: our solver at 128 RK4 steps a segment, extrapolated (the RK4
        # solution's error estimate is printed; it bounds the extrapolated one's; scipy
        # at tol 1e-8 is in the table as the independent check)
        tight = es.solve_steady(
            es.Scene(**case), steps=128, max_steps_per_segment=128, rtol=1e-10, throw=False
        )
        ref = {"L": float(tight.L), "P": float(tight.P)}
        print(f"{name}: reference error estimate {float(tight.error_estimate):.1e}", flush=True)
        base_s = solve_scipy(**_near(case), tol=1e-6)
        sc = es.Scene(**case)
        # (segments, steps): 16 segments at 8 ... 64 steps, and a coarser 10 x 8 (the
        # loose-tolerance end; below 16 steps the isotropic kinds' pole grids stop short
        # of the interior step, and 10 x 8 is then inaccurate for bending: it shows)
        meshes = [(16, n) for n in ((8, 16) if quick else (8, 16, 32, 64))] + [(10, 8)]
        # the headline: defaults (rtol 1e-6 and the mesh it picks), warm-started from the
        # nearby default solution
        base_d = es.solve_steady(es.Scene(**_near(case)))
        run = lambda sc=sc, g=base_d: es.solve_steady(sc, guess=g)
        t0 = time.perf_counter()
        run()
        t_first = time.perf_counter() - t0
        t, sol = _best(run)
        rows.append(
            (
                name,
                f"jax defaults {sol.mesh.segments}x{sol.mesh.steps}",
                _err(float(sol.L), float(sol.P), ref),
                t,
                t_first - t,
                float(sol.error_estimate),
            )
        )
        for seg, steps in meshes:
            # the warm start is the nearby solution on the same mesh (as along a branch):
            # its own last Jacobian starts Newton's chord steps
            base_j = es.solve_steady(es.Scene(**_near(case)), segments=seg, steps=steps, rtol=1.0)
            for extrap in (True, False):
                run = lambda sc=sc, se=seg, st=steps, g=base_j, e=extrap: es.solve_steady(
                    sc, guess=g, segments=se, steps=st, rtol=1.0, extrapolate=e
                )
                t0 = time.perf_counter()
                run()  # compile (or cache)
                t_first = time.perf_counter() - t0
                t, sol = _best(run)
                label = (f"hand steps={steps}" if seg == 16 else f"hand {seg}x{steps}") + (
                    "" if extrap else " RK4"
                )
                rows.append(
                    (
                        name,
                        label,
                        _err(float(sol.L), float(sol.P), ref),
                        t,
                        t_first - t,
                        float(sol.error_estimate),
                    )
                )
        for tol in (1e-4, 1e-6) if quick else (1e-4, 1e-6, 1e-8):
            t, r = _best(
                lambda tol=tol, c=case, g=base_s: solve_scipy(
                    **c, tol=tol, guess=g, max_nodes=20000
                ),
                3,
            )
            rows.append(
                (name, f"scipy tol={tol:g}", _err(r["L"], r["P"], ref), t, 0.0, float("nan"))
            )
    print("\n## Work-precision (warm-started solves; error = max rel. error of L, P)")
    print(
        f"{'scene':<16} {'method':<18} {'error':>10} {'time [ms]':>10} "
        f"{'compile [s]':>11} {'estimate':>10}"
    )
    for r in rows:
        print(f"{r[0]:<16} {r[1]:<18} {r[2]:10.2e} {1e3 * r[3]:10.2f} {r[4]:11.1f} {r[5]:10.2e}")
    print(
        "\n## Speed-up (scipy time / our time): defaults, then the fastest row of any "
        "mesh at equal or better error"
    )
    for name in SCENES:
        ours = [r for r in rows if r[0] == name and r[1].startswith(("jax", "hand"))]
        theirs = [r for r in rows if r[0] == name and r[1].startswith("scipy")]
        d = next(o for o in ours if o[1].startswith("jax defaults"))
        for s in theirs:
            print(
                f"{name:<16} vs {s[1]:<16} ({s[2]:.1e}): defaults ({d[2]:.1e}) ratio "
                f"{s[3] / d[3]:6.1f}x{'' if d[2] <= s[2] else '  (less accurate)'}"
            )
        for s in theirs:
            cands = [o for o in ours if o[2] <= s[2]]
            if cands:
                o = min(cands, key=lambda o: o[3])
                print(
                    f"{name:<16} vs {s[1]:<16} ({s[2]:.1e}): {o[1]:<14} "
                    f"({o[2]:.1e}) ratio {s[3] / o[3]:6.1f}x"
                )


def _batch_row(label, scenes, scipy_cases, repeat=3, hand=()):
    """A stacked batch from the sphere at the default settings (the headline row), then
    at hand-picked meshes (marked), against sequential scipy solves at tol 1e-6; errors
    against the same batch at 128 RK4 steps (extrapolated)."""
    import jax

    B = len(scenes)
    stacked = es.stack_scenes(scenes)
    tight = es.solve_steady(stacked, steps=128, max_steps_per_segment=128, rtol=1e-8, throw=False)
    tight = [{"L": float(tight[i].L), "P": float(tight[i].P)} for i in range(B)]
    print(f"\n## Batch of {B} scenes from the sphere ({label}), {jax.device_count()} device(s)")
    t0 = time.perf_counter()
    refs = [solve_scipy(**c, tol=1e-6) for c in scipy_cases]
    t_s = time.perf_counter() - t0
    err_s = max(_err(refs[i]["L"], refs[i]["P"], tight[i]) for i in range(B))
    print(f"sequential scipy tol=1e-6: {t_s:.3f} s, max error {err_s:.1e}")
    for opts in ({}, *hand):
        run = lambda o=opts: es.solve_steady(stacked, **o)
        t0 = time.perf_counter()
        run()
        t_compile = time.perf_counter() - t0
        t_j, sols = _best(run, repeat)
        err = max(_err(float(sols[i].L), float(sols[i].P), tight[i]) for i in range(B))
        est = float(np.max(np.asarray(sols.error_estimate)))
        name = (
            "defaults (rtol 1e-6)"
            if not opts
            else f"hand-picked {opts['segments']} x {opts['steps']}, rtol 1"
        )
        print(
            f"jax ({lanes_mode()} lanes), {name}: {t_j:.3f} s "
            f"(first call incl. compile {t_compile:.1f} s), "
            f"mesh {sols.mesh.segments} x {sols.mesh.steps}, all ok: "
            f"{bool(np.all(np.asarray(sols.success)))}, max error {err:.1e} "
            f"(estimate {est:.1e}); throughput ratio {t_s / t_j:.1f}x"
        )


def batch(quick: bool):
    # 16 scenes of different la at default rtol (the newcomer batch)
    las = np.linspace(0.2, 0.8, 16)
    cases = [dict(la=float(la), zeta_c=1.0, volume="fixed") for la in las]
    _batch_row("bending, zeta_c = 1, la 0.2..0.8, fixed V", [es.Scene(**c) for c in cases], cases)
    B = 16 if quick else 64
    cases = [dict(la=0.3, zeta_c=float(z), volume="fixed") for z in np.linspace(0.5, 4.0, B)]
    # (segments, steps) picked by hand: extra rows, not the headline
    hand = ({"segments": 16, "steps": 8, "rtol": 1.0}, {"segments": 8, "steps": 16, "rtol": 1.0})
    _batch_row(
        f"bending, la = 0.3, zeta_c 0.5..4, fixed V, {B} lanes",
        [es.Scene(**c) for c in cases],
        cases,
        hand=hand,
    )


def extremes():
    print("\n## Stiff / extreme scenes (bending la=0.3 zeta_c=2 fixed V; nematic la=1 zeta_cn=-1)")
    for K in (10.0, 1e3, 1e5):
        s = es.solve_steady(es.Scene(la=0.3, zeta_c=2.0, volume="fixed", K=K), throw=False)
        print(
            f"K={K:g}: {s.message[:40]:<40} steps={s.mesh.steps} est={float(s.error_estimate):.1e}"
        )
    for lc in (0.02, 0.1, 0.6):
        s = es.solve_steady(es.Scene(la=1.0, zeta_cn=-1.0, lc=lc), throw=False)
        print(
            f"lc={lc:g}: {s.message[:40]:<40} segments={s.mesh.segments} steps={s.mesh.steps} "
            f"est={float(s.error_estimate):.1e}"
        )


_COLD = """
import time, sys
t0 = time.perf_counter()
import epishell_jax as es
t1 = time.perf_counter()
s = es.solve_steady(es.Scene(**{case!r}), **{opts!r})
t2 = time.perf_counter()
print(f"{{t1 - t0:.3f}} {{t2 - t1:.3f}} {{float(s.L)!r}}")
"""


def cold():
    """First solve in a fresh process, per scene kind: from an empty cache (compile), then
    from the cache, with the stored exported kernels (default) and with the persistent
    compilation cache only (EPISHELL_JAX_EXPORT=0, the behaviour before session 7)."""
    import subprocess
    import tempfile

    print("\n## First solve in a fresh process (import apart) [s]")
    print(
        "(`one kernel`: a solve on a fixed mesh, steps=16 and rtol=1, from an empty "
        "cache: the compile time of one solve kernel; the default solve's mesh refinement "
        "compiles a kernel for each mesh it tries)"
    )
    print(
        f"{'scene':<16} {'empty cache':>12} {'one kernel':>11} {'cache+export':>13} "
        f"{'cache only':>11} {'import':>7}"
    )
    for name, case in SCENES.items():
        code = _COLD.format(case=case, opts={})
        times = {}
        with tempfile.TemporaryDirectory() as d:
            for label, export in (("empty", "1"), ("export", "1"), ("empty0", "0"), ("jit", "0")):
                env = dict(os.environ, EPISHELL_JAX_CACHE=d, EPISHELL_JAX_EXPORT=export)
                r = subprocess.run(
                    [sys.executable, "-c", code],
                    env=env,
                    check=True,
                    capture_output=True,
                    text=True,
                )
                imp, first, L = r.stdout.split()
                times[label] = (float(imp), float(first), L)
        assert len({v[2] for v in times.values()}) == 1, times  # same L every way
        with tempfile.TemporaryDirectory() as d:
            env = dict(os.environ, EPISHELL_JAX_CACHE=d)
            r = subprocess.run(
                [sys.executable, "-c", _COLD.format(case=case, opts=dict(steps=16, rtol=1.0))],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            )
            one = float(r.stdout.split()[1])
        print(
            f"{name:<16} {times['empty'][1]:12.2f} {one:11.2f} {times['export'][1]:13.2f} "
            f"{times['jit'][1]:11.2f} {times['export'][0]:7.2f}"
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=("work", "batch", "extremes", "cold"))
    ap.add_argument(
        "--host-devices",
        type=int,
        default=1,
        help="CPU devices to shard batches over (one core each)",
    )
    a = ap.parse_args()
    parts = {
        "work": lambda: work_precision(a.quick),
        "batch": lambda: batch(a.quick),
        "extremes": extremes,
        "cold": cold,
    }
    for k, f in parts.items():
        if a.only in (None, k):
            f()
