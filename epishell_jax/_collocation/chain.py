"""Orthogonal cyclic reduction of a chain of linear relations between neighbouring nodes,
E_k y_k + F_k y_{k+1} = g_k, and the back substitution that recovers the nodes: the O(N)
work, O(log N) depth core of the structured velocity solve (`velocity._structured_solve`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def cyclic_reduction(E, F, g):
    """Reduce the chain of relations E_k y_k + F_k y_{k+1} = g_k (k = 0 .. m-1; E, F
    (m, 6, 6), g (m, 6, c)) to one relation between y_0 and y_m, by orthogonal cyclic
    reduction (S. J. Wright, "Stable parallel algorithms for two-point boundary value
    problems", SIAM J. Sci. Stat. Comput. 13, 1992): each level pairs neighbouring
    relations and eliminates their shared node with a QR factorisation of its two
    column blocks, all pairs of a level in one batched call. log2 m levels instead of m
    sequential small eliminations: on a CPU, where every small operation costs a few
    microseconds of dispatch, this is what makes the solve cheap.

    Returns the reduced relation (E, F, g) (6 rows) and the levels' data for
    `back_substitute`."""
    m = E.shape[0]
    nodes = np.arange(m + 1)  # the node index of each relation's left end, and the last
    levels = []
    while m > 1:
        p = m // 2
        Ea, Fa, ga = E[0 : 2 * p : 2], F[0 : 2 * p : 2], g[0 : 2 * p : 2]
        Eb, Fb, gb = E[1 : 2 * p : 2], F[1 : 2 * p : 2], g[1 : 2 * p : 2]
        Cm = jnp.concatenate([Fa, Eb], axis=1)  # (p, 12, 6): the shared node's columns
        Q, _ = jnp.linalg.qr(Cm, mode="complete")
        QT = jnp.swapaxes(Q, 1, 2)
        zero = jnp.zeros_like(Ea)
        L = QT @ jnp.concatenate([Ea, zero], axis=1)
        R = QT @ jnp.concatenate([zero, Fb], axis=1)
        U = QT @ Cm
        t = QT @ jnp.concatenate([ga, gb], axis=1)
        # rows 0..5: U y_mid + L y_left + R y_right = t (kept for the back substitution);
        # rows 6..11 are free of y_mid: the new relation between y_left and y_right
        left, mid, right = nodes[0 : 2 * p : 2], nodes[1 : 2 * p : 2], nodes[2 : 2 * p + 1 : 2]
        levels.append((left, mid, right, U[:, :6], L[:, :6], R[:, :6], t[:, :6]))
        E2, F2, g2 = L[:, 6:], R[:, 6:], t[:, 6:]
        if m % 2:  # the unpaired last relation passes to the next level unchanged
            E2 = jnp.concatenate([E2, E[-1:]], axis=0)
            F2 = jnp.concatenate([F2, F[-1:]], axis=0)
            g2 = jnp.concatenate([g2, g[-1:]], axis=0)
            nodes = np.concatenate([nodes[0 : 2 * p + 1 : 2], nodes[-1:]])
        else:
            nodes = nodes[0 : 2 * p + 1 : 2]
        E, F, g, m = E2, F2, g2, E2.shape[0]
    return (E[0], F[0], g[0]), (levels, int(nodes[-1]))


def back_substitute(levels_data, y_first, y_last):
    """The node values y_0 .. y_m of the chain reduced by `cyclic_reduction`, from the
    two end values (each (6, c)): the eliminated nodes level by level, finest last."""
    levels, m = levels_data
    Y = jnp.zeros((m + 1, *y_first.shape)).at[0].set(y_first).at[m].set(y_last)
    for left, mid, right, U, L, R, t in reversed(levels):
        rhs = t - L @ Y[left] - R @ Y[right]
        Y = Y.at[mid].set(jax.scipy.linalg.solve_triangular(U, rhs, lower=False))
    return Y
