"""Multiple-shooting meshes: segment nodes and the fixed-step grids inside segments.

A mesh holds no physics. The normalised coordinate t runs over [0, T] with T = 1, or
T = 2 for a split interval (t in [0, 1] is [0, L1], t in [1, 2] is [L1, L]). Segment k
covers [nodes[k], nodes[k+1]]; every segment is integrated forward except the last,
which starts at the north pole and runs backward, so that the singular modes of the
regular singular point at each pole decay along the integration.

The pole segments start at eps (in t) from the pole and use geometric steps (ratio 2)
until the step reaches the interior step, so that h <= s near the pole, where the
equations have rates ~ 1/s.

`fine_poles` (the nematic kinds, whose order parameter has the pole modes s^(+-2), rates
~ 2/s): the pole regions are graded finer, geometrically with ratio 4^(1/n) from eps to
eps 4^c, and cut into c shooting segments of n steps at each pole, the chunk nodes at
eps 4^j (j = 1 .. c - 1) from the pole. The innermost chunk at the north pole runs
backward from the series, the others forward like the interior segments (each chunk
spans a factor 4 in the distance to the pole, so its pole modes grow by at most 16 across
it). c is chosen so that the last geometric step is about the interior step; it depends
only on `segments`, `eps` and the split, not on `steps`, so refining the steps keeps the
nodes (and at every n the grid is the same smooth grading, refined: the pole resolution
converges at the method's order). `segments` counts each pole region as one segment:
the shooting problem has `segments + 2 (c - 1)` (`MultipleShooting.total`). A single
pole segment of 8 n substeps instead (the pole's resolution) would be 128 sequential RK4
steps at n = 16 against the interior's 16: most of a nematic solve's time.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np


def _pole_ratio(n: int, reach: float = 0.0) -> float:
    """Geometric ratio of the pole grid: 2 at 16 steps, -> 1 as 2^(16/n) when refined,
    so that the pole steps (h/s ~ ln r) shrink like the interior ones and the pole
    segment converges at the method's order.

    Below 16 steps, ratio 2 may not reach the interior step: at 8 steps from eps = 1e-5
    the grid ends 2.6e-3 from the pole while the interior step is ~9e-3, so the last
    interior segment's final steps are ~3.5 times their distance to the pole. Integrated
    forward towards the north pole, that segment then admits a spurious discrete root
    (measured: the free-volume sphere at la = 1, zeta = 10, L off by 1.1e-5 with an
    estimate of 2.9e-8). So the ratio grows until the last geometric step reaches
    `reach` (the interior step over eps): r^(n - 1) (r - 1) >= reach."""
    r = 2.0 ** (16.0 / max(n, 16))
    if reach > 0.0 and r ** (n - 1) * (r - 1.0) < reach:
        lo, hi = r, 2.0 * r
        while hi ** (n - 1) * (hi - 1.0) < reach:
            hi *= 2.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if mid ** (n - 1) * (mid - 1.0) < reach else (lo, mid)
        r = hi
    return r


def _pole_grid(eps: float, h: float, n: int) -> np.ndarray:
    """n steps from eps: geometric (`_pole_ratio`) up to step h, then uniform steps h."""
    return _pole_grid_cached(float(eps), float(h), int(n)).copy()


@functools.lru_cache(maxsize=4096)
def _pole_grid_cached(eps: float, h: float, n: int) -> np.ndarray:
    r = _pole_ratio(n, h / eps)
    p = [eps]
    for _ in range(n):
        step = min((r - 1.0) * p[-1], h)
        p.append(p[-1] + step)
    return np.asarray(p)


def _fit_pole_grid(eps: float, length: float, n: int) -> np.ndarray:
    """Offsets (from the start) of a pole grid of n steps covering `length`."""
    return _fit_pole_grid_cached(float(eps), float(length), int(n)).copy()


# meshes are rebuilt for every solve (warm starts included): without the caches the
# bisection below was ~4 ms of a 9 ms warm solve
@functools.lru_cache(maxsize=4096)
def _fit_pole_grid_cached(eps: float, length: float, n: int) -> np.ndarray:
    lo, hi = 0.0, length
    for _ in range(200):
        h = 0.5 * (lo + hi)
        if _pole_grid(eps, h, n)[-1] - eps > length:
            hi = h
        else:
            lo = h
    g = _pole_grid(eps, lo, n) - eps
    if g[-1] < 0.999 * length:
        raise ValueError("eps too small for this number of steps per segment")
    return g * (length / g[-1])


@dataclass(frozen=True)
class MultipleShooting:
    """Discretisation: `segments` shooting segments of `steps` RK4 steps each.

    **Arguments:**

    - `segments`: number of shooting segments (even, >= 4).
    - `steps`: RK4 steps per segment (even, >= 4); the error estimate compares with
      `steps / 2` (step doubling).
    - `eps`: distance of the pole segments' start from the pole, in units of the
      interval's arclength (L, or L1 and L - L1 for a split interval).
    """

    segments: int = 16
    steps: int = 16
    eps: float = 1e-5

    def __post_init__(self):
        seg = self.segments
        if not isinstance(seg, int | np.integer) or seg < 4 or seg % 2:
            raise ValueError(f"segments must be an even integer >= 4, got {self.segments!r}")
        if not isinstance(self.steps, int | np.integer) or self.steps < 4 or self.steps % 2:
            raise ValueError(f"steps must be an even integer >= 4, got {self.steps!r}")
        if not (0 < self.eps < 1e-2):
            raise ValueError(f"eps must be in (0, 1e-2), got {self.eps!r}")

    def pole_chunks(self, fine: bool, split: bool) -> int:
        """Shooting segments in each pole region: 1, or c for `fine` poles."""
        if not fine:
            return 1
        return _chunks(int(self.segments), float(self.eps), bool(split))

    def total(self, fine: bool, split: bool) -> int:
        """The number of shooting segments of the discretisation (pole chunks included)."""
        return int(self.segments) + 2 * (self.pole_chunks(fine, split) - 1)

    def build(self, split: bool, density=None, fine_poles: bool = False, nodes=None) -> MeshArrays:
        """Node positions and step grids (numpy, outside jit).

        `density(t)` (optional) is a positive function on [0, T]: interior nodes are placed
        so that each interior segment holds an equal share of its integral. `nodes`
        (optional, (M + 1,)) gives the node positions directly (e.g. moved nodes).
        """
        if nodes is not None:
            return self._grids(np.asarray(nodes, dtype=float), split, bool(fine_poles))
        # warm solves rebuild the same mesh every call: built meshes are cached (their
        # arrays are read-only); `density` is keyed by identity (see _steady)
        return _built(self, bool(split), density, bool(fine_poles))

    def _build(self, split: bool, density, fine: bool) -> MeshArrays:
        M, n, eps = self.segments, self.steps, self.eps
        c = self.pole_chunks(fine, split)
        halves = [(0.0, 1.0)] if not split else [(0.0, 1.0), (1.0, 2.0)]
        m_half = M // len(halves)
        nodes: list[float] = []
        for hi, (a, b) in enumerate(halves):
            south = hi == 0
            north = hi == len(halves) - 1
            n_pole = int(south) + int(north)
            # interior segment length d: (m_half - n_pole) d + sum(pole lengths) = b - a
            # the pole region's length beyond eps (fine poles: the chunks, fixed)
            pole_len = (
                (lambda d: eps * (4.0**c - 1))
                if fine
                else (lambda d: _pole_grid(eps, d / n, n)[-1] - eps)
            )
            d = (b - a) / m_half
            for _ in range(50):
                d_new = ((b - a) - n_pole * (pole_len(d) + eps)) / (m_half - n_pole)
                if abs(d_new - d) < 1e-15:
                    break
                d = d_new
            ell = pole_len(d)
            lo = a + eps + ell if south else a
            hi_ = b - eps - ell if north else b
            inner = m_half - n_pole
            if density is None:
                pts = np.linspace(lo, hi_, inner + 1)
            else:
                tt = np.linspace(lo, hi_, 2001)
                cum = np.concatenate(
                    [[0.0], np.cumsum(0.5 * (density(tt[1:]) + density(tt[:-1])) * np.diff(tt))]
                )
                pts = np.interp(np.linspace(0, cum[-1], inner + 1), cum, tt)
            chunks = eps * 4.0 ** np.arange(c)  # chunk starts' distances from the pole
            seg_nodes = (
                ((list(a + chunks)) if south else [])
                + list(pts)
                + (list(b - chunks[::-1]) if north else [])
            )
            if nodes:
                seg_nodes = seg_nodes[1:]
            nodes.extend(seg_nodes)
        return self._grids(np.asarray(nodes), split, fine)

    def _grids(self, nodes_arr, split, fine) -> MeshArrays:
        M, n, eps = self.total(fine, split), self.steps, self.eps
        c = self.pole_chunks(fine, split)
        if len(nodes_arr) != M + 1:
            raise ValueError(f"nodes: {M + 1} positions expected, got {len(nodes_arr)}")
        T = 2.0 if split else 1.0
        grids = np.empty((M, n + 1))
        geo = np.arange(n + 1) / n
        for k in range(M):
            a, b = nodes_arr[k], nodes_arr[k + 1]
            if k == 0 and not fine:
                g = a + _fit_pole_grid(eps, b - a, n)
            elif k == M - 1 and not fine:
                g = b - _fit_pole_grid(eps, b - a, n)  # backward from the north pole
            elif k < c:  # south chunk: geometric in the distance from t = 0
                g = a * (b / a) ** geo
            elif k == M - 1:  # innermost north chunk, backward from the north pole
                g = T - (T - b) * ((T - a) / (T - b)) ** geo
            elif k >= M - c:  # north chunk, forward: geometric in the distance to t = T
                g = T - (T - a) * ((T - b) / (T - a)) ** geo
            else:
                g = np.linspace(a, b, n + 1)
            grids[k] = g
        half = (
            (0.5 * (nodes_arr[:-1] + nodes_arr[1:]) > 1.0).astype(np.int32)
            if split
            else np.zeros(M, np.int32)
        )
        return MeshArrays(
            nodes=nodes_arr,
            grids=grids,
            half=half,
            T=T,
            split=split,
            split_node=M // 2 if split else -1,
            chunks=c,
        )


@functools.lru_cache(maxsize=1024)
def _chunks(segments: int, eps: float, split: bool) -> int:
    """Pole chunks c for fine poles: the geometric grading (ratio 4^(1/n), n -> infinity)
    ends where its step, ln 4 eps 4^c / n, is the interior step d / n."""
    m_half = segments // (2 if split else 1)
    n_pole = 1 if split else 2
    c = 1
    for _ in range(20):
        d = (1.0 - n_pole * eps * 4.0**c) / (m_half - n_pole)
        c_new = max(1, int(round(math.log(d / (math.log(4.0) * eps), 4.0))))
        if c_new == c:
            break
        c = c_new
    while c > 1 and n_pole * eps * 4.0**c >= 0.5:  # a very coarse eps: keep an interior
        c -= 1
    return c


@functools.lru_cache(maxsize=256)
def _built(mcfg: MultipleShooting, split: bool, density, fine: bool) -> MeshArrays:
    mesh = mcfg._build(split, density, fine)
    for a in (mesh.nodes, mesh.grids, mesh.half):
        a.setflags(write=False)
    return mesh


@dataclass(frozen=True)
class MeshArrays:
    nodes: np.ndarray  # (M + 1,) in t; nodes[0] = eps, nodes[-1] = T - eps
    grids: np.ndarray  # (M, n + 1) integration points of each segment, in its direction
    half: np.ndarray  # (M,) 0 on [0, L1] (or the whole interval), 1 on [L1, L]
    T: float
    split: bool
    split_node: int
    chunks: int = 1  # shooting segments in each pole region (fine poles: > 1)
