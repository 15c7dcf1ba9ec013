"""Pressure and viscosity in one pass over the neighbour rows.

Both forces need the same pair quantities (x_ij, r, grad W_ij); computing them once per
pair instead of once per force saved 30 % of the step at 10k particles. The physics is
documented where it is defined: :mod:`vfxbleed.forces.pressure` (symmetric pressure
force) and :mod:`vfxbleed.forces.viscosity` (laminar + artificial viscosity).
"""
from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel_dw
from ..numba_config import pjit, prange


@pjit
def momentum(P, v, rho, pr2, live, nbr, cnt, mass, H, kind, nu, alpha, c0, acc):
    """Add pressure and viscous accelerations to acc (n, 3) m/s^2 for live slots.

    pr2 : (n,) p / rho^2 (Pa m^6 / kg^2); nu kinematic viscosity m^2/s; alpha artificial
    viscosity; c0 speed of sound m/s. Returns the largest approach speed
    -v_ij . x_ij / |x_ij| (m/s) over pairs closer than H, for the CFL limit (Monaghan
    1992's signal velocity: pairs moving apart do not limit the step).
    """
    h = 0.5 * H
    eta2 = 0.01 * h * h
    laminar = 10.0 * nu * mass
    artificial = mass * alpha * c0 * h
    vrel = np.zeros(len(live))
    for a in prange(len(live)):
        i = live[a]
        pi = pr2[i]
        xi, yi, zi = P[i, 0], P[i, 1], P[i, 2]
        ui, vi, wi = v[i, 0], v[i, 1], v[i, 2]
        rhoi = rho[i]
        vmax = 0.0
        ax = 0.0
        ay = 0.0
        az = 0.0
        for e in range(cnt[i]):  # branch-free: terms vanish beyond H (see kernels.py)
            j = nbr[i, e]
            dx = xi - P[j, 0]
            dy = yi - P[j, 1]
            dz = zi - P[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            inv_r = 1.0 / max(r, 1e-300)
            gw = kernel_dw(r, H, kind) * inv_r  # grad W_ij = gw x_ij; 0 at r = 0, r >= H
            vx = ui - v[j, 0]
            vy = vi - v[j, 1]
            vz = wi - v[j, 2]
            vdotx = vx * dx + vy * dy + vz * dz
            approach = -vdotx * inv_r if r < H else 0.0
            vmax = max(vmax, approach)
            mu_rho = vdotx / ((r2 + eta2) * 0.5 * (rhoi + rho[j]))  # mu_ij / rho_ij
            coef = laminar * mu_rho - mass * (pi + pr2[j])
            coef += artificial * mu_rho if vdotx < 0.0 else 0.0
            f = coef * gw
            ax += f * dx
            ay += f * dy
            az += f * dz
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az
        vrel[a] = vmax
    return vrel.max() if len(live) else 0.0
