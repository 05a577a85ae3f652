"""The evaluations' teleoperation rig: scripted leader tools through the whole leader path.

One tracker frame per control tick (``COMMAND_RATE_HZ``): the true poses of the two leader
tools (tracker frame) → `SimulatedTracker` (rate, latency, jitter) → optional low-pass
filter (`PoseLowPass`) → per arm the leader's own `ArmEngagement` (docking, hold and
clutch on the absolute `ReferenceMapping`, with the `DaissLeaderConfig` settings) →
`DaissSimulation.apply_action` (workspace clamp, `TargetQueue`, `CollisionGate`, mink IK,
MuJoCo servos).

The tracker looks down at the leader stand from across the table (``WORLD_R_TRACKER``),
which the mappings know, as after the tracker-to-robot registration. The helpers at the
end (`minimum_jerk`, `interpolate`, `rotvec_quaternion`) script the tools' paths.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_daiss.control import ReferenceMapping
from lerobot_daiss.features import ARMS
from lerobot_daiss.geometry import Pose, quaternion, slerp
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.simulation import DaissSimulation
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig
from lerobot_daiss.teleoperators.engagement import ArmEngagement, EngagementState
from lerobot_daiss.teleoperators.ndi_tracker import ToolPose
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTracker, SimulatedTrackerConfig

COMMAND_RATE_HZ = 60.0
"""Tracker rate = command rate = control rate: one `apply_action` per tracker frame."""

WORLD_R_TRACKER = Rotation.from_euler("ZX", [90.0, -120.0], degrees=True).as_matrix()
"""Orientation of the tracker's axes in the world (= FR3 base) frame."""

LEADER_HOME = {
    "probe": Pose(np.array([-0.10, 0.05, -1.0]), quaternion.from_matrix(np.eye(3))),
    "needle": Pose(
        np.array([0.10, 0.05, -1.0]),
        quaternion.from_rotation(Rotation.from_euler("xyz", [20.0, -10.0, 30.0], True)),
    ),
}
"""Home (docking) poses of the two hand-held leader tools in the tracker frame (m, wxyz)."""


@dataclass
class Frame:
    """One control tick: leader and command at ``time_s``, follower one tick later."""

    time_s: float
    leader: dict[str, Pose]
    """True leader poses (tracker frame)."""
    command: dict[str, Pose]
    """Arm commands submitted (each arm's base frame): the follower's targets while
    docking or holding, the mapped tool poses once engaged."""
    measured: dict[str, Pose]
    """Measured tool-tip poses after the tick (each arm's base frame)."""


class PoseLowPass:
    """First-order low-pass of a pose stream at a fixed rate: EMA on position, SLERP on
    orientation, ``alpha = 1 − exp(−2π f_c / rate)``. ``cutoff_hz = 0`` passes through."""

    def __init__(self, cutoff_hz: float, rate_hz: float):
        if not (math.isfinite(cutoff_hz) and cutoff_hz >= 0.0):
            raise ValueError(f"filter cutoff must be ≥ 0 Hz, got {cutoff_hz}")
        self.alpha = 1.0 if cutoff_hz == 0.0 else 1.0 - math.exp(-2 * math.pi * cutoff_hz / rate_hz)
        self.state: Pose | None = None

    def __call__(self, pose: Pose) -> Pose:
        if self.state is None or self.alpha >= 1.0:
            self.state = pose
        else:
            self.state = interpolate(self.state, pose, self.alpha)
        return self.state


