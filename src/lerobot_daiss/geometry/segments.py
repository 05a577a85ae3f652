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
    return segment_distance_floats(
        np.asarray(p0, dtype=float).tolist(),
        np.asarray(p1, dtype=float).tolist(),
        np.asarray(q0, dtype=float).tolist(),
        np.asarray(q1, dtype=float).tolist(),
    )


def segment_distance_floats(p0, p1, q0, q1) -> tuple[float, float, float]:
    """`segment_distance` of end points given as three plain floats each (no numpy: the
    control tick's form)."""
    p0x, p0y, p0z = p0
    p1x, p1y, p1z = p1
    q0x, q0y, q0z = q0
    q1x, q1y, q1z = q1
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


class SegmentDistances:
    """`segment_distance`'s ``d_min`` for a fixed batch of segment pairs, vectorised, in
    arrays allocated once (the collision gate calls it every control tick).

    ``shape``: the batch's shape (at least 1-D), e.g. ``(m, n)`` for every pair of m and n
    segments. A call
    takes the end points ``p0, p1`` (first segments) and ``q0, q1`` (second segments), each
    broadcastable to ``shape + (3,)``, and returns the ``shape`` array of distances: this
    object's own buffer, overwritten by the next call (copy what you keep).

    Same algorithm as `segment_distance`, and the same guarantee: each distance is that of a
    real pair of points of the two segments and within rounding of the true minimum. The one
    difference: the stationary point (where it lies inside the square) and the four edge
    minima are all computed, and the smallest taken; `segment_distance` returns the
    stationary point without comparing. Both are within rounding of each other.
    """

    def __init__(self, shape: tuple[int, ...]):
        self.shape = tuple(int(n) for n in shape)
        if not self.shape:
            raise ValueError("SegmentDistances needs a batch shape of at least one axis")
        vec = (*self.shape, 3)
        self._u, self._v, self._w = np.empty(vec), np.empty(vec), np.empty(vec)
        self._x, self._y, self._z = np.empty(vec), np.empty(vec), np.empty(vec)
        scalars = [np.empty(self.shape) for _ in range(10)]
        self._a, self._b, self._c, self._d, self._e = scalars[:5]
        self._k, self._m, self._nn, self._t, self._s = scalars[5:]
        self._pos_a = np.empty(self.shape, dtype=bool)
        self._pos_c = np.empty(self.shape, dtype=bool)
        self._valid = np.empty(self.shape, dtype=bool)
        self._mask = np.empty(self.shape, dtype=bool)
        # The five candidate (λ1, λ2): stationary point, λ1 = 0, λ1 = 1, λ2 = 0, λ2 = 1.
        self._cs, self._ct = np.empty((5, *self.shape)), np.empty((5, *self.shape))
        self._cs[1], self._cs[2], self._ct[3], self._ct[4] = 0.0, 1.0, 0.0, 1.0
        self._g, self._h = np.empty((5, *vec)), np.empty((5, *vec))
        self._spread = np.empty((5, *vec))
        # (Broadcasting operands are first copied into full-size arrays: numpy buffers a
        # broadcasting ufunc's operands, which would allocate on every call.)
        self._squared = np.empty((5, *self.shape))
        self._out = np.empty(self.shape)

    def __call__(self, p0, p1, q0, q1) -> np.ndarray:
        u, v, w, x, y = self._u, self._v, self._w, self._x, self._y
        a, b, c, d, e = self._a, self._b, self._c, self._d, self._e
        k, m, nn, t, s = self._k, self._m, self._nn, self._t, self._s
        pos_a, pos_c, valid, mask = self._pos_a, self._pos_c, self._valid, self._mask
        cs, ct = self._cs, self._ct
        np.subtract(p1, p0, out=u)
        np.subtract(q1, q0, out=v)
        np.subtract(p0, q0, out=w)
        _dot(u, u, a)
        _dot(u, v, b)
        _dot(v, v, c)
        _dot(u, w, d)
        _dot(v, w, e)
        np.greater(a, 0.0, out=pos_a)
        np.greater(c, 0.0, out=pos_c)

        # The stationary point (see `segment_distance`): k = d/a, m = b/a, v⊥ = v − m u,
        # λ2 = (w − k u)·v⊥ / ‖v⊥‖², λ1 = λ2 m − k; used only where a > 0, ‖v⊥‖ > 0 and both
        # lie in [0, 1].
        k.fill(0.0)
        m.fill(0.0)
        np.divide(d, a, out=k, where=pos_a)
        np.divide(b, a, out=m, where=pos_a)
        z = self._z
        np.copyto(z, m[..., None])
        np.multiply(u, z, out=x)
        np.subtract(v, x, out=x)  # v⊥
        _dot(x, x, nn)
        np.copyto(z, k[..., None])
        np.multiply(u, z, out=y)
        np.subtract(w, y, out=y)  # w⊥
        _dot(y, x, s)  # (numerator of λ2, kept in s for now)
        np.greater(nn, 0.0, out=mask)
        np.logical_and(pos_a, mask, out=valid)
        t.fill(0.0)
        np.divide(s, nn, out=t, where=valid)
        np.multiply(t, m, out=s)
        np.subtract(s, k, out=s)
        for value in (t, s):
            np.greater_equal(value, 0.0, out=mask)
            np.logical_and(valid, mask, out=valid)
            np.less_equal(value, 1.0, out=mask)
            np.logical_and(valid, mask, out=valid)
        cs[0], ct[0] = s, t

        # The four edges: each end point against the other segment, λ clamped to [0, 1]
        # (0 for a zero-length segment).
        ct[1].fill(0.0)
        np.divide(e, c, out=ct[1], where=pos_c)
        np.add(e, b, out=s)
        ct[2].fill(0.0)
        np.divide(s, c, out=ct[2], where=pos_c)
        np.negative(d, out=s)
        cs[3].fill(0.0)
        np.divide(s, a, out=cs[3], where=pos_a)
        np.subtract(b, d, out=s)
        cs[4].fill(0.0)
        np.divide(s, a, out=cs[4], where=pos_a)
        np.clip(ct[1:3], 0.0, 1.0, out=ct[1:3])
        np.clip(cs[3:5], 0.0, 1.0, out=cs[3:5])

        # ‖w + λ1 u − λ2 v‖² of each candidate; the smallest valid one.
        g, h, spread, squared, out = self._g, self._h, self._spread, self._squared, self._out
        np.copyto(spread, cs[..., None])
        np.copyto(g, u)
        g *= spread
        np.copyto(spread, w)
        g += spread
        np.copyto(spread, ct[..., None])
        np.copyto(h, v)
        h *= spread
        g -= h
        _dot(g, g, squared)
        np.logical_not(valid, out=mask)
        np.copyto(squared[0], math.inf, where=mask)
        np.minimum(squared[0], squared[1], out=out)
        for row in squared[2:]:
            np.minimum(out, row, out=out)
        return np.sqrt(out, out=out)


def segment_distances(p0, p1, q0, q1) -> np.ndarray:
    """`segment_distance`'s ``d_min`` for many segment pairs (end points broadcastable to a
    common ``shape + (3,)``); a new ``shape`` array. For repeated calls of one shape,
    `SegmentDistances` allocates its arrays once."""
    arrays = [np.asarray(x, dtype=float) for x in (p0, p1, q0, q1)]
    shape = np.broadcast_shapes(*(x.shape for x in arrays))
    if shape[-1:] != (3,):
        raise ValueError(f"segment end points must be 3-D (shape (..., 3)), got {shape}")
    batch = shape[:-1]
    return SegmentDistances(batch or (1,))(*arrays).reshape(batch).copy()


def _dot(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    np.vecdot(x, y, out=out)
