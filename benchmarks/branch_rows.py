"""Cost of a branch row at defaults against warm solves of the same shapes.

    python benchmarks/branch_rows.py [--quick]

For each branch of the issue "Fast and robust by default" (nematic bending, la = 0.5,
fixed volume, zeta_cn 0 -> 60 in at most 120 rows; nematic tension, la = 1, free volume,
zeta_n 0 -> 3, through its fold and back): the warm wall time per accepted row, and for
every 10th row a warm `solve_steady` of that row's scene from that row's state at the
same rtol (its mesh chosen by the error control: the cheapest that meets rtol). Prints
the distribution of (row cost) / (warm solve of that row's shape), and the meshes used.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import epishell_jax as es

BRANCHES = (
    (
        "nematic bending, la 0.5, fixed V, zeta_cn -> 60",
        es.Scene(la=0.5, volume="fixed"),
        "zeta_cn",
        60.0,
        dict(max_steps=120),
    ),
    (
        "nematic tension, la 1, free V, zeta_n -> 3 (fold and back)",
        es.Scene(la=1.0, volume="free"),
        "zeta_n",
        3.0,
        dict(max_steps=60),
    ),
)


def main(quick=False):
    for name, scene, param, to, kw in BRANCHES:
        if quick:
            kw = dict(kw, max_steps=kw["max_steps"] // 4)
        t0 = time.perf_counter()
        es.continue_branch(scene, param, to, **kw)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        br = es.continue_branch(scene, param, to, **kw)
        warm = time.perf_counter() - t0
        n = len(br)
        row = warm / n
        ratios, solves = [], []
        for i in range(0, n, 10):
            sc = scene.replace(**{param: float(br.control[i])})
            guess = br.state(i)
            es.solve_steady(sc, guess=guess)  # compile / load this mesh's kernel
            t0 = time.perf_counter()
            st = es.solve_steady(sc, guess=guess)
            w = time.perf_counter() - t0
            solves.append((i, w, st.mesh.steps, st.mesh.segments))
            ratios.append(row / w)
        r = np.asarray(ratios)
        meshes = sorted(
            {(int(a), int(b)) for a, b in zip(br.mesh_segments, br.mesh_steps, strict=True)}
        )
        print(
            f"{name}: {n} rows ({br.stop_reason}), cold {cold:.1f} s, warm {warm:.2f} s "
            f"= {1e3 * row:.1f} ms a row; meshes (segments x steps) along the branch "
            f"{meshes}"
        )
        print(
            f"  warm solves of rows {[s[0] for s in solves]}: "
            f"{[round(1e3 * s[1], 1) for s in solves]} ms on "
            f"{sorted({(int(s[3]), int(s[2])) for s in solves})}"
        )
        print(
            f"  row cost / warm solve: median {np.median(r):.2f}, min {r.min():.2f}, "
            f"max {r.max():.2f} (target <= ~3)",
            flush=True,
        )


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
