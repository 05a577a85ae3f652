"""Absolute, reference-based leader → follower mapping (paper eq. 1).

See docs/architecture.md, "The command path".

At engagement the leader tool's pose ``(p_L0, R_L0)`` (tracker frame) and the follower's
zero-reference ``(p_0, R_0)`` (arm base frame) are stored. Afterwards

    Δp = s · A (p_L − p_L0),   ΔR = A (R_L R_L0ᵀ) Aᵀ,   p = p_0 + Δp,   R = ΔR R_0,

with ``A`` the tracker-to-base rotation (identity when the leader stand is aligned with
the robot, as in the paper) and ``s`` a motion scale. No frame-to-frame integration, so
a leader that returns to its pose returns the follower to its pose: no drift.
"""

from __future__ import annotations

import numpy as np

from lerobot_daiss.geometry import quaternion
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.transform import check_rotation


class NotEngagedError(RuntimeError):
    """`ReferenceMapping.target` was called before `engage`."""


class ReferenceMapping:
    """Maps leader tool poses to follower tool-tip targets for one arm."""

    def __init__(self, tracker_to_base=None, scale: float = 1.0):
        """``tracker_to_base``: 3×3 rotation of tracker axes into the follower base frame."""
        rot = (
            np.eye(3)
            if tracker_to_base is None
            else check_rotation(tracker_to_base, "tracker_to_base")
        )
        if not (np.isfinite(scale) and scale > 0.0):
            raise ValueError(f"scale must be a positive finite number, got {scale}")
        self._rot = rot
        self._q_rot = quaternion.from_matrix(rot)
        self._scale = float(scale)
        self._leader0: Pose | None = None
        self._follower0: Pose | None = None
        self._q_right: np.ndarray | None = None

    @property
    def engaged(self) -> bool:
        return self._leader0 is not None

    def engage(self, leader: Pose, follower: Pose) -> None:
        """Store the zero-references. Re-engaging with the follower's *current target*
        is the clutch: the next `target` equals that target, so nothing jumps."""
        leader = Pose.checked(*leader, name="leader")
        follower = Pose.checked(*follower, name="follower")
        self._leader0, self._follower0 = leader, follower
        # q = a ⊗ q_L ⊗ (q_L0* ⊗ a* ⊗ q_0): the bracket is fixed until the next engage.
        self._q_right = quaternion.multiply(
            quaternion.conjugate(leader.quat),
            quaternion.multiply(quaternion.conjugate(self._q_rot), follower.quat),
        )

    def disengage(self) -> None:
        self._leader0 = self._follower0 = self._q_right = None

    def target(self, leader: Pose) -> Pose:
        """The follower target for a leader pose. Raises `NotEngagedError` before
        `engage`, ValueError on a NaN/inf or zero-length leader pose."""
        if self._leader0 is None:
            raise NotEngagedError("the mapping is not engaged: call engage() first")
        leader = Pose.checked(*leader, name="leader")
        position = self._follower0.position + self._scale * (
            self._rot @ (leader.position - self._leader0.position)
        )
        quat = quaternion.multiply(self._q_rot, quaternion.multiply(leader.quat, self._q_right))
        return Pose(position, quat / np.linalg.norm(quat))

    def leader_for(self, follower: Pose) -> Pose:
        """The leader pose (tracker frame) that `target` maps to ``follower``: the inverse
        mapping, for emulating an operator who wants the follower at a pose."""
        if self._leader0 is None:
            raise NotEngagedError("the mapping is not engaged: call engage() first")
        follower = Pose.checked(*follower, name="follower")
        position = (
            self._leader0.position
            + self._rot.T @ (follower.position - self._follower0.position) / self._scale
        )
        # Invert q = a ⊗ q_L ⊗ r: q_L = a* ⊗ q ⊗ r*.
        quat = quaternion.multiply(
            quaternion.conjugate(self._q_rot),
            quaternion.multiply(follower.quat, quaternion.conjugate(self._q_right)),
        )
        return Pose(position, quat / np.linalg.norm(quat))
