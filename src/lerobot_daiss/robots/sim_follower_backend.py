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
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.follower_backend import FollowerBackend, FollowerFrame
from lerobot_daiss.robots.simulated_cadence import SlowLoopNotice
from lerobot_daiss.sim.calibration_rig import calibrate_in_sim
from lerobot_daiss.sim.config_simulation import MAX_SEED
from lerobot_daiss.sim.simulation import DaissSimulation

logger = logging.getLogger(__name__)

HOLD_ACTION = np.full(len(features.action_names()), np.nan)
"""No new targets: the simulation rejects it and the arms keep heading to, then hold, their
last accepted targets, with the collision gate still running."""


class SimFollowerBackend(FollowerBackend):
    def __init__(self, config: SimFollowerConfig):
        self.config = config
        self.sim: DaissSimulation | None = None
        self.episode = -1
        self.seed = int(config.seed)
        self._last_command_s: float | None = None
        self._commands_this_episode = 0
        self._slow_loop_notice: SlowLoopNotice | None = None

    @property
    def is_connected(self) -> bool:
        return self.sim is not None

    @property
    def camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        return self.config.simulation.image_shapes()

    def connect(self) -> None:
        self.sim = DaissSimulation(self.config.simulation)
        self.episode = -1
        self._start_episode(int(self.config.seed))
        self._slow_loop_notice = SlowLoopNotice().install()

    def disconnect(self) -> None:
        self._report_episode()
        self._slow_loop_notice.remove()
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
        if not self._run_period(action):
            raise ValueError(f"rejected action (arms hold their last targets): {action}")
        return self.targets()

    def hold(self) -> None:
        """One command period with no new command: the simulation's own hold for a rejected
        action (`DaissSimulation.apply_action`), so simulated time and the stream go on."""
        self._run_period(HOLD_ACTION)

    def _run_period(self, action: np.ndarray) -> bool:
        """Run one command period towards ``action``; False if the simulation rejected it."""
        accepted = self.sim.apply_action(action)
        self._last_command_s = time.monotonic()
        self._commands_this_episode += 1
        return accepted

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
