"""Helpers shared by the dynamics tests (not a test module)."""

import numpy as np


def neck_node(f):
    """Index of the neck in a final state `f` (a dict with x at the nodes): the smallest
    interior local minimum of x (not merely the smallest x off the poles, which may be a
    node next to a pole)."""
    x = f["x"]
    i = 1 + np.flatnonzero((x[1:-1] <= x[:-2]) & (x[1:-1] < x[2:]))
    assert i.size, "no interior minimum of x"
    return int(i[np.argmin(x[i])])
