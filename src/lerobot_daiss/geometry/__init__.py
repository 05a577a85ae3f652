"""Poses, quaternions, SLERP and segment distance: pure numpy/SciPy, SI units."""

from lerobot_daiss.geometry import quaternion
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.segments import segment_distance
from lerobot_daiss.geometry.slerp import SlerpArc, slerp
from lerobot_daiss.geometry.transform import (
    as_position,
    check_rigid_transform,
    check_rotation,
    invert_transform,
    make_transform,
    pose_to_transform,
    rotation_error,
    transform_to_pose,
    translation_error,
)

__all__ = [
    "Pose",
    "SlerpArc",
    "as_position",
    "check_rigid_transform",
    "check_rotation",
    "invert_transform",
    "make_transform",
    "pose_to_transform",
    "quaternion",
    "rotation_error",
    "segment_distance",
    "slerp",
    "transform_to_pose",
    "translation_error",
]
