"""Disk offset (report formula 4): spawn points spread in the tangent plane.

V_offset = (r sin(theta) cos(phi), 0, r sin(theta) sin(phi)) in the emitter's frame
(Y = surface normal) with theta = 90 degrees: phi uniform in [0, 2 pi), r uniform in
[disk_min, disk_max] particle radii.
"""
from __future__ import annotations

import math

import numpy as np

from ..numba_config import jit


def tangent_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (n, 3) each, orthogonal to the unit normals (n, 3) and each other:
    t1 = n x a / |n x a| with a the X axis (the Y axis where n is close to X), t2 = n x t1.
    (Compiled: a few births per substep made numpy's per-call overhead the cost.)"""
    return _tangent_frame(np.ascontiguousarray(normal, dtype=np.float64))


@jit
def _tangent_frame(normal):
    n = len(normal)
    t1 = np.empty((n, 3))
    t2 = np.empty((n, 3))
    for i in range(n):
        x, y, z = normal[i, 0], normal[i, 1], normal[i, 2]
        if abs(x) < 0.9:  # n x (1, 0, 0)
            a, b, c = 0.0, z, -y
        else:  # n x (0, 1, 0)
            a, b, c = -z, 0.0, x
        s = 1.0 / math.sqrt(a * a + b * b + c * c)
        a, b, c = a * s, b * s, c * s
        t1[i, 0], t1[i, 1], t1[i, 2] = a, b, c
        t2[i, 0] = y * c - z * b
        t2[i, 1] = z * a - x * c
        t2[i, 2] = x * b - y * a
    return t1, t2


def disk_offsets(normal: np.ndarray, r_min: float, r_max: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Offsets (n, 3) m in the tangent planes of ``normal`` (n, 3); radii in metres."""
    n = len(normal)
    if n == 0 or r_max <= 0.0:
        return np.zeros((n, 3))
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    r = rng.uniform(r_min, r_max, n)
    t1, t2 = tangent_frame(normal)
    return r[:, None] * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
