"""The two DAISS devices on their ``sim`` backends, stepped frame by frame as
``lerobot-record`` steps them: observe the follower, ask the leader, send the action.

The follower is the embedded MuJoCo system (episode 0 on seed ``seed``), the leader the
scripted clinician holding the tools in front of the emulated tracker. Nothing here
injects a fault: each fault module wraps one real object of these devices (the tracker,
the ultrasound renderer, a camera) and reads what `step` records.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.robots import follower_link
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, SimLeaderConfig
from lerobot_daiss.teleoperators.daiss_leader import DaissLeader
from lerobot_daiss.teleoperators.engagement import EngagementState

ARMS = features.ARMS
POSITION_KEYS = {arm: [f"{arm}.{axis}" for axis in "xyz"] for arm in ARMS}


@dataclass
class Step:
    """One frame: what the follower measured, what was queued, what the leader was doing."""

    frame: int
    measured: dict[str, np.ndarray]
    """Measured tool-tip positions (m), each arm's base frame, at this frame's observation."""
    queued: dict[str, np.ndarray]
    """Target poses (7,) queued this frame (`send_action`'s return), each arm's base frame."""
    phase: int
    leader: dict[str, EngagementState]
    observation: dict
    """The follower's full observation (features and images)."""
    needle_held: bool
    """The follower held the needle this frame (frozen ultrasound image)."""
    both_held: bool
    """The follower held both arms this frame (a camera lost)."""


class SimDevices:
    """`DaissFollower` + `DaissLeader` (both ``backend=sim``) on ``seed``; a context manager
    (connects on enter, disconnects on exit)."""

    def __init__(self, seed: int):
        self._calibration_dir = tempfile.TemporaryDirectory(prefix="daiss-fault-eval-")
        self.robot = DaissFollower(
            DaissFollowerConfig(
                backend="sim",
                sim=SimFollowerConfig(seed=seed),
                calibration_dir=Path(self._calibration_dir.name),
            )
        )
        self.teleop = DaissLeader(DaissLeaderConfig(backend="sim", sim=SimLeaderConfig(seed=seed)))
        self.frames = 0

    def __enter__(self) -> SimDevices:
        self.robot.connect(calibrate=False)  # the simulated arms' true base-to-base transform
        self.teleop.connect()
        return self

    def __exit__(self, *exc) -> None:
        if self.teleop.is_connected:
            self.teleop.disconnect()
        if self.robot.is_connected:
            self.robot.disconnect()
        self._calibration_dir.cleanup()

    @property
    def sim(self):
        """The follower's `DaissSimulation`."""
        return self.robot.backend.sim

    @property
    def snapshot_observation(self):
        """The simulation's `Observation` of the latest frame (image features included)."""
        return follower_link.latest(self.robot.id).observation

    @property
    def engaged(self) -> bool:
        return self.teleop.engaged

    def step(self) -> Step:
        """One frame: observe, ask the leader, send."""
        observation = self.robot.get_observation()
        faults = self.robot.sensor_faults
        held = (faults.holds_needle, faults.holds_both)
        action = self.teleop.get_action()
        queued = self.robot.send_action(action)
        names = features.action_names()
        vector = np.array([queued[n] for n in names])
        step = Step(
            self.frames,
            {arm: np.array([observation[k] for k in POSITION_KEYS[arm]]) for arm in ARMS},
            {arm: vector[7 * i : 7 * i + 7] for i, arm in enumerate(ARMS)},
            int(observation["phase"]),
            {arm: engagement.state for arm, engagement in self.teleop.arms.items()},
            observation,
            *held,
        )
        self.frames += 1
        return step

    def run_until(self, condition, max_frames: int) -> list[Step]:
        """Step until ``condition(step)`` holds (that step included) or ``max_frames``."""
        steps = []
        for _ in range(max_frames):
            steps.append(self.step())
            if condition(steps[-1]):
                break
        return steps

    def complete(self, observation: dict) -> bool:
        """``observation`` has every feature the follower declares, images at their shapes."""
        for name, kind in self.robot.observation_features.items():
            if name not in observation:
                return False
            if isinstance(kind, tuple) and np.shape(observation[name]) != kind:
                return False
        return True
