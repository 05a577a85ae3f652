"""Rotation and rigid-transform validation: one check, one tolerance, for every caller."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.control import ReferenceMapping
from lerobot_daiss.geometry import check_rigid_transform, check_rotation, make_transform, quaternion
from lerobot_daiss.geometry.transform import ROTATION_ATOL
from lerobot_daiss.perception import check_probe_pose


def skewed(error: float) -> np.ndarray:
    """A rotation whose |RᵀR − I|max is ``error`` (its first column stretched)."""
    rot = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    rot[:, 0] *= np.sqrt(1.0 + error)
    return rot


def test_a_rotation_passes_unchanged_as_float():
    rot = Rotation.from_rotvec([0.1, 2.0, -0.4]).as_matrix()
    np.testing.assert_array_equal(check_rotation(rot), rot)
    assert check_rotation(rot.astype(np.float32).tolist()).dtype == np.float64


def test_the_matrix_of_a_float32_rounded_unit_quaternion_passes():
    """A quaternion stored in the float32 state vector and not renormalised."""
    rng = np.random.default_rng(0)
    quats = quaternion.as_unit_quaternion(rng.normal(size=(2000, 4))).astype(np.float32)
    for q in quats:
        check_rotation(quaternion.to_matrix(q.astype(float)))


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (
            np.diag([1.0, 1.0, -1.0]),
            r"rot is not a proper rotation matrix: det = -1\.0+, a reflection",
        ),
        (np.eye(3) * 1.01, r"rot is not a proper rotation matrix: not orthonormal, \|RᵀR − I\|max"),
        (np.eye(4), r"rot must be a 3×3 rotation matrix, got shape \(4, 4\)"),
        (np.full((3, 3), np.nan), "rot has non-finite entries"),
    ],
)
def test_what_is_wrong_is_said(matrix, message):
    with pytest.raises(ValueError, match=message):
        check_rotation(matrix, "rot")


def test_rigid_transforms_check_their_rotation_the_same_way():
    with pytest.raises(ValueError, match="fr3_T_panda rotation is not a proper rotation matrix"):
        check_rigid_transform(
            make_transform(np.diag([1.0, -1.0, 1.0]), [1.0, 0.0, 0.0]), "fr3_T_panda"
        )
    with pytest.raises(ValueError, match="bottom row"):
        check_rigid_transform(np.vstack([np.eye(4)[:3], [0.0, 0.0, 1e-3, 1.0]]))


@pytest.mark.parametrize(
    "check",
    [
        check_rotation,
        lambda rot: check_rigid_transform(make_transform(rot, np.zeros(3))),
        lambda rot: check_probe_pose(rot, np.zeros(3)),
        lambda rot: ReferenceMapping(tracker_to_base=rot),
    ],
    ids=["check_rotation", "rigid transform", "probe pose", "tracker_to_base"],
)
def test_every_caller_uses_the_one_tolerance(check):
    check(skewed(0.5 * ROTATION_ATOL))
    with pytest.raises(ValueError, match="not orthonormal"):
        check(skewed(2.0 * ROTATION_ATOL))
