"""Profiles of a steady state on a uniform grid in s (numpy, outside jit).

Between the integration points the state is the cubic Hermite interpolant of the values
and of their derivatives, the right-hand side of the shape equations at each point: its
error is O(h^4) on every step, like RK4's, and it is local, so a coarse step next to L1
or to a pole does not spoil its neighbours (a cubic spline through the values alone was
off by up to 3e-5 in t_s^s just after L1 at 8 steps a segment).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.interpolate import CubicHermiteSpline

from .._model import equations as eq


def _halves(state):
    lay = state.layout
    s = np.asarray(state.s_grid)
    y = np.asarray(state.y_grid)
    M = s.shape[0]
    y0, yL = np.asarray(state.y_south), np.asarray(state.y_north)
    if lay.kind.split:
        parts = [(range(M // 2), 1.0, y0, None), (range(M // 2, M), 0.0, None, yL)]
    else:
        parts = [(range(M), 1.0, y0, yL)]
    out = []
    for segs, region, first, last in parts:
        ss = [s[k] if i == 0 else s[k][1:] for i, k in enumerate(segs)]
        yy = [y[k] if i == 0 else y[k][1:] for i, k in enumerate(segs)]
        ss, yy = np.concatenate(ss), np.concatenate(yy)
        if first is not None:
            ss, yy = np.concatenate([[0.0], ss]), np.concatenate([first[None], yy])
        if last is not None:
            ss, yy = np.concatenate([ss, [float(state.L)]]), np.concatenate([yy, last[None]])
        keep = np.concatenate([[True], np.diff(ss) > 1e-14])
        out.append((ss[keep], yy[keep], region))
    return out


#: the shape equations' right-hand side, one compiled call (op by op it was ~25 ms of
#: dispatch a sampled state), on the points padded to a power of two (a compilation
#: for each padded length, not for each state's point count)
_shape_rhs = jax.jit(eq.shape_rhs, static_argnums=0)


def _padded_rhs(lay, y, theta, region, sv) -> np.ndarray:
    n = y.shape[0]
    size = max(64, 1 << (n - 1).bit_length())
    y = np.concatenate([y, np.repeat(y[-1:], size - n, axis=0)])
    return np.asarray(_shape_rhs(lay, jnp.asarray(y), theta, region, sv))[:n]


def _slopes(state, ss, yy, region) -> np.ndarray:
    """d y / d s at the points (ss, yy) of one half: the shape equations' right-hand
    side; at the pole points themselves (x = 0, where it is singular) the slope at the
    next point, eps L away (the interpolant's error there is O(eps^2))."""
    lay = state.layout
    theta = jnp.asarray(np.asarray(state.z)[: len(lay.params)])
    nb = np.arange(len(ss))
    pole = np.abs(yy[:, lay.i("x")]) < 1e-12
    nb[pole & (nb == 0)] = 1
    nb[pole & (nb == len(ss) - 1)] = len(ss) - 2
    return _padded_rhs(lay, yy[nb], theta, jnp.asarray(float(region)), state.scene.values())


def half_interpolants(state) -> list:
    """[(interpolant, region, (s_lo, s_hi))] per side of L1 (one without a split): the
    cubic Hermite interpolant of the dense output in s, on [s_lo, s_hi]."""
    out = []
    for ss, yy, region in _halves(state):
        out.append(
            (
                CubicHermiteSpline(ss, yy, _slopes(state, ss, yy, region), axis=0),
                region,
                (ss[0], ss[-1]),
            )
        )
    return out


def sample_state(state, n: int) -> dict:
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    lay = state.layout
    L = float(state.L)
    s_out = np.linspace(0.0, L, n)
    Y = np.empty((n, lay.n))
    reg = np.empty(n)
    L1 = float(state.L1) if lay.kind.split else None
    for h, (interp, region, _) in enumerate(half_interpolants(state)):
        if L1 is None:
            sel = np.ones(n, bool)
        else:
            sel = s_out < L1 if h == 0 else s_out >= L1
        Y[sel] = interp(s_out[sel])
        reg[sel] = region
    d = {name: Y[:, i] for i, name in enumerate(lay.state)}
    x, psi, C = d["x"], d["psi"], d["C"]
    pole = np.abs(x) < 1e-12
    x[pole] = 0.0
    cpp = np.where(pole, 0.5 * C, np.sin(psi) / np.where(pole, 1.0, x))
    q = d.get("q", np.zeros(n))
    sv = np.asarray(state.scene.values())
    u = np.asarray(eq.strain(lay, Y, reg, sv))
    return {
        "s": s_out,
        "x": x,
        "z": d["z"],
        "psi": psi,
        "C": C,
        "Css": C - cpp,
        "Cpp": cpp,
        "tss": d["tss"],
        "tns": d["tns"],
        "q": q,
        "s0": d["s0"],
        "u": u,
    }
