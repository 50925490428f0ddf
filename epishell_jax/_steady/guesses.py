"""Starting guesses: the sphere of the scene's volume (with the nematic sphere's q), a
given state carried to another mesh, a stacked batch of guesses."""

from __future__ import annotations

import math

import numpy as np

from .._discretisation.shooting import ShootingProblem
from .._model import equations as eq
from .._model.equations import L0, V0, Layout
from .._model.nematic_sphere import sphere_nematic
from .state import SteadyState


def sphere_guess(prob: ShootingProblem, sv: np.ndarray, mesh) -> np.ndarray:
    """Unknowns of the unit sphere (the undeformed shell) on this mesh."""
    lay = prob.layout
    la = float(sv[eq.IDX["la"]])
    lc = float(sv[eq.IDX["lc"]])
    theta = {"L": L0, "fc": 0.0, "L1": la * L0, "P": 0.0}
    sphere_q = None
    if lay.kind.nematic:
        sphere_q = sphere_nematic(lc)
        if sphere_q is not None:
            theta["W0"], theta["WL"] = sphere_q[3], sphere_q[4]
        else:
            # q ~ 1 in the bulk, ~ s^2 at the poles (defect cores of size ~ lc)
            a = 1.0 / (2.0 * lc**2)
            theta["W0"] = theta["WL"] = 2 * a / 2.0
    t_nodes = mesh.nodes[1:-2]
    s = t_to_s(t_nodes, lay.kind.split, L0, la * L0)
    Y = np.stack([sphere_state(lay, si, lc, sphere_q) for si in s])
    return np.concatenate(
        [[theta[k] for k in lay.params], [0.0, 2.0], [0.0, 0.0, 2.0, 2.0], Y.reshape(-1)]
    )


def t_to_s(t, split, L, L1):
    if not split:
        return L * t
    return np.where(t <= 1.0, L1 * t, L1 + (L - L1) * (t - 1.0))


def _nematic_guess(s, lc):
    """A smooth profile, 0 with zero slope at both poles, ~1 in the bulk."""
    a = 1.0 / (2.0 * lc**2)
    gs, gn = np.tanh(0.5 * a * s**2), np.tanh(0.5 * a * (L0 - s) ** 2)
    # d/ds tanh(a s^2 / 2) = a s sech^2 = a s (1 - tanh^2): no overflow for small lc
    q = gs * gn
    dq = a * s * (1 - gs**2) * gn - gs * a * (L0 - s) * (1 - gn**2)
    return q, dq


def sphere_state(lay: Layout, s: float, lc: float, sphere_q=None) -> np.ndarray:
    vals = {
        "tss": 0.0,
        "tns": 0.0,
        "C": 2.0,
        "psi": s,
        "x": math.sin(s),
        "z": 1.0 - math.cos(s),
        "s0": s,
        "I": 0.0,
        "v": V0 * (2.0 + math.cos(s)) * math.sin(s / 2) ** 4,
    }
    if lay.kind.nematic:
        if sphere_q is not None:
            ss, qq, ww = sphere_q[:3]
            q, w = np.interp(s, ss, qq), np.interp(s, ss, ww)
        else:
            q, w = _nematic_guess(np.asarray(s), lc)
        vals["q"], vals["w"] = float(q), float(w)
    return np.array([vals[k] for k in lay.state])


def guess_vector(prob, mesh, mcfg, sv, guess, batch):
    """Initial unknowns (batch, N) or (N,) from a previous solution or the sphere."""
    if guess is None:
        if batch is None:
            return sphere_guess(prob, np.asarray(sv), mesh)
        # the sphere depends on la and lc only: lanes that share them share it (a batch
        # over an activity: 64 Python sphere guesses were ~2.5 % of a 64-lane solve)
        sv = np.asarray(sv)
        keys = [(float(sv[b, eq.IDX["la"]]), float(sv[b, eq.IDX["lc"]])) for b in range(batch)]
        made = {}
        for b, k in enumerate(keys):
            if k not in made:
                made[k] = sphere_guess(prob, sv[b], mesh)
        return np.stack([made[k] for k in keys])
    if not isinstance(guess, SteadyState):
        raise ValueError("guess must be a SteadyState (a previous solution) or None")
    if guess.kind != prob.layout.kind:
        raise ValueError(f"guess is of another kind of scene ({guess.kind}) than the scene")
    if guess.batched and batch is None:
        raise ValueError("guess is batched but the scene is not")
    if batch is not None and not guess.batched:
        return np.stack([guess_vector(prob, mesh, mcfg, sv[b], guess, None) for b in range(batch)])
    if guess.mesh == mcfg:
        # numpy, like a sphere guess: a kernel's (committed) output array as input would
        # make jit lower and compile the kernel a second time
        return np.asarray(guess.z)
    if guess.batched:
        return np.stack(
            [guess_vector(prob, mesh, mcfg, sv[b], guess[b], None) for b in range(batch)]
        )
    return remesh_guess(prob, mesh, guess)


def remesh_guess(prob, mesh, g: SteadyState) -> np.ndarray:
    """Interpolate a solution on another mesh onto this mesh's nodes (in t)."""
    lay = prob.layout
    t = np.asarray(g.t_grid)
    y = np.asarray(g.y_grid)
    M = t.shape[0]
    halves = [range(M)] if not lay.kind.split else [range(M // 2), range(M // 2, M)]
    tn = mesh.nodes[1:-2]
    Y = np.empty((len(tn), lay.n))
    for h, segs in enumerate(halves):
        tt = np.concatenate([t[k] for k in segs])
        yy = np.concatenate([y[k] for k in segs])
        order = np.argsort(tt, kind="stable")
        tt, yy = tt[order], yy[order]
        sel = (
            (tn < 1.0)
            if (lay.kind.split and h == 0)
            else (tn >= 1.0)
            if lay.kind.split
            else np.ones(len(tn), bool)
        )
        for c in range(lay.n):
            Y[sel, c] = np.interp(tn[sel], tt, yy[:, c])
    # the global parameters and pole unknowns lead z on every mesh
    head = np.asarray(g.z)[: prob.p + prob.n_pole]
    return np.concatenate([head, Y.reshape(-1)])
