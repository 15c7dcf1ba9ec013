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
from ..numba_config import jit, pjit, prange


# Pair sums go into this many partial sums, one per contiguous chunk of the particles, added
# in a fixed order at the end: each pair is computed once and scattered to both particles
# without two threads ever writing the same number, and the result does not depend on how
# many threads ran the chunks.
CHUNKS = 4


@jit
def split_row(P, i, nbr, n, H2):
    """Order row i's first ``n`` entries: neighbours closer than sqrt(H2) first and, among
    those, the ones with a larger slot than i first. Returns (closer, larger): a pair
    is then summed once, from its smaller slot's row. Both partitions are Lomuto swaps
    done unconditionally (whether a candidate is inside H is random in splashing fluid,
    and a mispredicted branch per pair doubled the pass)."""
    xi, yi, zi = P[i, 0], P[i, 1], P[i, 2]
    k = 0
    for e in range(n):
        j = nbr[i, e]
        dx = xi - P[j, 0]
        dy = yi - P[j, 1]
        dz = zi - P[j, 2]
        nbr[i, e] = nbr[i, k]
        nbr[i, k] = j
        k += 1 if dx * dx + dy * dy + dz * dz < H2 else 0
    h = 0
    for e in range(k):
        j = nbr[i, e]
        nbr[i, e] = nbr[i, h]
        nbr[i, h] = j
        h += 1 if j > i else 0
    return k, h


@pjit
def density_pass(P, live, nbr, cnt, mass, H, kind, rho_boundary, rho, within, half, part,
                 halves):
    """Write rho[i] for every live i. P (n,3) m; rho_boundary (n,) kg/m^3.

    Also orders each row (:func:`split_row`) and writes within[i] (neighbours closer
    than H, at the row's front: the force passes loop over those alone) and half[i]
    (of those, the ones with a larger slot, first). part (CHUNKS, n): scratch for the
    chunks' partial sums. ``halves``: the rows already hold each pair once, all closer
    than H (:class:`vfxbleed.neighbours.NeighbourList` exact rows without ``full``),
    and are summed as they are."""
    w0 = kernel_w(0.0, H, kind)
    H2 = H * H
    k = len(live)
    K = part.shape[0]
    for c in prange(K):  # one parallel region: each chunk clears its own sums first
        for a in range(k):
            part[c, live[a]] = 0.0
        for a in range(c * k // K, (c + 1) * k // K):
            i = live[a]
            if halves:
                n_in, n_up = cnt[i], cnt[i]
            else:
                n_in, n_up = split_row(P, i, nbr, cnt[i], H2)
            within[i] = n_in
            half[i] = n_up
            xi, yi, zi = P[i, 0], P[i, 1], P[i, 2]
            s = 0.0
            for e in range(n_up):
                j = nbr[i, e]
                dx = xi - P[j, 0]
                dy = yi - P[j, 1]
                dz = zi - P[j, 2]
                w = kernel_w(math.sqrt(dx * dx + dy * dy + dz * dz), H, kind)
                s += w
                part[c, j] += w
            part[c, i] += s
    for a in range(k):  # serial: cheaper than waking the pool a second time
        i = live[a]
        s = w0
        for c in range(K):
            s += part[c, i]
        rho[i] = mass * s + rho_boundary[i]


def density(P, live, nbr, cnt, mass, H, kind, rho_boundary, rho, within):
    """:func:`density_pass` with its scratch allocated here (for callers outside the
    solver's loop); returns half (n,), the rows' forward counts."""
    half = np.zeros(len(P), dtype=np.int32)
    density_pass(P, live, nbr, cnt, mass, H, kind, rho_boundary, rho, within, half,
                 np.zeros((CHUNKS, len(P))), False)
    return half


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


@jit
def _order_rows(P, live, nbr, cnt, H2, half):
    for a in range(len(live)):
        i = live[a]
        half[i] = split_row(P, i, nbr, cnt[i], H2)[1]


def order_rows(P, live, nbr, cnt, H):
    """:func:`split_row` for every live row; returns half (n,) int32, the forward counts."""
    half = np.zeros(len(P), dtype=np.int32)
    _order_rows(P, live, nbr, cnt, H * H, half)
    return half