class TeleopRig:
    """Leader tools → tracker → filter → `ArmEngagement` → `DaissSimulation`.

    `dock(home)` rests the tools until both arms are engaged; `step(leader_poses)` then
    runs one tracker frame / control tick. A tool the tracker does not see (a pose of
    None, or a dropout) holds its arm on its last target, and re-engages there when seen
    again (the real leader's behaviour).
    """

    def __init__(
        self,
        seed: int,
        tracker_config: SimulatedTrackerConfig | None = None,
        sim_config: SimulationConfig | None = None,
        filter_hz: float = 0.0,
        leader_config: DaissLeaderConfig | None = None,
    ):
        """``leader_config``: docking, staleness and scale settings of the leader (its
        defaults if None; the rig has its own tracker registration and tracker)."""
        self.sim_config = sim_config or SimulationConfig(
            policy_rate_hz=COMMAND_RATE_HZ, control_rate_hz=COMMAND_RATE_HZ
        )
        self.sim = DaissSimulation(self.sim_config)
        self.sim.reset(seed)
        self.dt = 1.0 / self.sim_config.policy_rate_hz
        self.tracker = SimulatedTracker(tracker_config or SimulatedTrackerConfig(seed=seed))
        leader = leader_config or DaissLeaderConfig()
        tracker_to_base = {
            "probe": WORLD_R_TRACKER,
            "needle": self.sim.fr3_T_panda[:3, :3].T @ WORLD_R_TRACKER,
        }
        self.arms = {
            arm: ArmEngagement(
                ReferenceMapping(tracker_to_base[arm], leader.scale),
                leader.dock_still_s,
                leader.dock_tolerance_m,
                leader.stale_after_s,
            )
            for arm in ARMS
        }
        self.filters = {arm: PoseLowPass(filter_hz, 1.0 / self.dt) for arm in ARMS}
        self.time_s = 0.0

    @property
    def pipeline(self):
        return self.sim.pipeline

    @property
    def engaged(self) -> bool:
        """Both arms follow their tools."""
        return all(a.state is EngagementState.ENGAGED for a in self.arms.values())

    def dock(self, home: Mapping[str, Pose], max_wait_s: float = 2.0) -> None:
        """Rest the tools at ``home`` (tracker frame) until both arms have docked and
        engaged; RuntimeError if that takes longer than ``max_wait_s`` (s)."""
        while not self.engaged:
            if self.time_s > max_wait_s:
                raise RuntimeError(f"the leader tools did not dock within {max_wait_s} s")
            self.step(home)

    def step(self, leader: Mapping[str, Pose | None]) -> Frame:
        """One tick: track ``leader`` (true poses, tracker frame; None: out of view), map,
        execute."""
        time_s = self.time_s
        reading = self.tracker.update(time_s, leader)
        targets = {
            "probe": self.pipeline.probe_queue.goal,
            "needle": self.pipeline.needle_queue.goal,
        }
        command = {
            arm: self.arms[arm].update(
                self._filtered(arm, reading.tools[arm]), time_s, targets[arm]
            )
            for arm in ARMS
        }
        self.sim.apply_action(np.concatenate([command[arm].as_vector() for arm in ARMS]))
        self.time_s += self.dt
        probe, needle = self.sim.measured_tool_poses()
        return Frame(time_s, dict(leader), command, {"probe": probe, "needle": needle})

    def _filtered(self, arm: str, tool: ToolPose) -> ToolPose:
        if not tool.visible:
            return tool
        pose = self.filters[arm](Pose(tool.position_m, tool.quaternion_wxyz))
        return dataclasses.replace(tool, position_m=pose.position, quaternion_wxyz=pose.quat)


# -- the tools' paths ----------------------------------------------------------------------


def minimum_jerk(s) -> np.ndarray:
    """Minimum-jerk progress ``10s³ − 15s⁴ + 6s⁵`` of a normalised time ``s`` in [0, 1]."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def interpolate(start: Pose, goal: Pose, alpha: float) -> Pose:
    """LERP/SLERP between two poses at progress ``alpha``."""
    return Pose(
        start.position + alpha * (goal.position - start.position),
        slerp(start.quat, goal.quat, alpha),
    )


def rotvec_quaternion(rotvec) -> np.ndarray:
    """Scalar-first unit quaternion of a rotation vector (rad)."""
    return quaternion.from_rotation(Rotation.from_rotvec(np.asarray(rotvec, dtype=float)))
