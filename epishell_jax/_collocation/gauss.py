"""The 3-stage Gauss-Legendre collocation tableau shared by the velocity BVP and the
nematic field (order 6 at the nodes for regular problems)."""

import math

import numpy as np

_r15 = math.sqrt(15.0)
GAUSS_C = np.array([0.5 - _r15 / 10, 0.5, 0.5 + _r15 / 10])
GAUSS_B = np.array([5 / 18, 4 / 9, 5 / 18])
GAUSS_A = np.array(
    [
        [5 / 36, 2 / 9 - _r15 / 15, 5 / 36 - _r15 / 30],
        [5 / 36 + _r15 / 24, 2 / 9, 5 / 36 - _r15 / 24],
        [5 / 36 + _r15 / 30, 2 / 9 + _r15 / 15, 5 / 36],
    ]
)
