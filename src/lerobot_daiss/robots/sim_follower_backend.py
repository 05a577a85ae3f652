"""The follower on the embedded MuJoCo system (`DaissSimulation`).

Each `send` runs one command period of the simulation (target queue, gate, IK, physics),
so simulated time advances with LeRobot's loop, one frame per call. A new episode (the
next seed: a new phantom, lesion and start pose) begins at connect and whenever the command
stream pauses for ``new_episode_after_pause_s``, as ``lerobot-record`` does while it
saves an episode.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.follower_backend import FollowerBackend, FollowerFrame
from lerobot_daiss.sim.calibration_rig import calibrate_in_sim
from lerobot_daiss.sim.config_simulation import MAX_SEED
from lerobot_daiss.sim.simulation import DaissSimulation

logger = logging.getLogger(__name__)


class SimFollowerBackend(FollowerBackend):
    def __init__(self, config: DaissFollowerConfig):
        self.config = config
        self.sim: DaissSimulation | None = None
        self.episode = -1
        self.seed = int(config.seed)
        self._last_command_s: float | None = None
        self._commands_this_episode = 0

    @property
    def is_connected(self) -> bool:
        return self.sim is not None

    @property
    def camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        c = self.config.sim
        shapes = {name: (c.camera_height, c.camera_width, 3) for name in features.IMAGE_KEYS}
        shapes["ultrasound"] = (c.ultrasound_height, c.ultrasound_width, 3)
        return shapes

    def connect(self) -> None:
        self.sim = DaissSimulation(self.config.sim)
        self.episode = -1
        self._start_episode(int(self.config.seed))

    def disconnect(self) -> None:
        self._report_episode()
        self.sim = None

    def _report_episode(self) -> None:
        """Log how the episode ended (ground truth, for the user: the policy never sees it)."""
        if self._commands_this_episode == 0:
            return
        sim = self.sim
        logger.info(
            "sim episode %d (seed %d) ended after %.1f s: needle tip %.2f mm from the lesion "
            "centre, %s the lesion; %d arm collisions",
            self.episode,
            self.seed,
            sim.time_s,
            1e3 * sim.tip_to_target(),
            "inside" if sim.tip_in_target() else "outside",
            sim.collisions,
        )

    def _start_episode(self, seed: int) -> None:
        self._report_episode()
        self.seed = seed % (MAX_SEED + 1)
        self.episode += 1
        self.sim.reset(self.seed)
        self._commands_this_episode = 0
        logger.info("sim episode %d: seed %d", self.episode, self.seed)

    def observe(self) -> FollowerFrame:
        pause = self.config.new_episode_after_pause_s
        if (
            pause > 0
            and self._commands_this_episode > 0
            and time.monotonic() - self._last_command_s >= pause
        ):
            self._start_episode(self.seed + 1)
        obs = self.sim.observe()
        probe, needle = self.sim.measured_tool_poses()
        return FollowerFrame(
            obs.images, obs.state, probe, needle, self.episode, self.sim.time_s, obs
        )

    def send(self, probe: Pose, needle: Pose) -> tuple[Pose, Pose]:
        action = np.concatenate((probe.as_vector(), needle.as_vector()))
        accepted = self.sim.apply_action(action)
        self._last_command_s = time.monotonic()
        self._commands_this_episode += 1
        if not accepted:
            raise ValueError(f"rejected action (arms hold their last targets): {action}")
        return self.targets()

    def targets(self) -> tuple[Pose, Pose]:
        pipeline = self.sim.pipeline
        return pipeline.probe_queue.goal, pipeline.needle_queue.goal

    def calibrate(self) -> BaseToBaseCalibration:
        """Hand-eye calibration of both wrist cameras against the scene's board, then the
        base-to-base chain. The rig restores the scene; `use_calibration` then restarts the
        episode with the result."""
        return calibrate_in_sim(self.sim.scene)

    def use_calibration(self, calibration: BaseToBaseCalibration) -> None:
        self.sim.use_calibration(calibration.fr3_T_panda)
        self.sim.reset(self.seed)
