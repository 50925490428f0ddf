"""Dynamics benchmarks: the velocity BVP (collocation, structured and dense) against scipy
solve_bvp on the same spline surface, in the same run; a short evolve run; a batch of
scenes against sequential runs; volume drift with and without the projection.

Run: python benchmarks/dynamics.py   (prints one table per part)
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import epishell_jax as es  # noqa: E402
from epishell_jax import _velocity as V  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from _velocity_reference import analytic_surface, solve_reference  # noqa: E402

P = dict(la=0.3, zeta0=0.5, dzeta=2.0, zeta_c0=0.0, dzeta_c=5.0, width=0.02, K=1000.0,
         eta_b=1.0, eta_cb=1e-2, eta_V=1e-4)


def _timeit(f, reps=20):
    f()
    t = time.perf_counter()
    for _ in range(reps):
        f()
    return (time.perf_counter() - t) / reps


def velocity_vs_scipy():
    scene = es.Scene(la=P["la"], zeta0=P["zeta0"], zeta=P["dzeta"], zeta_c=P["dzeta_c"],
                     width=P["width"], profile="sigmoid", volume="fixed")
    print("velocity BVP, fixed volume, analytic test surface (psi = s + 0.12 sin 2s)")
    print(f"{'nodes':>6} {'method':>11} {'compile s':>10} {'solve ms':>9} {'err vs scipy':>13}")
    for n in (65, 129):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            s, Y = analytic_surface(n)
            t0 = time.perf_counter()
            ref, _ = solve_reference(s, Y, P, True, tol=1e-5, max_nodes=20000)
            t_ref = time.perf_counter() - t0
        yr = ref.sol(s)[:6].T
        surf = V.Surface(jnp.asarray(s), jnp.asarray(Y))
        for method in ("structured", "dense"):
            f = jax.jit(lambda su, sv, m=method: V.solve_velocity(su, scene.kind, sv, 1.0, m))
            t0 = time.perf_counter()
            v = f(surf, scene.values())
            jax.block_until_ready(v.y)
            t_c = time.perf_counter() - t0
            t_s = _timeit(lambda f=f, su=surf: jax.block_until_ready(f(su, scene.values()).y))
            err = np.abs(np.asarray(v.y) - yr)[1:-1].max() / np.abs(yr).max()
            print(f"{n:>6} {method:>11} {t_c:>10.2f} {1e3 * t_s:>9.2f} {err:>13.2e}"
                  f"   scipy: {t_ref:.2f} s, {ref.x.size} nodes, status {ref.status};"
                  f" ratio {t_ref / t_s:.0f}x")


def evolve_runs():
    print("\nevolve, homogeneous tension zeta = 50, free volume, 33 nodes, t_end 0.2")
    sc = es.Scene(zeta=50.0)
    t0 = time.perf_counter()
    tr = es.evolve(sc, t_end=0.2, save_every=0.02, nodes=33)
    t1 = time.perf_counter()
    tr = es.evolve(sc, t_end=0.2, save_every=0.02, nodes=33)
    t2 = time.perf_counter()
    z = tr.fields["z"][-1]
    R = 0.5 * (z[-1] - z[0])
    print(f"first call {t1 - t0:.1f} s (compile + run), second {t2 - t1:.1f} s; "
          f"{int(tr.steps)} steps, {int(tr.rejected)} rejected, stop {tr.stop_reason}; "
          f"R - sqrt(1 - zeta/2K) = {R - math.sqrt(1 - 50 / 2000):.2e}")
    zetas = np.linspace(10.0, 60.0, 16)
    batch = es.stack_scenes([es.Scene(zeta=float(z)) for z in zetas])
    es.evolve(batch, t_end=0.2, save_every=0.1, nodes=33)  # compile
    t0 = time.perf_counter()
    tb = es.evolve(batch, t_end=0.2, save_every=0.1, nodes=33)
    t_b = time.perf_counter() - t0
    es.evolve(es.Scene(zeta=10.0), t_end=0.2, save_every=0.1, nodes=33)  # compile
    t0 = time.perf_counter()
    for z in zetas:
        es.evolve(es.Scene(zeta=float(z)), t_end=0.2, save_every=0.1, nodes=33)
    t_s = time.perf_counter() - t0
    print(f"16 scenes: batch {t_b:.1f} s, sequential {t_s:.1f} s (stops {set(tb.stop_reason)})")


def volume_drift():
    print("\nfixed volume, la = 0.3, zeta_c = 10 (sigmoid), 33 nodes, t_end 0.05")
    sc = es.Scene(la=0.3, zeta_c=10.0, profile="sigmoid", volume="fixed")
    for proj in (True, False):
        tr = es.evolve(sc, t_end=0.05, save_every=0.025, nodes=33, project_volume=proj)
        vol = tr.observables["volume"]
        zc = tr.observables["zc"]
        print(f"project_volume={proj}: max |V - V(0)| / V(0) = "
              f"{np.max(np.abs(vol - vol[0])) / vol[0]:.2e}, max |z_c - z_c(0)| = "
              f"{np.max(np.abs(zc - zc[0])):.2e}, steps {int(tr.steps)}")


if __name__ == "__main__":
    velocity_vs_scipy()
    evolve_runs()
    volume_drift()
