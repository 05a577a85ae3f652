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

    # The edges λ1 = 0, λ1 = 1, λ2 = 0, λ2 = 1: each end point against the other segment,
    # the first smallest kept (unrolled: a loop over them would allocate its iterator).
    t = _clamp01(e / c) if c > 0.0 else 0.0
    best, best_s, best_t = _squared(wx, wy, wz, ux, uy, uz, vx, vy, vz, 0.0, t), 0.0, t
    t = _clamp01((e + b) / c) if c > 0.0 else 0.0
    squared = _squared(wx, wy, wz, ux, uy, uz, vx, vy, vz, 1.0, t)
    if squared < best:
        best, best_s, best_t = squared, 1.0, t
    s = _clamp01(-d / a) if a > 0.0 else 0.0
    squared = _squared(wx, wy, wz, ux, uy, uz, vx, vy, vz, s, 0.0)
    if squared < best:
        best, best_s, best_t = squared, s, 0.0
    s = _clamp01((b - d) / a) if a > 0.0 else 0.0
    squared = _squared(wx, wy, wz, ux, uy, uz, vx, vy, vz, s, 1.0)
    if squared < best:
        best, best_s, best_t = squared, s, 1.0
    return math.sqrt(best), best_s, best_t


def _squared(wx, wy, wz, ux, uy, uz, vx, vy, vz, s: float, t: float) -> float:
    """``‖w + s u − t v‖²`` in plain floats."""
    gx, gy, gz = wx + s * ux - t * vx, wy + s * uy - t * vy, wz + s * uz - t * vz
    return gx * gx + gy * gy + gz * gz


