"""Target queue: absolute targets in at any rate, smooth targets out at the control rate.

Each new target starts a segment from the pose last emitted (so nothing jumps when a
target arrives mid-interpolation) to the new target; position is LERPed and orientation
SLERPed (hemisphere-consistent, `SlerpArc`) over ``max(command_period, distance / v_max,
angle / ω_max)``. Along a segment the interpolation parameter only grows to 1, so the
output never overshoots the target, and no control step moves faster than the caps.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_daiss.control.limits import PANDA_CARTESIAN_LIMITS, CartesianSpeedLimits
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.slerp import SlerpArc


class TargetQueue:
    """Interpolates one arm's tool-tip targets (arm base frame) to the control rate."""

    def __init__(
        self,
        start: Pose,
        control_period: float,
        command_period: float,
        max_linear_speed: float | None = None,
        max_angular_speed: float | None = None,
        ceiling: CartesianSpeedLimits = PANDA_CARTESIAN_LIMITS,
    ):
        """Periods in s; speed caps in m/s and rad/s, default and upper bound ``ceiling``."""
        for name, value in (("control_period", control_period), ("command_period", command_period)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number of seconds, got {value}")
        self.control_period = float(control_period)
        self.command_period = float(command_period)
        self.max_linear_speed = _checked_speed(
            "max_linear_speed", max_linear_speed, ceiling.linear, "m/s"
        )
        self.max_angular_speed = _checked_speed(
            "max_angular_speed", max_angular_speed, ceiling.angular, "rad/s"
        )
        self.reset(start)

    def reset(self, pose: Pose) -> None:
        """Hold ``pose``: no segment in progress."""
        pose = Pose.checked(*pose, name="start")
        self._current = pose
        self._start = pose
        self._goal = pose
        self._offset = np.zeros(3)
        self._arc = SlerpArc(pose.quat, pose.quat)
        self._alpha = 1.0
        self._d_alpha = 1.0

    @property
    def current(self) -> Pose:
        """The pose emitted by the last `step` (or the start pose)."""
        return self._current

    @property
    def goal(self) -> Pose:
        """The latest target pushed."""
        return self._goal

    @property
    def settled(self) -> bool:
        """True once the emitted pose has reached the latest target."""
        return self._alpha >= 1.0

    def push(self, target: Pose) -> None:
        """Start moving from the current emitted pose to ``target``; ValueError on a
        NaN/inf or zero-length target, which then changes nothing."""
        self.push_validated(Pose.checked(*target, name="target"))

    def resume_from(self, pose: Pose) -> None:
        """Head for the same goal again, from ``pose`` (a validated pose: where the collision
        gate holds the arm). The segment restarts there, so the emitted poses stay
        continuous and within the caps; the goal is kept."""
        self._current = pose
        self.push_validated(self._goal)

    def push_validated(self, target: Pose) -> None:
        """`push` for a target already passed through `Pose.checked`."""
        start = self._current
        arc = SlerpArc(start.quat, target.quat)
        offset = target.position - start.position
        distance = math.sqrt(float(offset @ offset))
        angle = 2.0 * arc.theta  # rotation angle is twice the quaternion arc
        duration = max(
            self.command_period,
            distance / self.max_linear_speed,
            angle / self.max_angular_speed,
        )
        self._start = start
        self._goal = Pose(target.position, arc.end)
        self._arc = arc
        self._offset = offset
        self._alpha = 0.0
        self._d_alpha = self.control_period / duration

    def step(self) -> Pose:
        """Advance one control period; returns the interpolated target."""
        if self._alpha >= 1.0:
            return self._current
        alpha = min(1.0, self._alpha + self._d_alpha)
        self._alpha = alpha
        if alpha >= 1.0:
            self._current = self._goal
            return self._current
        position = self._start.position + alpha * self._offset
        self._current = Pose(position, self._arc.at(alpha))
        return self._current


def _checked_speed(name: str, value: float | None, ceiling: float, unit: str) -> float:
    if value is None:
        return float(ceiling)
    if not (math.isfinite(value) and 0.0 < value <= ceiling):
        raise ValueError(f"{name} must be in (0, {ceiling}] {unit} (the Franka limit), got {value}")
    return float(value)
