"""Closed-form results of the paper that the numerics are checked and drawn against."""

from __future__ import annotations

import numpy as np


def ideal_neck_curve(la: np.ndarray) -> np.ndarray:
    """App. "Analytical solution for the free volume case": delta zeta_c R0 / kappa of
    the ideal neck, the outward branch for la > 1/2 and the inward one below."""
    c = np.cos(np.pi * np.asarray(la, dtype=float))
    a, b = np.sqrt(2 / (1 + c)), np.sqrt(2 / (1 - c))
    return np.where(np.asarray(la) > 0.5, 4 * (a - b), 4 * (a + b))
