"""Default meshes: shooting segments, RK4 steps per segment from rtol, and the node density
of a scene (graded at the poles and at the profile's transition)."""

from __future__ import annotations

import functools
import math

import numpy as np

from .._model import equations as eq
from .._model.scene import Kind


def default_segments(kind: Kind, sv: np.ndarray) -> int:
    """Initial shooting segments: 16, or more where the nematic coherence length is short:
    the q equation's modes grow like exp(l / lc) along a segment of length l, and with
    16 segments at lc = 0.02 (l ~ 11 lc) Newton from the sphere guess failed (graded
    pole chunks) or needed 29 damped steps (single pole segments); 24 or 32 segments
    converged in 11 and 7 (measured). Keeps l <= ~5 lc."""
    if not kind.nematic:
        return 16
    lc = float(np.min(np.asarray(sv[..., eq.IDX["lc"]])))
    need = math.ceil(math.pi / (5.0 * lc)) + 2
    return max(16, need + need % 2)


# The estimated error of the extrapolated solution at 8 RK4 steps a segment (16 segments,
# lc = 0.1) on the benchmark scenes (bending 5.6e-9, nematic 7e-6 with the factor 2),
# and its order (the three-level estimate falls 30-40x per halving of the steps): the
# first mesh is the coarsest this model says meets rtol, so that a default solve compiles
# and runs one kernel. Sharper shapes (measured: a sigmoid bending scene at zeta_c = 8,
# 1.4e-4 at 8 steps) miss it and are refined, at the cost of a second kernel.
_EXTRAP_ERR8 = {False: 1e-8, True: 7e-6}  # keyed by kind.nematic
EXTRAP_ORDER = 5.0


def default_steps(
    kind: Kind, sv: np.ndarray, segments: int, rtol: float | None = None, extrapolate: bool = True
) -> int:
    """Initial RK4 steps per segment, a power of two.

    Where the nematic coherence length is short, a step of the undeformed sphere's
    arclength (pi / (segments steps)) above ~0.4 lc makes Newton's first iterations from
    the sphere guess diverge (lc = 0.02: 16 steps fail, 32 converge; measured): at least
    that many.

    With `rtol` (solve_steady's first mesh): the coarsest mesh where the error model says
    the returned solution meets rtol. Extrapolated (the default): 8 steps and the model
    `_EXTRAP_ERR8` (8 / steps)^5. RK4 (`extrapolate=False`): at least 16 steps, and for
    the nematic kinds the RK4 error ~2e-5 at 16 steps falling like steps^-4."""
    lo = 8 if extrapolate else 16
    need = float(lo)
    if kind.nematic:
        lc = float(np.min(np.asarray(sv[..., eq.IDX["lc"]])))
        need = max(need, math.pi / (segments * 0.4 * lc))
    if rtol is not None:
        if extrapolate:
            need = max(need, 8.0 * (_EXTRAP_ERR8[kind.nematic] / rtol) ** (1 / EXTRAP_ORDER))
        elif kind.nematic:
            need = max(need, 16.0 * (2e-5 / rtol) ** 0.25)
    return max(lo, min(256, 2 ** math.ceil(math.log2(need - 1e-9))))


def default_density(kind: Kind, sv: np.ndarray):
    """Initial node density: concentrate nodes at a sigmoid's transition."""
    if kind.profile != "sigmoid":
        return None
    la = float(np.asarray(sv[..., eq.IDX["la"]]).mean())
    w = float(np.asarray(sv[..., eq.IDX["width"]]).mean())
    return _sigmoid_density(la, w)


@functools.lru_cache(maxsize=256)
def _sigmoid_density(la: float, w: float):
    # one function object per (la, width): the mesh cache keys on it
    return lambda t: 1.0 + 6.0 / np.cosh((t - la) / (4.0 * w)) ** 2
