"""Both arms' command path: workspace clamp and target queue per arm, one collision gate.

`submit` takes commands at the command rate (teleoperation or policy); `tick` runs at the
control rate and returns the pair the arms execute. A rejected command (NaN/inf, a zero or
too short quaternion, wrong shape) raises ValueError and changes nothing: the arms keep
heading to, then hold, their last accepted targets.

A goal the collision gate blocks is kept, not dropped. While the gate holds an arm on its
last safe target, the arm's queue keeps its goal and restarts its segment from the held
pose every tick, so the arm resumes toward the goal as soon as its next step is safe,
without a new command, and never jumps (it moves on from where it was held, within the
speed caps). A new command replaces the goal, as always. Why: whoever commands a pose, a
clinician or a policy, expects it to be reached once it is safe to; dropping the goal
would leave the arm silently short until a new command, which never comes when a policy
sends one goal and waits, or while the Robot holds. Each `TickResult` says which arm is held
this tick (``*_blocked``) and whose goal is still to be reached (``*_pending``); the gate
counts the held ticks (``blocked_count``, ``probe_blocked_count``,
``needle_blocked_count``). The gate plans no detour: arms whose straight paths block each
other (sent through each other) both wait, flagged every tick, until a new command moves
one of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lerobot_daiss.control.collision_gate import CollisionGate
from lerobot_daiss.control.limits import FR3_CARTESIAN_LIMITS, PANDA_CARTESIAN_LIMITS
from lerobot_daiss.control.target_queue import TargetQueue
from lerobot_daiss.control.workspace import WorkspaceLimits
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.transform import check_rigid_transform, invert_transform


class SubmitResult(NamedTuple):
    probe: Pose
    """The probe target queued (after clamping), FR3 base frame."""
    needle: Pose
    """The needle target queued (after clamping), Panda base frame."""
    probe_clamped: bool
    needle_clamped: bool


class TickResult(NamedTuple):
    """What the arms execute in one control period (`DualArmCommandPipeline.tick`)."""

    probe: Pose
    """Probe tool-tip target to execute (FR3 base frame)."""
    needle: Pose
    """Needle tool-tip target to execute (Panda base frame)."""
    d_min: float
    """Centre-segment distance (m) of the executed pair, ≥ 2r + c."""
    probe_blocked: bool
    """The gate holds the probe on its last safe target this tick; its goal is kept."""
    needle_blocked: bool
    """The gate holds the needle on its last safe target this tick; its goal is kept."""
    probe_pending: bool
    """The probe has not reached its goal (``probe_queue.goal``) yet: it is on its way, or
    held and will resume."""
    needle_pending: bool
    """The needle has not reached its goal (``needle_queue.goal``) yet."""


class DualArmCommandPipeline:
    """Command path of the two arms; targets in each arm's base frame."""

    def __init__(
        self,
        probe_queue: TargetQueue,
        needle_queue: TargetQueue,
        probe_workspace: WorkspaceLimits,
        needle_workspace: WorkspaceLimits,
        gate: CollisionGate,
    ):
        self.probe_queue = probe_queue
        self.needle_queue = needle_queue
        self.probe_workspace = probe_workspace
        self.needle_workspace = needle_workspace
        self.gate = gate
        self.clamped_commands = 0
        gate.reset(probe_queue.current, needle_queue.current)

    def reset(self, probe: Pose, needle: Pose) -> None:
        """Hold the measured poses (e.g. after connecting or an episode reset)."""
        probe = Pose.checked(*probe, name="probe")
        needle = Pose.checked(*needle, name="needle")
        self.gate.reset(probe, needle)
        self.probe_queue.reset(probe)
        self.needle_queue.reset(needle)

    def submit(self, probe: Pose, needle: Pose) -> SubmitResult:
        """Validate both commands, clamp them to their workspaces, queue them."""
        probe = Pose.checked(*probe, name="probe command")
        needle = Pose.checked(*needle, name="needle command")
        probe_pos, probe_clamped = self.probe_workspace.clamp(probe.position)
        needle_pos, needle_clamped = self.needle_workspace.clamp(needle.position)
        probe = Pose(probe_pos, probe.quat)
        needle = Pose(needle_pos, needle.quat)
        self.probe_queue.push_validated(probe)
        self.needle_queue.push_validated(needle)
        self.clamped_commands += probe_clamped + needle_clamped
        return SubmitResult(probe, needle, probe_clamped, needle_clamped)

    def tick(self) -> TickResult:
        """One control period: interpolate both arms, then gate the pair.

        A blocked arm's queue keeps its goal and restarts its segment from the pose it holds
        (module docstring), so it resumes from where it is: executed targets move
        continuously (at most the speed cap per tick) and cannot jump through the other arm.
        """
        probe_queue, needle_queue = self.probe_queue, self.needle_queue
        result = self.gate.filter(probe_queue.step(), needle_queue.step())
        if result.probe_blocked:
            probe_queue.resume_from(result.probe)
        if result.needle_blocked:
            needle_queue.resume_from(result.needle)
        return TickResult(*result, not probe_queue.settled, not needle_queue.settled)


