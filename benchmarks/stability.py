"""Cost of a spectrum (`es.stability`) against one steady solve, and of `stability=True`
on a branch, at the defaults.

    python benchmarks/stability.py [--quick]

Scenes: the homogeneous sphere (la = 1, zeta = 10, free volume), a weakly active and a
strongly deformed sigmoid bending shape (la = 0.35, zeta_c = 4 and 11, free volume) and
a nematic tension shape (la = 1, zeta_n = 1, free volume). For each: the first call
(compile + run) and the warm time of `stability` against a warm `solve_steady` of the
same scene from its own state, and the leading rates at the default resolution against
a finer one (n 48, nodes 257) as the resolution error. Warm times are medians of 15
calls of each, by turns. Then a 16-lane diagram (sigmoid bending, free volume, la 0.2 ..
0.8, zeta_c to 8) and the la = 0.35 branch to its fold and beyond, each with and without
`stability=True`.

    python benchmarks/stability.py --only spectrum   (the spectra alone)
    python benchmarks/stability.py --only diagram    (stability=True on a 16-lane diagram)
    python benchmarks/stability.py --only fold-line

A fold line (`es.fold_line`, isotropic bending and nematic tension, free volume, from the
la = 0.5 branch's first fold, down and up in la) against locating the same folds by
sweeping la: one `continue_branch` to its first fold at each la of the lines' points,
one after the other; and both lines in one call (`to=[down, up]`, concurrent) against
the batched sweep, one `phase_diagram` over those la values. Warm times (medians of
FOLD_REPEATS rounds, the four runs by turns in each), and the largest relative
difference of the folds.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import epishell_jax as es

SCENES = (
    ("sphere, zeta 10", es.Scene(la=1.0, zeta=10.0, volume="free"), dict(rtol=1e-10)),
    (
        "bending la .35, zeta_c 4",
        es.Scene(la=0.35, zeta_c=4.0, volume="free", profile="sigmoid"),
        {},
    ),
    (
        "bending la .35, zeta_c 11",
        es.Scene(la=0.35, zeta_c=11.0, volume="free", profile="sigmoid"),
        {},
    ),
    ("nematic tension la 1, zeta_n 1", es.Scene(la=1.0, zeta_n=1.0, volume="free"), {}),
)


def timed(f, repeat=1):
    t = time.perf_counter()
    for _ in range(repeat):
        out = f()
    return out, (time.perf_counter() - t) / repeat


def interleaved_medians(f, g, repeat=15):
    """Median wall times of f and g called by turns (this machine's timings drift by
    tens of percent within a minute: by turns, both see the same drift)."""
    tf, tg = [], []
    for _ in range(repeat):
        tf.append(timed(f)[1])
        tg.append(timed(g)[1])
    return float(np.median(tf)), float(np.median(tg))


def spectra(quick=False):
    print(
        "scene | first call s | warm spectrum ms | warm solve ms | ratio | leading rates"
        " | vs n 48, nodes 257"
    )
    for name, sc, kw in SCENES[:2] if quick else SCENES:
        state = es.solve_steady(sc, **kw)
        spec, first = timed(lambda st=state: es.stability(st))
        es.solve_steady(sc, guess=state, **kw)
        warm, solve = interleaved_medians(
            lambda st=state: es.stability(st),
            lambda sc=sc, st=state, kw=kw: es.solve_steady(sc, guess=st, **kw),
        )
        fine = es.stability(state, n=48, nodes=257)
        lead, ref = spec.eigenvalues[:3].real, fine.eigenvalues[:3].real
        err = np.max(np.abs(lead - ref) / np.abs(ref))
        print(
            f"{name} | {first:.1f} | {1e3 * warm:.0f} | {1e3 * solve:.1f} | {warm / solve:.1f} | "
            f"{np.array2string(lead, precision=4)} | {err:.1e} (stable {spec.stable})"
        )


def diagram_stability(quick=False):
    """`stability=True` on a 16-lane diagram (sigmoid bending, free volume, la 0.2 ..
    0.8, zeta_c to 8): its warm cost against the same diagram without, a row's share."""
    n = 4 if quick else 16
    la = np.linspace(0.2, 0.8, n)
    sc = es.Scene(volume="free", profile="sigmoid")
    run = lambda stab: es.phase_diagram(sc, "zeta_c", la, 8.0, stability=stab, progress=False)
    run(False), run(True)  # compile
    plain, t_plain = timed(lambda: run(False))
    stab, t_stab = timed(lambda: run(True))
    rows = sum(len(b) for b in stab.branches)
    unstable = sum(int(np.sum(np.asarray(b.n_unstable) > 0)) for b in stab.branches)
    print(
        f"{n}-lane diagram ({rows} rows): {t_plain:.1f} s; with stability {t_stab:.1f} s "
        f"({t_stab / t_plain:.1f}x, {1e3 * (t_stab - t_plain) / rows:.0f} ms a row); "
        f"unstable rows {unstable}"
    )


