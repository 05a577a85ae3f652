"""Minimum distance between two 3-D line segments (paper eq. 4)."""

from __future__ import annotations

import math

import numpy as np


def segment_distance(p0, p1, q0, q1) -> tuple[float, float, float]:
    """``d_min = min ‖S1(λ1) − S2(λ2)‖`` for ``S1 = p0 + λ1 (p1 − p0)``, ``S2`` likewise.

    Returns ``(d_min, λ1, λ2)`` with λ in [0, 1]: a minimising pair (for parallel
    overlapping segments one of many), and ``d_min`` is the distance of that pair.

    Algorithm. ``f(λ1, λ2) = ‖w + λ1 u − λ2 v‖²`` (``u = p1 − p0``, ``v = q1 − q0``,
    ``w = p0 − q0``) is convex, so its minimum over [0, 1]² is its stationary point if that
    lies inside the square, otherwise the smallest of the four edge minima, which are the
    four end-point-to-segment distances. The stationary point is found without the
    cancelling ``u·u v·v − (u·v)²`` of the textbook formula: with ``x⊥`` the part of ``x``
    normal to ``u``, λ2 minimises ``‖w⊥ − λ2 v⊥‖`` (``v⊥`` computed as a vector), then λ1 is
    the projection of ``S2(λ2)`` on P's line. There is no parallel threshold: exactly
    parallel segments (``v⊥ = 0``) and zero-length ones go to the edges, near-parallel
    ones are solved like any other.

    Guarantee (safe for the collision gate): exact to rounding, in both directions.
    ``d_min`` is the length of a real pair of points of the two segments, so it is never
    below the true minimum by more than the rounding of one distance. Nor is it above it
    by more than rounding: near parallel, λ2 is ill-determined (an error of up to
    ≈ 1e-16 · (‖w‖ + ‖v‖) / ‖v⊥‖), but the distance changes by only ``‖v⊥‖`` per unit of
    λ2 along the valley of the minimum, so it stays within ≈ 1e-16 · (‖w‖ + ‖u‖ + ‖v‖).
    tests/geometry/test_segments.py checks both directions to 1e-14 of the coordinates'
    magnitude against dense sampling, for near-parallel (down to 1e-16 rad), crossing,
    offset, long/short and random segments.
    """
    # Plain floats: for single 3-vectors this is several times faster than numpy scalars.
    p0x, p0y, p0z = np.asarray(p0, dtype=float).tolist()
    p1x, p1y, p1z = np.asarray(p1, dtype=float).tolist()
    q0x, q0y, q0z = np.asarray(q0, dtype=float).tolist()
    q1x, q1y, q1z = np.asarray(q1, dtype=float).tolist()
    ux, uy, uz = p1x - p0x, p1y - p0y, p1z - p0z
    vx, vy, vz = q1x - q0x, q1y - q0y, q1z - q0z
    wx, wy, wz = p0x - q0x, p0y - q0y, p0z - q0z
    a = ux * ux + uy * uy + uz * uz
    b = ux * vx + uy * vy + uz * vz
    c = vx * vx + vy * vy + vz * vz
    d = ux * wx + uy * wy + uz * wz
    e = vx * wx + vy * wy + vz * wz

    if a > 0.0:  # the stationary point, if it lies inside the square
        k, m = d / a, b / a
        nx, ny, nz = vx - m * ux, vy - m * uy, vz - m * uz  # v⊥
        nn = nx * nx + ny * ny + nz * nz
        if nn > 0.0:
            t = ((wx - k * ux) * nx + (wy - k * uy) * ny + (wz - k * uz) * nz) / nn
            s = t * m - k
            if 0.0 <= t <= 1.0 and 0.0 <= s <= 1.0:
                gx, gy, gz = wx + s * ux - t * vx, wy + s * uy - t * vy, wz + s * uz - t * vz
                return math.sqrt(gx * gx + gy * gy + gz * gz), s, t

    # The edges λ1 = 0, λ1 = 1, λ2 = 0, λ2 = 1: each end point against the other segment.
    best = math.inf
    for s, t in (
        (0.0, _clamp01(e / c) if c > 0.0 else 0.0),
        (1.0, _clamp01((e + b) / c) if c > 0.0 else 0.0),
        (_clamp01(-d / a) if a > 0.0 else 0.0, 0.0),
        (_clamp01((b - d) / a) if a > 0.0 else 0.0, 1.0),
    ):
        gx, gy, gz = wx + s * ux - t * vx, wy + s * uy - t * vy, wz + s * uz - t * vz
        squared = gx * gx + gy * gy + gz * gz
        if squared < best:
            best, best_s, best_t = squared, s, t
    return math.sqrt(best), best_s, best_t


def _clamp01(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
