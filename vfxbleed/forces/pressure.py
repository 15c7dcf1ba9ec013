"""Density summation, the Tait equation of state and the symmetric pressure force.

Density (SPH summation): rho_i = sum_j m W_ij + m W(0) + rho_boundary_i   (kg/m^3).
Tait (Becker and Teschner 2007): p = B ((rho / rho0)^gamma - 1), B = rho0 c0^2 / gamma,
clamped at p >= 0 so that free surfaces do not clump (tensile instability).
Pressure force (Monaghan 1992, symmetric, conserves momentum):
a_i = -sum_j m (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij   (m/s^2).
"""
from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel_w
from ..numba_config import pjit, prange


@pjit
def density(P, live, nbr, cnt, mass, H, kind, rho_boundary, rho, within):
    """Write rho[i] for every live i. P (n,3) m; rho_boundary (n,) kg/m^3.

    Also moves each row's neighbours closer than H to its front and writes their number
    to ``within`` (n,): the force passes then loop over those alone, without a test per
    pair (the swap is unconditional, so no pair costs a mispredicted branch either)."""
    w0 = kernel_w(0.0, H, kind)
    H2 = H * H
    for a in prange(len(live)):
        i = live[a]
        xi, yi, zi = P[i, 0], P[i, 1], P[i, 2]
        k = 0
        for e in range(cnt[i]):  # Lomuto partition: row[:k] closer than H
            j = nbr[i, e]
            dx = xi - P[j, 0]
            dy = yi - P[j, 1]
            dz = zi - P[j, 2]
            nbr[i, e] = nbr[i, k]
            nbr[i, k] = j
            k += 1 if dx * dx + dy * dy + dz * dz < H2 else 0
        within[i] = k
        s = w0
        for e in range(k):  # kernel values for those only
            j = nbr[i, e]
            dx = xi - P[j, 0]
            dy = yi - P[j, 1]
            dz = zi - P[j, 2]
            s += kernel_w(math.sqrt(dx * dx + dy * dy + dz * dz), H, kind)
        rho[i] = mass * s + rho_boundary[i]


def tait_pressure(rho: np.ndarray, rest_density: float, speed_of_sound: float,
                  gamma: float) -> np.ndarray:
    """Tait equation of state, clamped at zero (Pa). rho (n,) kg/m^3."""
    B = rest_density * speed_of_sound ** 2 / gamma
    return np.maximum(B * ((rho / rest_density) ** gamma - 1.0), 0.0)


def pressure_acceleration(P, rho, p, live, nbr, cnt, mass, H, kind, acc):
    """Add the symmetric pressure acceleration to acc (n,3) m/s^2 (computed by the fused
    kernel :func:`vfxbleed.forces.momentum.momentum` with no viscosity)."""
    from .momentum import momentum

    pr2 = np.divide(p, rho * rho, out=np.zeros(len(p)), where=rho > 0.0)  # dead slots: 0
    momentum(P, np.zeros_like(P), rho, pr2, live, nbr, cnt, mass, H, kind, 0.0, 0.0, 0.0, acc)
