"""Kinematic control and safety: mapping, target queue, workspace clamp, collision gate,
calibration (paper section "Kinematic Control" and "Bimanual Safety Mechanisms")."""

from lerobot_daiss.control.calibration import (
    ChessboardTarget,
    base_to_base_transform,
    calibrate_base_to_base,
    estimate_board_pose,
    hand_eye_calibration,
)
from lerobot_daiss.control.collision_gate import CollisionGate, GateResult, UnsafeStartError
from lerobot_daiss.control.dual_arm import (
    CommandPathConfig,
    DualArmCommandPipeline,
    SubmitResult,
)
from lerobot_daiss.control.limits import (
    FR3_CARTESIAN_LIMITS,
    PANDA_CARTESIAN_LIMITS,
    CartesianSpeedLimits,
)
from lerobot_daiss.control.reference_mapping import NotEngagedError, ReferenceMapping
from lerobot_daiss.control.target_queue import TargetQueue
from lerobot_daiss.control.workspace import ClampResult, WorkspaceLimits

__all__ = [
    "FR3_CARTESIAN_LIMITS",
    "PANDA_CARTESIAN_LIMITS",
    "CartesianSpeedLimits",
    "ChessboardTarget",
    "ClampResult",
    "CollisionGate",
    "CommandPathConfig",
    "DualArmCommandPipeline",
    "GateResult",
    "NotEngagedError",
    "ReferenceMapping",
    "SubmitResult",
    "TargetQueue",
    "UnsafeStartError",
    "WorkspaceLimits",
    "base_to_base_transform",
    "calibrate_base_to_base",
    "estimate_board_pose",
    "hand_eye_calibration",
]
