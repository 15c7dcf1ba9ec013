"""Viscosity: a physical laminar term plus Monaghan's artificial viscosity.

Laminar (Monaghan 2005, as SPlisHSPlasH's "standard" viscosity), kinematic viscosity nu:
a_i += 2 (d + 2) nu sum_j (m / rho_ij) (v_ij . x_ij) / (|x_ij|^2 + 0.01 h^2) grad W_ij,
with d = 3 and rho_ij = (rho_i + rho_j) / 2 so the pair force is antisymmetric.
Artificial (Monaghan 1992), for stability only: where v_ij . x_ij < 0,
Pi_ij = -alpha c0 h mu_ij / rho_ij, mu_ij = h (v_ij . x_ij) / (|x_ij|^2 + 0.01 h^2),
a_i -= sum_j m Pi_ij grad W_ij. Here h = H / 2 is the smoothing length.
"""
from __future__ import annotations

import numpy as np


def viscosity_acceleration(P, v, rho, live, nbr, cnt, mass, H, kind, nu, alpha, c0, acc):
    """Add laminar + artificial viscous acceleration to acc (n,3) m/s^2 (computed by the
    fused kernel :func:`vfxbleed.forces.momentum.momentum` with no pressure). Returns
    the largest approach speed (m/s) of a pair closer than H.

    nu : kinematic viscosity (m^2/s); alpha : artificial viscosity (-); c0 : speed of sound (m/s).
    """
    from .momentum import momentum

    return momentum(P, v, rho, np.zeros(len(P)), live, nbr, cnt, mass, H, kind, nu, alpha, c0,
                    acc)
