"""Cost of a branch row at defaults against warm solves of the same shapes.

    python benchmarks/branch_rows.py [--quick]

For each branch of the issue "Fast and robust by default" (nematic bending, la = 0.5,
fixed volume, zeta_cn 0 -> 60 in at most 120 rows; nematic tension, la = 1, free volume,
zeta_n 0 -> 3, through its fold and back): the warm wall time per accepted row, and for
every 10th row two warm `solve_steady` calls of that row's scene at the same rtol (each
mesh chosen by the error control: the cheapest that meets rtol):

- from the previous row's state: one step of a warm-started walk in the control (what
  a user without continuation does; the issue's "walk");
- from the row's own state: the floor (Newton starts at the solution).

A row's cost is its own: the wall time from the previous accepted row to it (its
attempts, rejected ones and event searches included), stamped by `continue_branch`'s
`callback` after every iteration. The branch's mean row cost against the walk is
printed too (the measure before: it sets a costly row near a neck against the cheap
rows' average). Prints the
distribution of (row cost) / (warm solve) for each, and the meshes used.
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


def _stamped_branch(scene, param, to, kw):
    """The warm branch and each row's own cost: the wall time from the previous
    accepted row to this one (its attempts, rejected ones and event searches included),
    stamped by `continue_branch`'s callback after every iteration."""
    stamps = []
    t0 = time.perf_counter()
    br = es.continue_branch(
        scene,
        param,
        to,
        callback=lambda drv: stamps.append((time.perf_counter(), len(drv.lanes[0].rows))),
        **kw,
    )
    warm = time.perf_counter() - t0
    first = {}  # rows -> the first time the driver had that many
    for t, rows in stamps:
        first.setdefault(rows, t)
    reached = [t0] + [first.get(k, np.nan) for k in range(1, len(br) + 1)]
    # row i (0-based) was accepted between reaching i and i + 1 rows
    own = np.diff(np.fmin.accumulate(np.asarray(reached)[::-1])[::-1])
    return br, warm, own


def main(quick=False):
    for name, scene, param, to, kw in BRANCHES:
        if quick:
            kw = dict(kw, max_steps=kw["max_steps"] // 4)
        t0 = time.perf_counter()
        es.continue_branch(scene, param, to, **kw)
        cold = time.perf_counter() - t0
        br, warm, own = _stamped_branch(scene, param, to, kw)
        n = len(br)
        row = warm / n
        ratios, walk_ratios, solves, means = [], [], [], []
        for i in range(1, n, 10):
            sc = scene.replace(**{param: float(br.control[i])})
            for guess, into in ((br.state(i), ratios), (br.state(i - 1), walk_ratios)):
                es.solve_steady(sc, guess=guess, throw=False)  # compile / load the kernel
                t0 = time.perf_counter()
                st = es.solve_steady(sc, guess=guess, throw=False)
                w = time.perf_counter() - t0
                into.append(own[i] / w if st.success else np.nan)
            means.append(row / w if st.success else np.nan)
            solves.append((i, w, st.mesh.steps, st.mesh.segments, own[i]))
        r = np.asarray(ratios)
        meshes = sorted(
            {(int(a), int(b)) for a, b in zip(br.mesh_segments, br.mesh_steps, strict=True)}
        )
        print(
            f"{name}: {n} rows ({br.stop_reason}), cold {cold:.1f} s, warm {warm:.2f} s "
            f"= {1e3 * row:.1f} ms a row; meshes (segments x steps) along the branch "
            f"{meshes}"
        )
        print(f"  those rows' own costs: {[round(1e3 * float(s[4]), 1) for s in solves]} ms")
        print(
            f"  warm solves of rows {[s[0] for s in solves]} from the previous row: "
            f"{[round(1e3 * s[1], 1) for s in solves]} ms on "
            f"{sorted({(int(s[3]), int(s[2])) for s in solves})}"
        )
        labels = (
            ("the previous row (walk)", np.asarray(walk_ratios)),
            ("itself", r),
            ("the previous row, the mean row cost", np.asarray(means)),
        )
        for label, rr in labels:
            good = rr[np.isfinite(rr)]
            print(
                f"  row cost / warm solve from {label}: median {np.median(good):.2f}, "
                f"min {good.min():.2f}, max {good.max():.2f} (target <= ~3); "
                f"{int(np.sum(~np.isfinite(rr)))} of {len(rr)} warm solves failed",
                flush=True,
            )


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