@dataclass
class CommandPathConfig:
    """Speed caps, workspace box and collision cylinders of the command path (SI units)."""

    max_linear_speed: float = 0.25
    """Target-queue speed caps (m/s, rad/s), at most Franka's limits."""
    max_angular_speed: float = 1.0
    workspace_world: tuple[tuple[float, ...], tuple[float, ...]] = (
        (0.3, -0.25, 0.02),
        (0.8, 0.3, 0.45),
    )
    """Lower and upper corner of the box (FR3 base frame, m) both tool tips must stay in;
    the needle arm gets the box around its corners in the Panda base frame."""
    collision_radius: float = 0.02
    """Radius r of each tool cylinder (m); commands closer than 2r + clearance are held."""
    collision_clearance: float = 0.01
    probe_segment: tuple[tuple[float, ...], ...] = ((0.0, 0.0, -0.02), (0.0, 0.0, -0.2))
    """Probe cylinder's centre segment in the probe tool-tip frame (m): probe body to hand."""
    needle_segment: tuple[tuple[float, ...], ...] = ((0.0, 0.0, -0.13), (0.0, 0.0, -0.3))
    """Needle cylinder's centre segment in the needle tool-tip frame (m): holder to hand."""

    def build(
        self,
        probe: Pose,
        needle: Pose,
        fr3_T_panda: np.ndarray,
        control_rate_hz: float,
        command_rate_hz: float,
    ) -> DualArmCommandPipeline:
        """The pipeline holding the measured ``probe`` (FR3 base) and ``needle`` (Panda
        base) poses, with queues stepped at ``control_rate_hz`` and fed at
        ``command_rate_hz``."""
        fr3_T_panda = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        dt, command_dt = 1.0 / control_rate_hz, 1.0 / command_rate_hz
        lower, upper = (np.asarray(v, float) for v in self.workspace_world)
        corners = np.array(np.meshgrid(*zip(lower, upper, strict=True))).reshape(3, -1).T
        panda_T_fr3 = invert_transform(fr3_T_panda)
        in_panda = corners @ panda_T_fr3[:3, :3].T + panda_T_fr3[:3, 3]
        speeds = (self.max_linear_speed, self.max_angular_speed)
        return DualArmCommandPipeline(
            TargetQueue(probe, dt, command_dt, *speeds, FR3_CARTESIAN_LIMITS),
            TargetQueue(needle, dt, command_dt, *speeds, PANDA_CARTESIAN_LIMITS),
            WorkspaceLimits(lower, upper),
            WorkspaceLimits(in_panda.min(axis=0), in_panda.max(axis=0)),
            CollisionGate(
                np.asarray(self.probe_segment),
                np.asarray(self.needle_segment),
                self.collision_radius,
                self.collision_clearance,
                fr3_T_panda,
            ),
        )
