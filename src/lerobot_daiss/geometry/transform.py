"""Positions, rotation matrices, poses and 4×4 rigid transforms (metres, scalar-first quaternions).

``a_T_b`` maps coordinates in frame ``b`` to frame ``a``: ``p_a = a_T_b @ [p_b, 1]``.
"""

from __future__ import annotations

import numpy as np

from lerobot_daiss.geometry import quaternion

ROTATION_ATOL = 1e-6
"""Largest accepted ``|RᵀR − I|`` entry of a rotation matrix (and deviation of a transform's
bottom row from ``[0, 0, 0, 1]``). float64 round-off passes by orders of magnitude, and so
does the matrix of a unit quaternion rounded to float32 (≤ 5e-7)."""


def as_position(p, name: str = "position") -> np.ndarray:
    """``p`` as a finite float ``(3,)`` array (m); raises ValueError naming a bad value."""
    p = np.asarray(p, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} has non-finite components: {p}")
    return p


def make_transform(rotation, translation) -> np.ndarray:
    """4×4 transform from a 3×3 rotation matrix and a translation (m)."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def pose_to_transform(position, quat) -> np.ndarray:
    """4×4 transform of a pose (position m, scalar-first unit quaternion)."""
    return make_transform(quaternion.to_matrix(quat), position)


def transform_to_pose(transform) -> tuple[np.ndarray, np.ndarray]:
    """``(position, scalar-first quaternion with qw ≥ 0)`` of a 4×4 transform."""
    transform = np.asarray(transform, dtype=float)
    return transform[:3, 3].copy(), quaternion.from_matrix(transform[:3, :3])


def invert_transform(transform) -> np.ndarray:
    """Inverse of a rigid transform, ``[Rᵀ, −Rᵀ t]``, without a general matrix inverse."""
    transform = np.asarray(transform, dtype=float)
    rot_t = transform[:3, :3].T
    return make_transform(rot_t, -rot_t @ transform[:3, 3])


def check_rotation(matrix, name: str = "rotation") -> np.ndarray:
    """``matrix`` as a float 3×3 array if it is a proper rotation (orthonormal within
    `ROTATION_ATOL`, det > 0); raises ValueError naming ``name`` and saying what is wrong."""
    rot = np.asarray(matrix, dtype=float)
    if rot.shape != (3, 3):
        raise ValueError(f"{name} must be a 3×3 rotation matrix, got shape {rot.shape}")
    if not np.all(np.isfinite(rot)):
        raise ValueError(f"{name} has non-finite entries:\n{rot}")
    orthogonality = float(np.abs(rot.T @ rot - np.eye(3)).max())
    if orthogonality > ROTATION_ATOL:
        raise ValueError(
            f"{name} is not a proper rotation matrix: not orthonormal, |RᵀR − I|max = "
            f"{orthogonality:.2e} > {ROTATION_ATOL:g}\n{rot}"
        )
    det = float(np.linalg.det(rot))
    if det < 0.0:
        raise ValueError(
            f"{name} is not a proper rotation matrix: det = {det:.6f}, a reflection\n{rot}"
        )
    return rot


def check_rigid_transform(transform, name: str = "transform") -> np.ndarray:
    """``transform`` as a float 4×4 array if it is rigid; raises ValueError saying why not."""
    transform = np.asarray(transform, dtype=float)
    if transform.shape != (4, 4):
        raise ValueError(f"{name} must be a 4×4 matrix, got shape {transform.shape}")
    if not np.all(np.isfinite(transform)):
        raise ValueError(f"{name} has non-finite entries:\n{transform}")
    if not np.allclose(transform[3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_ATOL):
        raise ValueError(f"{name} bottom row must be [0, 0, 0, 1], got {transform[3]}")
    check_rotation(transform[:3, :3], f"{name} rotation")
    return transform


def translation_error(a_T_b, a_T_c) -> float:
    """Distance (m) between the origins of two frames given in the same frame."""
    return float(np.linalg.norm(np.asarray(a_T_b)[:3, 3] - np.asarray(a_T_c)[:3, 3]))


def rotation_error(a_T_b, a_T_c) -> float:
    """Geodesic angle (rad) between the orientations of two frames."""
    rel = np.asarray(a_T_b)[:3, :3].T @ np.asarray(a_T_c)[:3, :3]
    return float(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
