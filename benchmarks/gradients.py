"""Gradients of steady states against finite differences, and inverse-design wall times.

For a smooth zeta_c(s0) of N = 1, 8, 32 coefficients (profile="sigmoids", fixed volume),
the gradient of the pole distance with respect to the coefficients by `jax.grad`
(implicit function theorem, one reverse pass) and `jax.jacfwd` (N tangents), against
central finite differences (2N warm-started solves, h = 1e-4) in the same process: time and
agreement. Then the cost of one gradient against one warm solve of the same scene, and the
wall time of the three design problems of `notebooks/inverse_design.py`.

Compile time (first call) and run time (median of repeats) are reported apart.

    python benchmarks/gradients.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import runpy
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import epishell_jax as es

HERE = os.path.dirname(os.path.abspath(__file__))


def _timed(fn, repeats):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return out, first, statistics.median(ts)


def coefficients(N):
    mu = (np.arange(N) + 0.5) / N
    w = np.exp(-(mu**2) / 0.1)
    return 2.0 * w / w.sum()


def gradient_row(N, repeats):
    c0 = coefficients(N)
    scene = es.Scene(profile="sigmoids", coefficients=c0, zeta_c=4.0, volume="fixed")
    base = es.solve_steady(scene, rtol=1e-9, steps=64, max_steps_per_segment=64, throw=False)

    def pd(c):
        return es.solve_steady(
            scene.replace(coefficients=c),
            rtol=1e-9,
            guess=base,
            max_steps_per_segment=64,
            throw=False,
        ).pole_distance

    c = jnp.asarray(c0)
    _, t_solve_first, t_solve = _timed(lambda: pd(c0), repeats)
    g, t_grad_first, t_grad = _timed(lambda: jax.grad(pd)(c), repeats)
    jf, t_fwd_first, t_fwd = _timed(lambda: jax.jacfwd(pd)(c), repeats)
    h = 1e-4
    t0 = time.perf_counter()
    fd = np.empty(N)
    for j in range(N):
        e = np.zeros(N)
        e[j] = h
        fd[j] = (float(pd(c0 + e)) - float(pd(c0 - e))) / (2 * h)
    t_fd = time.perf_counter() - t0
    g = np.asarray(g)
    return dict(
        N=N,
        solve=t_solve,
        grad=t_grad,
        jacfwd=t_fwd,
        fd=t_fd,
        ratio=t_grad / t_solve,
        ratio_fwd=t_fwd / t_solve,
        err_fd=float(np.max(np.abs(g - fd)) / np.max(np.abs(fd))),
        err_fwd=float(np.max(np.abs(g - np.asarray(jf))) / np.max(np.abs(g))),
        compile_solve=t_solve_first,
        compile_grad=t_grad_first,
        compile_fwd=t_fwd_first,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="N = 1, 8 only; no design problems")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"jax {jax.__version__}, backend {jax.default_backend()}"
    )
    print(
        "\n## gradient of the pole distance w.r.t. N profile coefficients "
        "(16 x 64 mesh, warm solves)"
    )
    print(
        "| N | solve (s) | jax.grad (s) | grad / solve | jax.jacfwd (s) | jacfwd / solve "
        "| FD 2N solves (s) | FD / grad | max rel. diff grad-FD | grad-jacfwd "
        "| compile solve / grad / jacfwd (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for N in (1, 8) if args.quick else (1, 8, 32):
        r = gradient_row(N, args.repeats)
        print(
            f"| {N} | {r['solve']:.3f} | {r['grad']:.3f} | {r['ratio']:.2f} | "
            f"{r['jacfwd']:.3f} | {r['ratio_fwd']:.2f} | {r['fd']:.2f} | "
            f"{r['fd'] / r['grad']:.1f} | {r['err_fd']:.1e} | {r['err_fwd']:.1e} | "
            f"{r['compile_solve']:.0f} / {r['compile_grad']:.0f} / "
            f"{r['compile_fwd']:.0f} |",
            flush=True,
        )
    if args.quick:
        return
    print(
        "\n## design problems (notebooks/inverse_design.py, 30 iterations at most; wall "
        "time including compilation)"
    )
    os.environ.setdefault("EPISHELL_FIGURES", os.path.join(HERE, "figures"))
    os.environ["EPISHELL_DESIGN_STEPS"] = "30"
    ns = runpy.run_path(
        os.path.join(HERE, "..", "notebooks", "inverse_design.py"), run_name="__main__"
    )
    print("| problem | parameters | iterations | final loss | result | wall (s) |")
    print("|---|---|---|---|---|---|")
    rows = [
        (
            "1 tube length 6 (zeta_cn, nematic)",
            "res1",
            lambda r: (
                f"zeta_cn = {r.params[0]:.6f}, pole distance - 6 = "
                f"{float(r.state.pole_distance) - 6:.1e}"
            ),
        ),
        (
            "2 recover (la, zeta_c)",
            "res2",
            lambda r: f"errors {r.params[0] - 0.37:.1e}, {r.params[1] - 6.1:.1e}",
        ),
        (
            "3 smooth zeta_c(s0) for an invagination",
            "res3",
            lambda r: f"loss ratio {r.history['loss'][-1] / r.history['loss'][0]:.1e}",
        ),
    ]
    for (name, key, fmt), t in zip(rows, ns["timings"].values(), strict=True):
        r = ns[key]
        print(
            f"| {name} | {len(r.params)} | {len(r.history['loss']) - 1} | "
            f"{r.history['loss'][-1]:.1e} | {fmt(r)} | {t:.0f} |"
        )


if __name__ == "__main__":
    main()
