"""How many shooting segments a shape needs: segment length against the local radius of
curvature.

Along a segment of length l the shape equations' modes grow like exp(l / R), R the
smaller principal radius of curvature (a tube of radius r: R = r), and Newton's basin
and the block elimination's conditioning shrink with that growth. The tube study
(benchmarks/README.md) found l / R <= ~3 adequate: the la = 1 nematic bending tube needs
more than 16 segments past zeta_cn ~ -14 (16 fail there, 48 reach -20), 128 at -40, 512
at -60. So a shape needs about (integral of max(|C_s^s|, |C_phi^phi|) ds) / 3 segments
on each side of L1, rounded up to a power of two (few distinct compiled kernels).
"""

from __future__ import annotations

import numpy as np

from .sampling import _halves

# the largest segment length over the smaller radius of curvature, l / R
MAX_LENGTH_OVER_RADIUS = 3.0
MAX_SEGMENTS = 1024


def _kappa_integral(ss, yy, lay) -> float:
    x, psi, C = yy[:, lay.i("x")], yy[:, lay.i("psi")], yy[:, lay.i("C")]
    # C_phi^phi = sin(psi) / x; at the poles (x = 0) it equals C_s^s = C / 2
    inner = np.abs(x) > 1e-12
    cpp = np.where(inner, np.sin(psi) / np.where(inner, x, 1.0), 0.5 * C)
    kappa = np.maximum(np.abs(C - cpp), np.abs(cpp))
    return float(np.sum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(ss)))


def curvature_integral(state) -> list[float]:
    """Integral of max(|C_s^s|, |C_phi^phi|) ds over each side of L1 (one value without
    a split) of a single steady state (numpy, outside jit)."""

    return [_kappa_integral(ss, yy, state.layout) for ss, yy, _ in _halves(state)]


def curvature_integral_dense(lay, t, s, y) -> list[float]:
    """The same from dense states y (M, n+1, dim) at mesh coordinates t and arclengths s
    (M, n+1) in any order (a continuation lane's)."""
    t, s, y = t.reshape(-1), s.reshape(-1), y.reshape(-1, y.shape[-1])
    order = np.argsort(t, kind="stable")
    t, s, y = t[order], s[order], y[order]
    halves = [t <= 1.0, t > 1.0] if lay.kind.split else [np.ones(len(t), bool)]
    return [_kappa_integral(s[h], y[h], lay) for h in halves if np.count_nonzero(h) > 1]


def segments_needed(per_half: list[float], at_least: int) -> int:
    """`at_least` doubled until l / R <= `MAX_LENGTH_OVER_RADIUS` for the curvature
    integrals `per_half` (at most `MAX_SEGMENTS`)."""
    need = len(per_half) * max(per_half) / MAX_LENGTH_OVER_RADIUS if per_half else 0.0
    seg = int(at_least)
    while seg < need and 2 * seg <= MAX_SEGMENTS:
        seg *= 2
    return seg


def segments_for_shape(state, at_least: int = 16) -> int:
    """The shooting segments (`at_least` times a power of two, at most
    `MAX_SEGMENTS`) that keep l / R <= `MAX_LENGTH_OVER_RADIUS` on the shape of `state`
    (a single or batched `SteadyState`: the most any lane needs)."""
    states = [state[i] for i in range(len(state))] if state.batched else [state]
    seg = int(at_least)
    for st in states:
        if bool(np.all(np.isfinite(np.asarray(st.y_grid)))):
            seg = max(seg, segments_needed(curvature_integral(st), at_least))
    return seg
