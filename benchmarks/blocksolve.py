"""The shooting Jacobian: block elimination against dense LU, same run.

    python benchmarks/blocksolve.py [--segments 16 64 256]

For the bending scene (la 0.3, zeta_c 4, fixed volume; 11 unknowns a node) at each number
of segments: the time to linearise (blocks, or the dense Jacobian as before), to factor
and solve (block elimination, or LU), and the backward error of both solutions.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

import epishell_jax as es
from epishell_jax._discretisation.shooting import ShootingProblem
from epishell_jax._model.equations import Layout
from epishell_jax._solver.blocksolve import factor
from epishell_jax._steady.defaults import default_density
from epishell_jax._steady.kernel import mesh_arrays


def _time(f, *args, reps=20):
    f = jax.jit(f)
    jax.block_until_ready(f(*args))
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t)
    return 1e3 * best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--segments", type=int, nargs="+", default=[16, 64, 256])
    a = ap.parse_args()
    sc = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")
    print(
        "| segments | unknowns | linearise blocks / dense [ms] | factor+solve blocks / "
        "dense LU [ms] | backward error blocks / LU |"
    )
    print("|---|---|---|---|---|")
    for M in a.segments:
        _row(sc, M)


def _row(sc, M):
    kind, sv = sc.kind, sc.values()
    st = es.solve_steady(sc, segments=M)
    prob = ShootingProblem(Layout(kind), M, st.mesh.steps)
    mesh = mesh_arrays(st.mesh.build(kind.split, default_density(kind, np.asarray(sv))))
    z = st.z
    blocks = lambda z: prob.linearise_blocks(z, sv, mesh)[1]
    full = lambda z: prob.linearise(z, sv, mesh)[1]
    t_lb, t_ld = _time(blocks, z), _time(full, z)
    bs, J = jax.jit(blocks)(z), jax.jit(full)(z)
    F = jnp.asarray(np.random.default_rng(0).standard_normal(prob.size))
    t_fb = _time(lambda b, f: factor(b, "block").solve(f), bs, F)
    t_fd = _time(lambda J, f: jsl.lu_solve(jsl.lu_factor(J), f), J, F)
    xb = np.asarray(jax.jit(lambda b, f: factor(b, "block").solve(f))(bs, F))
    Jn, Fn = np.asarray(J), np.asarray(F)
    xd = np.linalg.solve(Jn, Fn)

    def backward(x):
        return np.linalg.norm(Jn @ x - Fn) / (np.linalg.norm(Jn) * np.linalg.norm(x))

    print(
        f"| {M} | {prob.size} | {t_lb:.2f} / {t_ld:.2f} | {t_fb:.2f} / {t_fd:.2f} | "
        f"{backward(xb):.1e} / {backward(xd):.1e} |",
        flush=True,
    )


if __name__ == "__main__":
    main()