def _clamp01(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else x


_ZERO, _ONE, _INF = np.array(0.0), np.array(1.0), np.array(math.inf)
"""0-d operands (never written; not flagged read-only, which would make `np.putmask` copy
them): numpy runs a ufunc on contiguous arrays of one shape, or with a 0-d operand, without
an iterator of its own; a Python float operand would be made an array, and a broadcast or
strided one would need the iterator (both allocate)."""


class ComponentDot:
    """``x · y`` of arrays ``(3, *shape)`` (the three components first) into a ``shape``
    array, ``(x₀ y₀ + x₁ y₁) + x₂ y₂``, with a scratch array of its own: allocates nothing
    (contiguous arrays of one shape)."""

    def __init__(self, shape: tuple[int, ...]):
        self._product = np.empty((3, *shape))
        self._x, self._y, self._z = self._product

    def __call__(self, x: np.ndarray, y: np.ndarray, out: np.ndarray) -> np.ndarray:
        np.multiply(x, y, out=self._product)
        np.add(self._x, self._y, out=out)
        return np.add(out, self._z, out=out)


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

    A call allocates nothing (end points given as float arrays): the end points are copied
    into this object's arrays, components first (``(3, *shape)``), so that every numpy call
    is on contiguous arrays of one shape or a 0-d operand, and masked steps use
    `np.putmask` (a ufunc's ``where=`` buffers its operands).
    """

    def __init__(self, shape: tuple[int, ...]):
        self.shape = tuple(int(n) for n in shape)
        if not self.shape:
            raise ValueError("SegmentDistances needs a batch shape of at least one axis")
        vec = (3, *self.shape)
        self._p0, self._p1, self._q0, self._q1 = (np.empty(vec) for _ in range(4))
        self._inputs = [np.moveaxis(x, 0, -1) for x in (self._p0, self._p1, self._q0, self._q1)]
        """Views ``shape + (3,)`` of the end points, to copy a call's into."""
        self._u, self._v, self._w = np.empty(vec), np.empty(vec), np.empty(vec)
        self._x, self._y, self._z = np.empty(vec), np.empty(vec), np.empty(vec)
        self._dot = ComponentDot(self.shape)
        scalars = [np.empty(self.shape) for _ in range(11)]
        self._a, self._b, self._c, self._d, self._e = scalars[:5]
        self._k, self._m, self._nn, self._t, self._s = scalars[5:10]
        self._denominator = scalars[10]
        self._flat_a = np.empty(self.shape, dtype=bool)
        """Not ``a > 0`` (a zero-length first segment, or NaN); ``_flat_c`` likewise."""
        self._flat_c = np.empty(self.shape, dtype=bool)
        self._valid = np.empty(self.shape, dtype=bool)
        self._mask = np.empty(self.shape, dtype=bool)
        # The five candidate (λ1, λ2): stationary point, λ1 = 0, λ1 = 1, λ2 = 0, λ2 = 1.
        self._cs, self._ct = np.empty((5, *self.shape)), np.empty((5, *self.shape))
        self._cs[1], self._cs[2], self._ct[3], self._ct[4] = 0.0, 1.0, 0.0, 1.0
        self._cs0, self._ct0, self._ct1, self._ct2 = (
            self._cs[0],
            self._ct[0],
            self._ct[1],
            self._ct[2],
        )
        self._cs3, self._cs4 = self._cs[3], self._cs[4]
        self._ct12, self._cs34 = self._ct[1:3], self._cs[3:5]
        # ‖w + λ1 u − λ2 v‖² of each candidate, components first: (3, 5, *shape).
        self._g, self._h, self._spread = (np.empty((3, 5, *self.shape)) for _ in range(3))
        self._u5, self._v5, self._w5 = self._u[:, None], self._v[:, None], self._w[:, None]
        self._dot5 = ComponentDot((5, *self.shape))
        self._squared = np.empty((5, *self.shape))
        self._squared_rows = list(self._squared)
        self._out = np.empty(self.shape)

    def __call__(self, p0, p1, q0, q1) -> np.ndarray:
        p0_in, p1_in, q0_in, q1_in = self._inputs
        np.copyto(p0_in, p0)
        np.copyto(p1_in, p1)
        np.copyto(q0_in, q0)
        np.copyto(q1_in, q1)
        u, v, w, x, y, z = self._u, self._v, self._w, self._x, self._y, self._z
        a, b, c, d, e = self._a, self._b, self._c, self._d, self._e
        k, m, nn, t, s = self._k, self._m, self._nn, self._t, self._s
        flat_a, flat_c, valid, mask = self._flat_a, self._flat_c, self._valid, self._mask
        dot = self._dot
        np.subtract(self._p1, self._p0, out=u)
        np.subtract(self._q1, self._q0, out=v)
        np.subtract(self._p0, self._q0, out=w)
        dot(u, u, a)
        dot(u, v, b)
        dot(v, v, c)
        dot(u, w, d)
        dot(v, w, e)
        np.greater(a, _ZERO, out=flat_a)
        np.logical_not(flat_a, out=flat_a)
        np.greater(c, _ZERO, out=flat_c)
        np.logical_not(flat_c, out=flat_c)

        # The stationary point (see `segment_distance`): k = d/a, m = b/a, v⊥ = v − m u,
        # λ2 = (w − k u)·v⊥ / ‖v⊥‖², λ1 = λ2 m − k; used only where a > 0, ‖v⊥‖ > 0 and both
        # lie in [0, 1].
        self._divide(d, a, flat_a, k)
        self._divide(b, a, flat_a, m)
        np.copyto(z, m)
        np.multiply(u, z, out=x)
        np.subtract(v, x, out=x)  # v⊥
        dot(x, x, nn)
        np.copyto(z, k)
        np.multiply(u, z, out=y)
        np.subtract(w, y, out=y)  # w⊥
        dot(y, x, s)  # (numerator of λ2, kept in s for now)
        np.greater(nn, _ZERO, out=valid)
        np.logical_and(valid, np.logical_not(flat_a, out=mask), out=valid)
        self._divide(s, nn, np.logical_not(valid, out=mask), t)
        np.multiply(t, m, out=s)
        np.subtract(s, k, out=s)
        self._keep_within_unit_interval(t)
        self._keep_within_unit_interval(s)
        np.copyto(self._cs0, s)
        np.copyto(self._ct0, t)

        # The four edges: each end point against the other segment, λ clamped to [0, 1]
        # (0 for a zero-length segment).
        self._divide(e, c, flat_c, self._ct1)
        np.add(e, b, out=s)
        self._divide(s, c, flat_c, self._ct2)
        np.negative(d, out=s)
        self._divide(s, a, flat_a, self._cs3)
        np.subtract(b, d, out=s)
        self._divide(s, a, flat_a, self._cs4)
        ct12, cs34 = self._ct12, self._cs34
        np.minimum(np.maximum(ct12, _ZERO, out=ct12), _ONE, out=ct12)
        np.minimum(np.maximum(cs34, _ZERO, out=cs34), _ONE, out=cs34)

        # ‖w + λ1 u − λ2 v‖² of each candidate; the smallest valid one.
        g, h, spread, squared, out = self._g, self._h, self._spread, self._squared, self._out
        np.copyto(spread, self._cs)
        np.copyto(g, self._u5)
        g *= spread
        np.copyto(spread, self._w5)
        g += spread
        np.copyto(spread, self._ct)
        np.copyto(h, self._v5)
        h *= spread
        g -= h
        self._dot5(g, g, squared)
        s0, s1, s2, s3, s4 = self._squared_rows
        np.putmask(s0, np.logical_not(valid, out=mask), _INF)
        np.minimum(s0, s1, out=out)
        np.minimum(out, s2, out=out)
        np.minimum(out, s3, out=out)
        np.minimum(out, s4, out=out)
        return np.sqrt(out, out=out)

    def _divide(self, numerator, denominator, zero, out) -> None:
        """``out = numerator / denominator``, and 0 where ``zero`` (there the denominator is
        not positive): as ``np.divide(..., where=~zero)`` into zeros, without its buffers."""
        safe = self._denominator
        np.copyto(safe, denominator)
        np.putmask(safe, zero, _ONE)
        np.divide(numerator, safe, out=out)
        np.putmask(out, zero, _ZERO)

    def _keep_within_unit_interval(self, value) -> None:
        """``valid`` only where ``value`` lies in [0, 1]."""
        valid, mask = self._valid, self._mask
        np.greater_equal(value, _ZERO, out=mask)
        np.logical_and(valid, mask, out=valid)
        np.less_equal(value, _ONE, out=mask)
        np.logical_and(valid, mask, out=valid)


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
