"""Docking, hold and clutch of one leader tool driving one follower arm.

* **docking**: until the tool has rested in its dock (visible, still within a tolerance
  for a while) the arm holds; then the tool's pose and the follower's target become the
  zero-reference of the absolute mapping (`ReferenceMapping.engage`).
* **engaged**: the arm's target is the mapped tool pose.
* **holding**: the tool is missing (occluded, or a pose with a NaN/inf value or a zero
  quaternion even if flagged visible) or its sample is stale: the arm holds its last
  target. When the tool is seen again the mapping re-engages on that held target (the
  clutch): the next target equals it, so the arm never jumps. Each entry into holding is
  counted (`hold_onsets`) with its reason (`hold_reason`), for the leader's log.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from lerobot_daiss.control.reference_mapping import ReferenceMapping
from lerobot_daiss.geometry import Pose
from lerobot_daiss.geometry.quaternion import MIN_NORM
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
        self.hold_onsets = 0
        """Times this arm went from engaged to holding."""
        self.hold_reason = ""
        """Why it last went to holding, e.g. ``missing`` or ``stale (130 ms old)``."""

    def update(self, tool: ToolPose, now_s: float, follower_target: Pose) -> Pose:
        """The arm's target (its base frame) for this cycle.

        ``tool``: the latest sample of the leader tool (tracker frame); ``now_s``: the
        clock the sample times are on (s); ``follower_target``: what the arm is heading to
        or holding now (the zero-reference at docking).
        """
        if self.last_target is None:
            self.last_target = follower_target
        problem = self._problem(tool, now_s)
        if problem is not None:
            self._dock_anchor = None
            if self.state is EngagementState.ENGAGED:
                self.mapping.disengage()
                self.state = EngagementState.HOLDING
                self.hold_onsets += 1
                self.hold_reason = problem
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

    def _problem(self, tool: ToolPose, now_s: float) -> str | None:
        """Why ``tool`` cannot drive the arm now, or None if it can."""
        if not tool.visible:
            return "missing"
        pose = np.concatenate((tool.position_m, tool.quaternion_wxyz))
        if not np.isfinite(pose).all() or np.linalg.norm(tool.quaternion_wxyz) < MIN_NORM:
            return "missing (a NaN/inf or zero-quaternion pose)"
        age_s = now_s - tool.timestamp_s
        if not age_s <= self.stale_after_s:
            return f"stale (newest sample {1e3 * age_s:.0f} ms old)"
        return None

    def _docked(self, position: np.ndarray, now_s: float) -> bool:
        anchor = self._dock_anchor
        if anchor is None or np.linalg.norm(position - anchor) > self.dock_tolerance_m:
            self._dock_anchor = position.copy()
            self._dock_since = now_s
        return now_s - self._dock_since >= self.dock_still_s
