"""Kinematic control and safety: mapping, target queue, workspace clamp, collision gate
(paper sections "Kinematic Control" and "Bimanual Safety Mechanisms"). The base-to-base
calibration is the sub-package `lerobot_daiss.control.calibration`."""

from lerobot_daiss.control.collision_gate import CollisionGate, GateResult, UnsafeStartError
from lerobot_daiss.control.dual_arm import (
    CommandPathConfig,
    DualArmCommandPipeline,
    SubmitResult,
    TickResult,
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
    "ClampResult",
    "CollisionGate",
    "CommandPathConfig",
    "DualArmCommandPipeline",
    "GateResult",
    "NotEngagedError",
    "ReferenceMapping",
    "SubmitResult",
    "TargetQueue",
    "TickResult",
    "UnsafeStartError",
    "WorkspaceLimits",
]
