"""Surface tension between fluid particles (report 4.1.3).

Registered methods (SurfaceTensionParams.method):

``none``
    no force.
``pairwise`` (report formula 3)
    a_i += alpha sum_j d_ij / |d_ij|^2, d_ij = x_j - x_i, over neighbours with |d_ij| < H;
    alpha in m^2/s^2, so each term is m/s^2. Every particle is pulled toward its
    neighbours; the pair terms are antisymmetric, so with equal masses the total
    momentum is conserved.
``akinci2013`` (Akinci, Akinci and Teschner 2013, "Versatile surface tension and
adhesion for SPH fluids", eqs. 1-3)
    normals n_i = H sum_j (m / rho_j) grad W_ij (dimensionless; they point into the
    fluid and vanish in the bulk), cohesion kernel
    C(r) = 32 / (pi H^9) * { (H - r)^3 r^3              if H/2 < r <= H
                           { 2 (H - r)^3 r^3 - H^6 / 64  if 0 < r <= H/2     (1/m^3),
    a_i += sum_j K_ij (-gamma m C(r_ij) (x_i - x_j) / r_ij - gamma (n_i - n_j)),
    K_ij = 2 rho0 / (rho_i + rho_j) (corrects the weaker pull at the free surface).
    gamma = scale * sigma / (rho0^2 r^2) (m^4 / (kg s^2)), sigma = fluid.surface_tension
    (N/m), r = particle radius: the SI dimensional analysis of the cohesion term
    (gamma m C is then m/s^2). ``scale`` is an artistic control, not physics. The
    paper uses the same gamma for the curvature term, whose units therefore do not
    work out (m^4 / (kg s^2) times a dimensionless normal); we follow the paper.

Both kernels are parallel over particles and deterministic: each particle sums its own
neighbours in list order and writes only its own row.
"""
from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel_dw
from ..numba_config import jit, pjit, prange
from ..params import FluidParams, SurfaceTensionParams


def surface_tension_acceleration(params: SurfaceTensionParams, fluid: FluidParams, P: np.ndarray,
                                 rho: np.ndarray, live: np.ndarray, nbr: np.ndarray,
                                 cnt: np.ndarray, mass: float, H: float, kind: int,
                                 radius: float, acc: np.ndarray) -> None:
    """Add the surface tension acceleration (m/s^2) of live particles to acc (n, 3).

    P (n,3) m; rho (n,) kg/m^3; live, nbr, cnt: the neighbour rows
    (:class:`vfxbleed.neighbours.NeighbourList`); mass kg per particle; H support radius
    m; kind kernel id; radius particle radius m.
    """
    method = params.method
    if method == "none":
        return
    if len(live) == 0:
        return
    if method == "pairwise":
        pairwise_acceleration(P, live, nbr, cnt, H, float(params.alpha), acc)
    elif method == "akinci2013":
        gamma = akinci_gamma(params, fluid, radius)
        normals = np.zeros((len(P), 3))
        akinci_normals(P, rho, live, nbr, cnt, mass, H, kind, normals)
        akinci_acceleration(P, rho, normals, live, nbr, cnt, mass, H,
                            float(fluid.rest_density), gamma, acc)
    else:
        raise ValueError(f"surface_tension.method: unknown method {method!r}")


def akinci_gamma(params: SurfaceTensionParams, fluid: FluidParams, radius: float) -> float:
    """Akinci 2013 gamma (m^4 / (kg s^2)) = scale sigma / (rho0^2 r^2); radius r in m."""
    return float(params.scale * fluid.surface_tension / (fluid.rest_density ** 2 * radius ** 2))


@pjit
def pairwise_acceleration(P, live, nbr, cnt, H, alpha, acc):
    """Report formula 3: acc[i] += alpha sum_j d_ij / |d_ij|^2 (m/s^2), alpha m^2/s^2."""
    for a in prange(len(live)):
        i = live[a]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for e in range(cnt[i]):
            j = nbr[i, e]
            dx = P[j, 0] - P[i, 0]
            dy = P[j, 1] - P[i, 1]
            dz = P[j, 2] - P[i, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if r2 > 0.0 and r2 < H * H:
                f = alpha / r2
                ax += f * dx
                ay += f * dy
                az += f * dz
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az


@jit
def cohesion_kernel(r: float, H: float) -> float:
    """Akinci 2013 eq. 2 cohesion spline C(r) (1/m^3); zero at r = 0 and r >= H."""
    if r <= 0.0 or r > H:
        return 0.0
    k = 32.0 / (math.pi * H ** 9)
    u = H - r
    s = u * u * u * r * r * r
    if 2.0 * r > H:
        return k * s
    return k * (2.0 * s - H ** 6 / 64.0)


@pjit
def akinci_normals(P, rho, live, nbr, cnt, mass, H, kind, normals):
    """Akinci 2013 eq. 3: normals[i] = H sum_j (m / rho_j) grad W_ij (dimensionless)."""
    for a in prange(len(live)):
        i = live[a]
        nx = 0.0
        ny = 0.0
        nz = 0.0
        for e in range(cnt[i]):
            j = nbr[i, e]
            dx = P[i, 0] - P[j, 0]
            dy = P[i, 1] - P[j, 1]
            dz = P[i, 2] - P[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if r2 < H * H and r2 > 0.0:
                r = math.sqrt(r2)
                f = mass / rho[j] * kernel_dw(r, H, kind) / r  # grad W_ij = f * x_ij
                nx += f * dx
                ny += f * dy
                nz += f * dz
        normals[i, 0] = H * nx
        normals[i, 1] = H * ny
        normals[i, 2] = H * nz


@pjit
def akinci_acceleration(P, rho, normals, live, nbr, cnt, mass, H, rho0, gamma, acc):
    """Akinci 2013 eq. 1 (cohesion + curvature, each pair scaled by K_ij), m/s^2."""
    for a in prange(len(live)):
        i = live[a]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for e in range(cnt[i]):
            j = nbr[i, e]
            dx = P[i, 0] - P[j, 0]
            dy = P[i, 1] - P[j, 1]
            dz = P[i, 2] - P[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if r2 < H * H:
                r = math.sqrt(r2)
                K = 2.0 * rho0 / (rho[i] + rho[j])
                c = 0.0
                if r > 0.0:
                    c = -gamma * mass * cohesion_kernel(r, H) / r  # times x_ij
                ax += K * (c * dx - gamma * (normals[i, 0] - normals[j, 0]))
                ay += K * (c * dy - gamma * (normals[i, 1] - normals[j, 1]))
                az += K * (c * dz - gamma * (normals[i, 2] - normals[j, 2]))
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az