def main(quick=False):
    spectra(quick)
    diagram_stability(quick)
    sc = es.Scene(la=0.35, zeta_c=0.0, volume="free", profile="sigmoid")
    es.continue_branch(sc, "zeta_c", 40.0, max_steps=300)  # compile
    br, plain = timed(lambda: es.continue_branch(sc, "zeta_c", 40.0, max_steps=300))
    sb, with_s = timed(
        lambda: es.continue_branch(sc, "zeta_c", 40.0, max_steps=300, stability=True)
    )
    print(
        f"branch la .35 ({len(br)} rows, {br.stop_reason}): {plain:.1f} s; with stability "
        f"{with_s:.1f} s ({with_s / plain:.1f}x, {1e3 * (with_s - plain) / len(br):.0f} ms a row); "
        f"n_unstable {np.asarray(sb.n_unstable).tolist()}"
    )


FOLD_CASES = (
    ("isotropic bending", "zeta_c", 40.0, (0.45, 0.6)),
    ("nematic tension", "zeta_n", 10.0, (0.4, 0.7)),
)
#: rounds of the fold-line timings
FOLD_REPEATS = 5


def _sweep(las, param, to) -> dict:
    """The first fold of a branch at each la (the sweep the fold line replaces)."""
    return {
        la: es.continue_branch(es.Scene(la=la, volume="free"), param, to, max_folds=1).folds[0]
        for la in las
    }


def _diagram_sweep(las, param, to) -> dict:
    """The same folds from one `phase_diagram` over the la values (lanes batched, both
    cores): the batched sweep."""
    d = es.phase_diagram(
        es.Scene(la=0.5, volume="free"), param, las, to, max_folds=1, progress=False
    )
    return {la: float(b.folds[0]) for la, b in zip(las, d.branches, strict=True)}


def fold_lines():
    print(
        "case | points | fold lines one by one s | both lines in one call s | sweep s "
        "(branches) | ratio | batched sweep s (diagram) | ratio | max rel diff"
    )
    for name, param, to, ends in FOLD_CASES:
        br = es.continue_branch(es.Scene(la=0.5, volume="free"), param, to, max_folds=1)
        first = [es.fold_line(br, 0, "la", e) for e in ends]  # compile
        las = sorted({float(a) for ln in first for a in ln.along})
        _sweep(las[:1], param, to)  # compile
        _diagram_sweep(las, param, to)  # compile (a kernel for this many lanes)
        # by turns, FOLD_REPEATS times, medians: this machine's speed drifts by tens of
        # percent within a minute, and the lines take a fraction of a second
        runs = {
            "line": lambda br=br, ends=ends: [es.fold_line(br, 0, "la", e) for e in ends],
            "both": lambda br=br, ends=ends: es.fold_line(br, 0, "la", list(ends)),
            "sweep": lambda las=las, param=param, to=to: _sweep(las, param, to),
            "dsweep": lambda las=las, param=param, to=to: _diagram_sweep(las, param, to),
        }
        times, outs = {k: [] for k in runs}, {}
        for _ in range(FOLD_REPEATS):
            for k, f in runs.items():
                outs[k], dt = timed(f)
                times[k].append(dt)
        lines, both, folds, dfolds = (outs[k] for k in runs)
        t_line, t_both, t_sweep, t_dsweep = (float(np.median(times[k])) for k in runs)
        diff = max(
            abs(c / ref[float(a)] - 1)
            for ref in (folds, dfolds)
            for ln in lines
            for a, c in zip(ln.along, ln.control, strict=True)
        )
        same = all(np.array_equal(a.control, b.control) for a, b in zip(lines, both, strict=True))
        print(
            f"{name} | {len(las)} | {t_line:.2f} | {t_both:.2f} (equal: {same}) | "
            f"{t_sweep:.2f} ({len(las)}) | {t_sweep / t_line:.1f}x | {t_dsweep:.2f} | "
            f"{t_dsweep / t_both:.1f}x | {diff:.1e}"
        )


if __name__ == "__main__":
    only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else None
    if only == "fold-line":
        fold_lines()
    elif only == "spectrum":
        spectra(quick="--quick" in sys.argv)
    elif only == "diagram":
        diagram_stability(quick="--quick" in sys.argv)
    else:
        main(quick="--quick" in sys.argv)
