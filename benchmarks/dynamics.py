"""Dynamics benchmarks: the velocity BVP (collocation, structured and dense) against scipy
solve_bvp on the same spline surface, in the same run; a short evolve run; a batch of
scenes against sequential runs; volume drift with and without the projection.

Run: python benchmarks/dynamics.py [velocity evolve volume figh order convergence batch]
(one table per part; all parts without arguments)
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
from epishell_jax._collocation import surface as SU  # noqa: E402
from epishell_jax._collocation import velocity as V  # noqa: E402
from epishell_jax._dynamics.evolve import delta_shape  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.dirname(__file__))
from _velocity_reference import ISO, analytic_surface, solve_reference  # noqa: E402
from scipy_dynamics import FIGH  # noqa: E402  (one definition of the Fig. Bending h scene)


def _timeit(f, reps=20):
    f()
    t = time.perf_counter()
    for _ in range(reps):
        f()
    return (time.perf_counter() - t) / reps


def velocity_vs_scipy():
    scene = es.Scene(
        la=ISO["la"],
        zeta0=ISO["zeta0"],
        zeta=ISO["dzeta"],
        zeta_c=ISO["dzeta_c"],
        width=ISO["width"],
        profile="sigmoid",
        volume="fixed",
    )
    print("velocity BVP, fixed volume, analytic test surface (psi = s + 0.12 sin 2s)")
    print(f"{'nodes':>6} {'method':>11} {'compile s':>10} {'solve ms':>9} {'err vs scipy':>13}")
    for n in (65, 129):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            s, Y = analytic_surface(n)
            t0 = time.perf_counter()
            ref, _ = solve_reference(s, Y, ISO, True, tol=1e-5, max_nodes=20000)
            t_ref = time.perf_counter() - t0
        yr = ref.sol(s)[:6].T
        surf = SU.Surface(jnp.asarray(s), jnp.asarray(Y))
        for method in ("structured", "dense"):
            f = jax.jit(lambda su, sv, m=method: V.solve_velocity(su, scene.kind, sv, 1.0, m))
            t0 = time.perf_counter()
            v = f(surf, scene.values())
            jax.block_until_ready(v.y)
            t_c = time.perf_counter() - t0
            t_s = _timeit(lambda f=f, su=surf: jax.block_until_ready(f(su, scene.values()).y))
            err = np.abs(np.asarray(v.y) - yr)[1:-1].max() / np.abs(yr).max()
            print(
                f"{n:>6} {method:>11} {t_c:>10.2f} {1e3 * t_s:>9.2f} {err:>13.2e}"
                f"   scipy: {t_ref:.2f} s, {ref.x.size} nodes, status {ref.status};"
                f" ratio {t_ref / t_s:.0f}x"
            )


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
    print(
        f"first call {t1 - t0:.1f} s (compile + run), second {t2 - t1:.1f} s; "
        f"{int(tr.steps)} steps, {int(tr.rejected)} rejected, stop {tr.stop_reason}; "
        f"R - sqrt(1 - zeta/2K) = {R - math.sqrt(1 - 50 / 2000):.2e}"
    )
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
        print(
            f"project_volume={proj}: max |V - V(0)| / V(0) = "
            f"{np.max(np.abs(vol - vol[0])) / vol[0]:.2e}, max |z_c - z_c(0)| = "
            f"{np.max(np.abs(zc - zc[0])):.2e}, steps {int(tr.steps)}"
        )


def _fig_h_scene():
    return es.Scene(la=0.1, zeta_c=40.0, profile="sigmoid", volume="fixed")


class _Vel:
    """The two fields of a Velocity that the Euler update reads."""

    def __init__(self, y, rs):
        self.y, self.rs = y, rs


def _scipy_velocity(surf, amp, tol):
    """The velocity BVP on the surface by scipy solve_bvp (tests/_velocity_reference.py),
    cold-started, with r_s = v^s + int_0^s v_n C_s^s ds."""
    from scipy.integrate import cumulative_trapezoid
    from scipy.interpolate import CubicSpline

    s, Y = np.asarray(surf.s), np.asarray(surf.y)
    p = dict(FIGH, dzeta_c=FIGH["dzeta_c"] * float(amp))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref, _ = solve_reference(s, Y, p, True, tol=tol, max_nodes=20000)
    yv = ref.sol(s)[:6].T
    fine = np.linspace(0.0, s[-1], 8 * s.size)
    css = CubicSpline(s, Y[:, SU.SF["C"]] - Y[:, SU.SF["Cp"]])(fine)
    rs_f = cumulative_trapezoid(ref.sol(fine)[4] * css, fine, initial=0.0)
    rs = yv[:, 0] + np.interp(s, fine, rs_f)
    return _Vel(jnp.asarray(yv), jnp.asarray(rs)), ref


def _scipy_scheme(n_steps, nodes, tol_t, bvp_tol):
    """The same explicit Euler + step doubling as `_dynamics.stepping.advance` (same error, step
    control, stability cap, volume projection and curvature reset), with the velocity
    from scipy at each of the two solves per step.
    Returns (accepted, rejected, wall, t, surface)."""
    from epishell_jax._dynamics import stepping as S
    from epishell_jax._dynamics import update as U
    from epishell_jax._dynamics.evolve import initial_nodes

    sc = _fig_h_scene()
    kind, sv = sc.kind, sc.values()
    opts = S.StepOptions(tol_t=tol_t)
    surf = SU.sphere_surface(jnp.asarray(initial_nodes(kind, np.asarray(sv), nodes)))
    V0 = U.volume_area(surf)[0]
    upd = jax.jit(lambda su, y, rs, amp, dt: U.euler_update(su, _Vel(y, rs), kind, sv, amp, dt))
    post = jax.jit(lambda su: U.curvature_from_shape(U.project_volume(su, V0)))
    err_f = jax.jit(U.step_error)
    dt_cap = float(S.dt_cap(jnp.asarray(sv), opts.dt_max))
    t, dt, acc, rej = 0.0, 1e-4, 0, 0
    t0 = time.perf_counter()
    relaxed = False
    while acc < n_steps and not relaxed:
        amp0 = float(U.ramp(t, opts.mu_t, opts.sigma_t))
        dt = min(dt, dt_cap)
        v0, _ = _scipy_velocity(surf, amp0, bvp_tol)
        full = upd(surf, v0.y, v0.rs, amp0, dt)
        half = upd(surf, v0.y, v0.rs, amp0, 0.5 * dt)
        amph = float(U.ramp(t + 0.5 * dt, opts.mu_t, opts.sigma_t))
        vh, _ = _scipy_velocity(half, amph, bvp_tol)
        two = upd(half, vh.y, vh.rs, amph, 0.5 * dt)
        err = float(err_f(full, two))
        ok = err <= tol_t
        fac = 0.9 * math.sqrt(tol_t / max(err, 1e-300))
        dt_new = dt * (min(max(fac, 0.3), 2.0) if ok else min(max(fac, 0.1), 0.7))
        if ok:
            # the relaxation stop of `advance`: max |v_n| of the step's first solve
            relaxed = (
                t > opts.mu_t + 10 * opts.sigma_t
                and float(np.max(np.abs(np.asarray(v0.y[:, V.VF["vn"]])))) < 1e-4
            )
            surf, t, acc = post(two), t + dt, acc + 1
        else:
            rej += 1
        dt = min(dt_new, dt_cap)
    return acc, rej, time.perf_counter() - t0, t, surf, relaxed


def _steady_reference(sc):
    """The steady state of `sc` (a zeta_c scene) by continue_branch from zeta_c = 0, then
    solve_steady(rtol 1e-8); prints how it was reached."""
    to = float(sc.zeta_c)
    t0 = time.perf_counter()
    br = es.continue_branch(sc.replace(zeta_c=0.0), "zeta_c", to)
    st = es.solve_steady(sc, guess=br.final, rtol=1e-8)
    print(
        f"steady state by continue_branch 0 -> {to:g} ({br.stop_reason}, {len(br)} rows) + "
        f"solve_steady: {time.perf_counter() - t0:.1f} s, P = {float(st.P):.5f}"
    )
    return st


def _relaxation_table(sc, st, nodes, tols=(1e-3, 3e-4, 1e-4)):
    """Runs to relaxation for each tol_t, with the paper's Euler pair (extrapolate=False):
    steps, moves, wall, Delta_shape against `st`, |P - P_steady| / P and f^c / P (one
    compilation first: tol_t is traced)."""
    es.evolve(sc, t_end=0.002, nodes=nodes, extrapolate=False)  # compile
    print(
        f"{'tol_t':>7} {'stop':>8} {'t_relax':>8} {'steps':>6} {'rej':>5} {'moves':>5} "
        f"{'wall s':>7} {'ms/step':>8} {'Delta_shape':>12} {'|dP|/P':>9} {'fc/P':>9}"
    )
    for tol in tols:
        t0 = time.perf_counter()
        tr = es.evolve(sc, t_end=1.0, save_every=0.05, nodes=nodes, tol_t=tol, extrapolate=False)
        w = time.perf_counter() - t0
        P, fc = tr.observables["P"][-1], tr.observables["fc"][-1]
        print(
            f"{tol:>7.0e} {tr.stop_reason:>8} {float(tr.t_stop):>8.4f} {int(tr.steps):>6} "
            f"{int(tr.rejected):>5} {int(tr.remeshes):>5} {w:>7.1f} "
            f"{1e3 * w / int(tr.steps):>8.2f} {delta_shape(tr.final, st):>12.2e} "
            f"{abs(P - float(st.P)) / P:>9.1e} {fc / P:>9.1e}",
            flush=True,
        )


def fig_bending_h(n_scipy=100, full_scipy=False):
    """Fig. Bending h (la = 0.1, zeta_c = 40, sigmoid, conserved volume) to relaxation;
    Delta_shape against the continued steady state for several tol_t; the same scheme
    with scipy as the velocity solver for the first n_scipy steps (full_scipy: the whole
    run; measured not finished after 760 s against our 6.6 s, so off by default)."""
    sc = _fig_h_scene()
    print("\nFig. Bending h: la = 0.1, zeta_c = 40, sigmoid, conserved volume, 129 nodes")
    st = _steady_reference(sc)
    _relaxation_table(sc, st, 129)
    # the same scheme, first n_scipy accepted steps: ours (max_steps) against scipy
    # (material nodes, as in the scipy scheme; no move is due in these steps anyway)
    kw = dict(nodes=129, tol_t=1e-3, max_steps=n_scipy, remesh=None, extrapolate=False)
    es.evolve(sc, t_end=1.0, **kw)
    t0 = time.perf_counter()
    tr = es.evolve(sc, t_end=1.0, **kw)
    w_ours = time.perf_counter() - t0
    for bvp_tol in (1e-4,):
        acc, rej, w_sp, t_sp, su, _ = _scipy_scheme(n_scipy, 129, 1e-3, bvp_tol)
        f = tr.final
        dxz = max(
            np.max(np.abs(f["x"] - np.asarray(su.y[:, SU.SF["x"]]))),
            np.max(np.abs(f["z"] - np.asarray(su.y[:, SU.SF["z"]]))),
        )
        print(
            f"first {n_scipy} steps, tol_t 1e-3: ours {w_ours:.2f} s "
            f"({int(tr.steps)} accepted, {int(tr.rejected)} rejected, t = "
            f"{float(tr.t_stop):.2e}); scipy solve_bvp (tol {bvp_tol:.0e}, cold start) "
            f"{w_sp:.1f} s ({acc} accepted, {rej} rejected, t = {t_sp:.2e}); "
            f"per step {w_sp / (acc + rej):.2f} s vs {w_ours / int(tr.steps + tr.rejected):.4f}"
            f" s: {w_sp / w_ours:.0f}x; max |x, z difference| {dxz:.1e}",
            flush=True,
        )
    if full_scipy:
        acc, rej, w_sp, t_sp, su, relaxed = _scipy_scheme(10**6, 129, 1e-3, 1e-4)
        f = {
            "s": np.asarray(su.s),
            "x": np.asarray(su.y[:, SU.SF["x"]]),
            "z": np.asarray(su.y[:, SU.SF["z"]]),
        }
        print(
            f"full run with scipy solve_bvp, tol_t 1e-3: relaxed {relaxed} at "
            f"t = {t_sp:.4f}, {acc} steps ({rej} rejected), {w_sp:.1f} s, Delta_shape "
            f"{delta_shape(f, st):.2e}",
            flush=True,
        )


def order_and_remesh():
    """Fig. Bending h to relaxation (129 nodes): explicit Euler against its Richardson
    extrapolation (`evolve(extrapolate=True)`, second order), with node redistribution
    (default) and with material nodes only: Delta_shape against wall time, per tol_t."""
    sc = _fig_h_scene()
    print("\nFig. Bending h, 129 nodes: time scheme and remeshing, Delta_shape vs wall time")
    st = _steady_reference(sc)
    print(
        f"{'scheme':>12} {'remesh':>6} {'tol_t':>7} {'stop':>8} {'t_relax':>8} "
        f"{'steps':>6} {'rej':>5} {'moves':>5} {'wall s':>7} {'Delta_shape':>12}"
    )
    for extrapolate, remesh in ((False, 1.5), (True, 1.5), (False, None)):
        es.evolve(sc, t_end=0.002, nodes=129, extrapolate=extrapolate, remesh=remesh)
        for tol in (1e-3, 3e-4, 1e-4):
            t0 = time.perf_counter()
            tr = es.evolve(
                sc,
                t_end=1.0,
                save_every=0.05,
                nodes=129,
                tol_t=tol,
                extrapolate=extrapolate,
                remesh=remesh,
            )
            w = time.perf_counter() - t0
            name = "Richardson" if extrapolate else "Euler"
            print(
                f"{name:>12} {str(remesh):>6} {tol:>7.0e} {tr.stop_reason:>8} "
                f"{float(tr.t_stop):>8.4f} {int(tr.steps):>6} {int(tr.rejected):>5} "
                f"{int(tr.remeshes):>5} {w:>7.1f} {delta_shape(tr.final, st):>12.2e}",
                flush=True,
            )


def convergence_case():
    """App. "Numerical convergence to steady state": zeta_c = 80.73 f(s0, la, sigma_s),
    la = 0.3, conserved volume, 257 nodes: Delta_shape, |P - P_steady| / P and f^c / P
    at relaxation for several tol_t (the paper's Fig. convergence)."""
    sc = es.Scene(la=0.3, zeta_c=80.73, profile="sigmoid", volume="fixed")
    print("\nconvergence case: la = 0.3, zeta_c = 80.73, sigmoid, conserved volume, 257 nodes")
    _relaxation_table(sc, _steady_reference(sc), 257)


def batch_bending(n=16, t_end=0.05):
    """n Fig. Bending h-type scenes (zeta_c 25..40) as one batched `evolve` (defaults: on
    a CPU each lane's own loop, the lanes spread over the CPU devices the package makes,
    one a core; `JAX_NUM_CPU_DEVICES=1` for one device) against n single runs."""
    zs = np.linspace(25.0, 40.0, n)
    scenes = [es.Scene(la=0.1, zeta_c=float(z), profile="sigmoid", volume="fixed") for z in zs]
    batch = es.stack_scenes(scenes)
    kw = dict(t_end=t_end, save_every=t_end)  # defaults: RKC, 129 nodes, tol_t 3e-4
    es.evolve(batch, **kw)
    es.evolve(scenes[0], **kw)
    t0 = time.perf_counter()
    tb = es.evolve(batch, **kw)
    t_b = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps = []
    for sc in scenes:
        steps.append(int(es.evolve(sc, **kw).steps))
    t_s = time.perf_counter() - t0
    print(
        f"\n{n} scenes la = 0.1, zeta_c = 25..40, fixed volume, defaults, t_end {t_end}, "
        f"{jax.device_count()} {jax.default_backend()} device(s): "
        f"batch {t_b:.1f} s, sequential {t_s:.1f} s (ratio {t_s / t_b:.2f}); steps per "
        f"lane {int(np.min(tb.steps))}..{int(np.max(tb.steps))} (sequential "
        f"{min(steps)}..{max(steps)})"
    )


def against_scipy_scheme(with_steady=True, scipy_nodes=400):
    """Fig. Bending h to relaxation: `evolve` at its defaults (the headline row), and as
    extra rows the defaults on 65 nodes, the previous defaults (the paper's Euler at tol_t
    1e-4) and Euler at the baseline's tol_t 1e-3, against the numpy/scipy
    scheme of benchmarks/scipy_dynamics.py (trapezoidal collocation, one sparse LU a
    solve, 400 nodes, the same step doubling) in the same run. Delta_shape against the
    continued steady state (skipped with with_steady=False); compile times from the
    persistent cache's state at the time (empty cache: set EPISHELL_JAX_CACHE to a new
    folder)."""
    import scipy_dynamics

    sc = _fig_h_scene()
    print("\nFig. Bending h to relaxation: evolve against the numpy/scipy scheme")
    st = _steady_reference(sc) if with_steady else None
    runs = (
        ("evolve, defaults (RKC, 129 nodes, tol_t 3e-4)", {}),
        ("extra: RKC at tol_t 1e-3", dict(tol_t=1e-3)),
        ("extra: RKC at tol_t 1e-4", dict(tol_t=1e-4)),
        (
            "extra: the Euler pair, extrapolated, tol_t 1e-3",
            dict(scheme="doubling", tol_t=1e-3),
        ),
        (
            "extra: the Euler pair at tol_t 1e-3",
            dict(scheme="doubling", tol_t=1e-3, extrapolate=False),
        ),
        ("extra: RKC on 65 nodes", dict(nodes=65)),
    )
    for label, kw in runs:
        t0 = time.perf_counter()
        es.evolve(sc, t_end=0.002, **kw)
        print(f"compile ({label}): {time.perf_counter() - t0:.1f} s", flush=True)
    rows = []
    for label, kw in runs:
        w = math.inf
        for _ in range(2):  # the faster of two runs (the first after a compile can lag)
            t0 = time.perf_counter()
            tr = es.evolve(sc, t_end=1.0, **kw)
            w = min(w, time.perf_counter() - t0)
        n = int(tr.solves)
        d = delta_shape(tr.final, st) if st is not None else float("nan")
        rows.append(
            (
                label,
                tr.stop_reason,
                float(tr.t_stop),
                int(tr.steps),
                int(tr.rejected),
                w,
                1e3 * w / n,
                d,
            )
        )
    res = scipy_dynamics.run(nodes=scipy_nodes, tol_t=1e-3, t_end=1.0)
    d = delta_shape(res["final"], st) if st is not None else float("nan")
    base = (
        f"numpy/scipy scheme, tol_t 1e-3, {scipy_nodes} nodes",
        "relaxed" if res["relaxed"] else "not relaxed",
        res["t"],
        res["steps"],
        res["rejected"],
        res["wall"],
        1e3 * res["wall"] / (2 * (res["steps"] + res["rejected"])),
        d,
    )
    print(
        f"{'run':>56} {'stop':>8} {'t':>7} {'steps':>6} {'rej':>5} {'wall s':>7} "
        f"{'ms/solve':>8} {'Delta_shape':>12} {'vs scipy':>9}"
    )
    for r in rows + [base]:
        print(
            f"{r[0]:>56} {r[1]:>8} {r[2]:>7.4f} {r[3]:>6} {r[4]:>5} {r[5]:>7.2f} "
            f"{r[6]:>8.2f} {r[7]:>12.2e} {base[5] / r[5]:>8.1f}x",
            flush=True,
        )


def profile_step(nodes=129, reps=200):
    """The parts of one explicit step on the sphere of Fig. Bending h (129 nodes), each
    jitted alone (so each includes one dispatch, ~20 us), against 200 steps of
    `_dynamics.stepping.advance` by either scheme with and without the remesh check (no
    stop events)."""
    from epishell_jax._dynamics import nodes as N
    from epishell_jax._dynamics import stepping as S
    from epishell_jax._dynamics import update as U
    from epishell_jax._dynamics.evolve import initial_nodes
    from epishell_jax._model.observables import neck_radius_of, self_intersects_of

    sc = _fig_h_scene()
    kind, sv = sc.kind, jnp.asarray(sc.values())
    surf = SU.sphere_surface(jnp.asarray(initial_nodes(kind, np.asarray(sv), nodes)))
    V0 = U.volume_area(surf)[0]
    print(f"\none step, Fig. Bending h scene, {nodes} nodes (ms, each part jitted alone)")

    def part(name, f, *args):
        f = jax.jit(f)
        w = _timeit(lambda: jax.block_until_ready(f(*args)), reps)
        print(f"{name:>36}: {1e3 * w:7.3f}")
        return f(*args)

    vel = part(
        "velocity solve (two a step)", lambda su, v: V.solve_velocity(su, kind, v, 1.0), surf, sv
    )
    part(
        "Euler update (three a step)",
        lambda su, v, w: U.euler_update(su, v, kind, w, 1.0, 1e-4),
        surf,
        vel,
        sv,
    )
    part(
        "volume projection + curvature reset",
        lambda su: U.curvature_from_shape(U.project_volume(su, V0)),
        surf,
    )
    part("step-doubling error", U.step_error, surf, surf)
    part(
        "remesh check (monitor + imbalance)",
        lambda su, v: N.mesh_imbalance(N.mesh_weights(kind, v, su)[1], nodes - 1),
        surf,
        sv,
    )
    part("neck radius", lambda su: neck_radius_of(su.s, su.y[:, 0], su.y[:, 2]), surf)
    part(
        "self contact",
        lambda su: self_intersects_of(su.y[:, 0], su.y[:, 1], su.y[-1, 1] - su.y[0, 1]),
        surf,
    )
    st = S.StepState.start(surf, 1e-4, V0=V0)
    for scheme in ("rkc", "doubling"):
        for remesh in (0.0, math.log(1.5)):
            opts = S.StepOptions(scheme=scheme, tol_t=1e-3, max_steps=200, remesh=remesh, stops=())
            f = jax.jit(lambda s_, v, o=opts: S.advance(s_, 1.0, kind, v, o))
            jax.block_until_ready(f(st, sv).t)
            t = time.perf_counter()
            r = f(st, sv)
            jax.block_until_ready(r.t)
            w = time.perf_counter() - t
            print(
                f"{scheme + ', remesh ' + ('on' if remesh else 'off'):>36}: "
                f"{1e3 * w / int(r.solves):7.3f} a solve, {int(r.solves)} solves "
                f"({int(r.steps)} accepted, {int(r.rejected)} rejected steps)"
            )


if __name__ == "__main__":
    parts = sys.argv[1:] or [
        "velocity",
        "evolve",
        "volume",
        "figh",
        "order",
        "convergence",
        "batch",
        "scipy",
    ]
    for name, f in (
        ("velocity", velocity_vs_scipy),
        ("evolve", evolve_runs),
        ("volume", volume_drift),
        ("figh", fig_bending_h),
        ("order", order_and_remesh),
        ("convergence", convergence_case),
        ("batch", batch_bending),
        ("scipy", against_scipy_scheme),
        ("profile", profile_step),
        ("scipy-nosteady", lambda: against_scipy_scheme(False)),
    ):
        if name in parts:
            f()
