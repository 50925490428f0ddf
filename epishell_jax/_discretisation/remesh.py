"""Moving the shooting nodes at a fixed count: equidistribution of the RK4 error.

A branch that develops a narrow neck or a thin tube needs short segments there and long
ones elsewhere (DESIGN.md, point 4). With the same number of RK4 steps n in every
segment, the local error of segment k is err_k ~ C_k h_k^5 n^-4, so the density
rho_k = (err_k)^(1/5) / h_k (per unit of the mesh coordinate t) is what an equal share of
error per segment needs: new nodes equidistribute the integral of rho. The pole segments
(the nematic kinds' pole chunks) keep their lengths (their grids are geometric); the
array sizes do not change.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def monitor_density(nodes: np.ndarray, seg_error: np.ndarray, floor: float = 0.05, pole: int = 1):
    """A piecewise-constant density on [nodes[pole], nodes[-1 - pole]] from per-segment
    errors (the `pole` segments of each pole region excluded); neighbours differ by at
    most a factor 3 (smooth grading)."""
    inner = slice(pole, len(nodes) - 1 - pole)
    edges = nodes[pole : len(nodes) - pole]
    h = np.diff(edges)
    err = np.maximum(np.asarray(seg_error)[inner], 1e-300)
    rho = err**0.2 / h
    rho = np.maximum(rho, floor * rho.max())
    for _ in range(len(rho)):  # grading: at most x3 between neighbours
        lo = np.maximum(np.r_[rho[1:], 0.0], np.r_[0.0, rho[:-1]]) / 3.0
        if np.all(rho >= lo):
            break
        rho = np.maximum(rho, lo)
    return edges, rho


def density_function(edges: np.ndarray, rho: np.ndarray):
    def density(t):
        k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(rho) - 1)
        return rho[k]

    return density


def uneven(seg_error: np.ndarray, nodes: np.ndarray, ratio: float = 4.0, pole: int = 1) -> bool:
    """Whether moving nodes would pay: the interior densities differ by more than ratio."""
    _, rho = monitor_density(nodes, seg_error, floor=0.0, pole=pole)
    return bool(rho.max() > ratio * rho.min())


def transfer(t_old: np.ndarray, y_old: np.ndarray, split: bool, t_new: np.ndarray):
    """Cubic interpolation in t of dense states (M, n+1, dim) onto new node positions,
    half by half (states jump at the split node t = 1)."""
    M = t_old.shape[0]
    halves = [range(M)] if not split else [range(M // 2), range(M // 2, M)]
    out = np.empty((len(t_new), y_old.shape[-1]))
    for h, segs in enumerate(halves):
        tt = np.concatenate([t_old[k] for k in segs])
        yy = np.concatenate([y_old[k] for k in segs])
        order = np.argsort(tt, kind="stable")
        tt, yy = tt[order], yy[order]
        keep = np.concatenate([[True], np.diff(tt) > 1e-14])
        tt, yy = tt[keep], yy[keep]
        if split:
            sel = (t_new < 1.0) if h == 0 else (t_new >= 1.0)
        else:
            sel = np.ones(len(t_new), bool)
        out[sel] = CubicSpline(tt, yy, axis=0)(t_new[sel])
    return out
