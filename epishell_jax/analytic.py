"""Closed-form results of the paper, to check and draw numerical results against
(R0 = kappa = 1; numpy in, numpy out):

- `ideal_neck_curve(la)`: the bending-moment difference of the ideal neck (two spheres
  with u = 0), App. "Analytical solution for the free volume case";
- `cylinder_radius(zeta_cn)`, `cylinder_length(zeta_cn, la)`: the nematic-bending tube,
  eq:cylinder_radius and eq:cylinder_length;
- `rescaled_active_fraction(la, dzeta, K)`: l_a' / L of a tension jump, eq:tension_R and
  eq:tension_la (App. "Patterned isotropic tension", free volume);
- `disc_radius(lc)`, `flat_nematic_prediction(ut, K, lc)`: the bilayered disc of an
  extensile nematic tension, App. "Active nematic tension and bilayered disc"
  (eq:appendix_flat_nematic_prediction).

    from epishell_jax import analytic
    analytic.cylinder_radius(-20.0)  # 0.1
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ideal_neck_curve",
    "cylinder_radius",
    "cylinder_length",
    "rescaled_active_fraction",
    "disc_radius",
    "flat_nematic_prediction",
    "BETA0",
    "BETA2",
]


def ideal_neck_curve(la: np.ndarray) -> np.ndarray:
    """App. "Analytical solution for the free volume case": delta zeta_c R0 / kappa of
    the ideal neck, the outward branch for la > 1/2 and the inward one below."""
    c = np.cos(np.pi * np.asarray(la, dtype=float))
    a, b = np.sqrt(2 / (1 + c)), np.sqrt(2 / (1 - c))
    return np.where(np.asarray(la) > 0.5, 4 * (a - b), 4 * (a + b))


def cylinder_radius(zeta_cn):
    """eq:cylinder_radius: the radius R_c = 2 kappa / |zeta_cn| of the tube that a
    nematic bending moment zeta_cn < 0 forms (C_phi^phi = -zeta_cn / 2)."""
    return 2.0 / np.abs(np.asarray(zeta_cn, dtype=float))


def cylinder_length(zeta_cn, la):
    """eq:cylinder_length: the tube length L_c = (|zeta_cn| / 2)(1 - cos(pi la)), the
    active area 2 pi (1 - cos(pi la)) (conserved, u = 0) rolled into radius R_c."""
    return -np.asarray(zeta_cn, dtype=float) / 2 * (1 - np.cos(np.asarray(la) * np.pi))


def rescaled_active_fraction(la, dzeta, K=1000.0, zeta0=0.0):
    """l_a' / L of the spherical steady state of a tension jump `dzeta` on the cap
    s0 < la L0 (free volume), eq:tension_R and eq:tension_la: the strain is u(0) =
    -(zeta0 + dzeta) / 2K in the cap and u(L) = -zeta0 / 2K outside (dzeta < 2K)."""
    la0 = np.pi * np.asarray(la, dtype=float)
    u0, uL = -(zeta0 + np.asarray(dzeta, dtype=float)) / (2 * K), -zeta0 / (2 * K)
    R = np.sqrt(0.5 * np.cos(la0) * (uL - u0) + 1 + 0.5 * (u0 + uL))
    la_p = R * np.arccos(1 + (1 + u0) / R**2 * (np.cos(la0) - 1))
    return la_p / (np.pi * R)


#: the smallest positive zero of J_2' (the disc radius R_d -> sqrt(2) lc BETA0;
#: scipy.optimize.brentq(lambda b: scipy.special.jvp(2, b), 2.5, 3.5))
BETA0 = 3.0542369282271404
#: the constant of eq:appendix_flat_nematic_prediction
BETA2 = 1.27


def disc_radius(lc):
    """The asymptotic radius R_d = sqrt(2) lc beta0 of the bilayered disc."""
    return math.sqrt(2) * np.asarray(lc, dtype=float) * BETA0


def flat_nematic_prediction(ut, K, lc):
    """eq:appendix_flat_nematic_prediction: the separation over radius, 2h / R_d, of the
    bilayered disc with rim strain `ut` (kappa = 1)."""
    return BETA2 * (2.0 / (np.abs(ut) * BETA0**2 * K * np.asarray(lc) ** 2)) ** (1.0 / 3.0)
