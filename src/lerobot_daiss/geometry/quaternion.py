"""Unit quaternions, scalar-first ``(qw, qx, qy, qz)`` as MuJoCo stores them.

All functions accept a single quaternion ``(4,)`` or a stack ``(..., 4)``. SciPy's
`Rotation` is scalar-last: `to_rotation` / `from_rotation` are the one boundary to it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

Floats4 = tuple[float, float, float, float]
"""One quaternion ``(qw, qx, qy, qz)`` in plain floats (the control loop's form)."""

FLOAT64 = np.dtype(np.float64)
"""The dtype of float arrays (one object: an ``is`` test is the fast path's check)."""

MIN_NORM = 1e-9
"""A quaternion shorter than this has no reliable direction: rejected rather than normalised."""
_MIN_SQUARED = MIN_NORM * MIN_NORM


def as_unit_quaternion(q, name: str = "quaternion") -> np.ndarray:
    """``q`` as a float array of unit quaternions; raises ValueError naming a bad value.

    Non-unit quaternions are normalised (a policy's output rarely has norm exactly 1), at
    any finite magnitude: when ``q·q`` overflows (components above ~1e154, where a plain
    norm gives ``inf`` and ``q / inf`` a zero quaternion) or is below ``MIN_NORM²`` (where
    it may have underflowed), ``q`` is divided by its largest ``|component|`` before the
    norm is taken. NaN/inf entries, a length below `MIN_NORM` (zero included) and a wrong
    last dimension are errors.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"{name} must have 4 components (qw, qx, qy, qz), got shape {q.shape}")
    if q.ndim == 1:  # the control loop's case: plain floats
        return np.array(unit_quaternion_floats(q, name))
    if not np.isfinite(q).all():
        raise ValueError(f"{name} has non-finite components: {q}")
    squared = np.einsum("...i,...i->...", q, q)[..., None]
    if ((squared >= _MIN_SQUARED) & (squared < math.inf)).all():
        return q / np.sqrt(squared)
    largest = np.abs(q).max(axis=-1, keepdims=True)
    scaled = q / np.where(largest > 0.0, largest, 1.0)
    scaled_norm = np.sqrt(np.einsum("...i,...i->...", scaled, scaled))[..., None]
    # ‖q‖ = largest · scaled_norm < MIN_NORM, without overflowing (scaled_norm is 0 or ≥ 1)
    too_short = largest < MIN_NORM / np.maximum(scaled_norm, 1.0)
    if too_short.any():
        raise _too_short(name, q, float((largest * scaled_norm)[too_short].min()))
    return scaled / scaled_norm


def unit_quaternion_floats(q, name: str = "quaternion") -> Floats4:
    """One quaternion ``(4,)`` as its unit quaternion ``(qw, qx, qy, qz)`` in plain floats.

    The rules of `as_unit_quaternion`. For a float64 array (the control loop's case) no
    array or list is made: the 1 kHz command path validates with it without allocating.
    """
    if type(q) is np.ndarray and q.dtype is FLOAT64 and q.shape == (4,):
        w, x, y, z = q.item(0), q.item(1), q.item(2), q.item(3)
    else:
        array = np.asarray(q, dtype=float)
        if array.shape != (4,):
            raise ValueError(
                f"{name} must have 4 components (qw, qx, qy, qz), got shape {array.shape}"
            )
        w, x, y, z = array.tolist()
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} has non-finite components: {np.asarray(q, dtype=float)}")
    squared = w * w + x * x + y * y + z * z
    if _MIN_SQUARED <= squared < math.inf:
        norm = math.sqrt(squared)
        return w / norm, x / norm, y / norm, z / norm
    largest = max(abs(w), abs(x), abs(y), abs(z))
    if largest == 0.0:
        raise _too_short(name, np.asarray(q, dtype=float), 0.0)
    w, x, y, z = w / largest, x / largest, y / largest, z / largest
    scaled_norm = math.sqrt(w * w + x * x + y * y + z * z)  # in [1, 2]
    if largest < MIN_NORM / scaled_norm:  # ‖q‖ < MIN_NORM, without overflowing
        raise _too_short(name, np.asarray(q, dtype=float), largest * scaled_norm)
    return w / scaled_norm, x / scaled_norm, y / scaled_norm, z / scaled_norm


def _too_short(name: str, q: np.ndarray, norm: float) -> ValueError:
    if norm == 0.0:
        return ValueError(f"{name} has zero length and no orientation: {q}")
    return ValueError(
        f"{name} has length {norm:.3g}, below {MIN_NORM:g}: too short to give an orientation "
        f"(send a unit quaternion): {q}"
    )


def multiply(q1, q2) -> np.ndarray:
    """Hamilton product ``q1 ⊗ q2`` (rotation ``q2`` first, then ``q1``)."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q1, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(q2, dtype=float), -1, 0)
    return np.stack(
        (
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ),
        axis=-1,
    )


def conjugate(q) -> np.ndarray:
    """The inverse rotation of a unit quaternion."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def angle_between(q1, q2) -> np.ndarray:
    """Geodesic angle (rad, in [0, π]) between the rotations of two unit quaternions."""
    dot = np.abs(np.sum(np.asarray(q1, dtype=float) * np.asarray(q2, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def same_hemisphere(q_ref, q) -> np.ndarray:
    """``q`` or ``-q`` (the same rotation), whichever has ``q_ref · q ≥ 0``."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        return -q if float(np.asarray(q_ref) @ q) < 0.0 else q
    sign = np.where(np.sum(np.asarray(q_ref) * q, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return q * sign


def to_rotation(q) -> Rotation:
    """SciPy `Rotation` of scalar-first quaternion(s)."""
    return Rotation.from_quat(np.asarray(q, dtype=float), scalar_first=True)


def from_rotation(rotation: Rotation) -> np.ndarray:
    """Scalar-first quaternion(s) of a SciPy `Rotation`, with ``qw ≥ 0``."""
    q = rotation.as_quat(scalar_first=True, canonical=True)
    return np.asarray(q, dtype=float)


def to_matrix(q) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of unit quaternion(s) (closed form, no SciPy call)."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:  # the control loop's case: plain floats are ~10x faster than stacking
        w, x, y, z = q.tolist()
    else:
        w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    rows = (
        (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
        (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
        (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)),
    )
    if q.ndim == 1:
        return np.array(rows)
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def from_matrix(matrix) -> np.ndarray:
    """Scalar-first unit quaternion(s) of rotation matrices ``(..., 3, 3)``."""
    return from_rotation(Rotation.from_matrix(np.asarray(matrix, dtype=float)))
