"""Docking, hold and clutch of one leader tool driving one follower arm.

* **docking**: until the tool has rested in its dock (visible, still within a tolerance
  for a while) the arm holds; then the tool's pose and the follower's target become the
  zero-reference of the absolute mapping (`ReferenceMapping.engage`).
* **engaged**: the arm's target is the mapped tool pose.
* **holding**: the tool is missing (occluded, NaN) or its sample is stale: the arm holds
  its last target. When the tool is seen again the mapping re-engages on that held
  target (the clutch): the next target equals it, so the arm never jumps.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from lerobot_daiss.control.reference_mapping import ReferenceMapping
from lerobot_daiss.geometry import Pose
from lerobot_daiss.teleoperators.ndi_tracker import ToolPose


class EngagementState(Enum):
    DOCKING = "docking"
    ENGAGED = "engaged"
    HOLDING = "holding"


class ArmEngagement:
    """One tool → one arm; `update` once per leader cycle."""

    def __init__(
        self,
        mapping: ReferenceMapping,
        dock_still_s: float,
        dock_tolerance_m: float,
        stale_after_s: float,
    ):
        self.mapping = mapping
        self.dock_still_s = dock_still_s
        self.dock_tolerance_m = dock_tolerance_m
        self.stale_after_s = stale_after_s
        self.reset()

    def reset(self) -> None:
        """Back to docking (a new episode: the follower starts from a new pose)."""
        self.mapping.disengage()
        self.state = EngagementState.DOCKING
        self.last_target: Pose | None = None
        self._dock_anchor: np.ndarray | None = None
        self._dock_since = 0.0
        self.holds = 0
        """Cycles this arm held because its tool was missing or stale."""

    def update(self, tool: ToolPose, now_s: float, follower_target: Pose) -> Pose:
        """The arm's target (its base frame) for this cycle.

        ``tool``: the latest sample of the leader tool (tracker frame); ``now_s``: the
        clock the sample times are on (s); ``follower_target``: what the arm is heading to
        or holding now (the zero-reference at docking).
        """
        if self.last_target is None:
            self.last_target = follower_target
        fresh = tool.visible and now_s - tool.timestamp_s <= self.stale_after_s
        if not fresh:
            self._dock_anchor = None
            if self.state is EngagementState.ENGAGED:
                self.mapping.disengage()
                self.state = EngagementState.HOLDING
            if self.state is EngagementState.HOLDING:
                self.holds += 1
            return self.last_target
        leader = Pose(tool.position_m, tool.quaternion_wxyz)
        if self.state is EngagementState.DOCKING:
            if not self._docked(leader.position, now_s):
                self.last_target = follower_target
                return follower_target
            self.mapping.engage(leader, follower_target)
            self.state = EngagementState.ENGAGED
        elif self.state is EngagementState.HOLDING:
            self.mapping.engage(leader, self.last_target)
            self.state = EngagementState.ENGAGED
        self.last_target = self.mapping.target(leader)
        return self.last_target

    def _docked(self, position: np.ndarray, now_s: float) -> bool:
        anchor = self._dock_anchor
        if anchor is None or np.linalg.norm(position - anchor) > self.dock_tolerance_m:
            self._dock_anchor = position.copy()
            self._dock_since = now_s
        return now_s - self._dock_since >= self.dock_still_s
