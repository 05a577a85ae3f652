"""The follower on the embedded MuJoCo system (`DaissSimulation`).

Each `send` runs one command period of the simulation (target queue, gate, IK, physics),
so simulated time advances with LeRobot's loop, one frame per call; the wall clock plays
no part.

Episodes. Episode *i* is one procedure on seed ``robot.sim.seed + i``: a new phantom,
lesion and start pose (the leader's clinician takes ``teleop.sim.seed + i``). Episode 0
starts at connect; episode *i* starts

* at `start_episode` (``daiss-sim-demos``), or
* at the first observation after LeRobot announces it: ``lerobot-record`` and
  ``lerobot-rollout``'s episodic strategy log "Recording episode *i*", *i* the dataset's
  index of the episode, before each recorded episode, and call nothing on this Robot in
  between (`episode_announcements`). So dataset episode *i* is seed ``robot.sim.seed + i``,
  also when a dataset is resumed.

Nothing else ends an episode: a slow frame, the pause while LeRobot saves an episode, or a
reset phase (``--dataset.reset_time_s``) continues the procedure on its seed, the arms
heading to or holding the operator's last targets. A restart of the current episode after
it ran frames (a re-recorded episode) starts its seed afresh. Without announcements
(``lerobot-teleoperate``, ``lerobot-replay``, ``daiss_base`` rollouts) a session is one
episode. When an episode ends (the next one starts, or the follower disconnects), the log
gives its seed, its frames and how far the needle tip ended from the lesion centre (ground
truth, never given to a policy).

A camera that fails mid-episode (a render that raises: MuJoCo's GL context lost, or a fault
injected by ``daiss-fault-eval``) does not end the loop: the frame is degraded — the
episode's last images stand in, the state holds the measured poses and joints with the
monitor's last phase and plan — and names the error in ``sensor_error``, on which the
follower holds both arms (`sensor_faults`). A camera failing at an episode's first frame
raises: no episode starts without its cameras.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.episode_announcements import EpisodeAnnouncements
from lerobot_daiss.robots.follower_backend import FollowerBackend, FollowerFrame
from lerobot_daiss.robots.simulated_cadence import SlowLoopNotice
from lerobot_daiss.sim.calibration_rig import calibrate_in_sim
from lerobot_daiss.sim.config_simulation import MAX_SEED
from lerobot_daiss.sim.simulation import HOLD_ACTION, DaissSimulation, Observation

logger = logging.getLogger(__name__)


class EpisodeOutcome(NamedTuple):
    """Where the current episode stands (simulator ground truth)."""

    episode: int
    seed: int
    frames: int
    """Command periods run (recorded frames, plus any unrecorded reset phase)."""
    time_s: float
    """Simulated time, s."""
    tip_to_target_m: float
    """Needle tip to lesion centre, m."""
    tip_in_target: bool
    """The needle tip is inside the lesion."""
    collisions: int
    """Policy steps that ended with the two arms in contact."""


class SimFollowerBackend(FollowerBackend):
    def __init__(self, config: SimFollowerConfig):
        self.config = config
        self.sim: DaissSimulation | None = None
        self.episode = 0
        self.seed = int(config.seed)
        self.episode_start = 0
        """Episode starts since connect (a restarted episode's too)."""
        self._frames = 0
        self._last_observation: Observation | None = None
        """This episode's latest complete observation (its images stand in for a failed
        camera's)."""
        self._announcements: EpisodeAnnouncements | None = None
        self._slow_loop_notice: SlowLoopNotice | None = None

    @property
    def is_connected(self) -> bool:
        return self.sim is not None

    @property
    def camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        return self.config.simulation.image_shapes()

    def connect(self) -> None:
        self.sim = DaissSimulation(self.config.simulation)
        self.episode_start = 0
        self._begin(0)
        self._announcements = EpisodeAnnouncements().install()
        self._slow_loop_notice = SlowLoopNotice().install()

    def disconnect(self) -> None:
        self._report_episode()
        self._announcements.remove()
        self._slow_loop_notice.remove()
        self.sim = None

    def start_episode(self, episode: int) -> None:
        """Start episode ``episode`` on seed ``config.seed + episode``; nothing to do if it
        is the current one and has run no frame yet."""
        if episode < 0:
            raise ValueError(f"episode must be ≥ 0, got {episode}")
        if episode == self.episode and self._frames == 0:
            return
        self._report_episode()
        self._begin(episode)

    def _begin(self, episode: int) -> None:
        self.episode = episode
        self.seed = (int(self.config.seed) + episode) % (MAX_SEED + 1)
        self._restart()
        logger.info("sim episode %d: seed %d", self.episode, self.seed)

    def _restart(self) -> None:
        """The current episode from its start: its seed's scene, no frame run, a new start
        for the leader to notice."""
        self.episode_start += 1
        self._frames = 0
        self._last_observation = self.sim.reset(self.seed)

    def outcome(self) -> EpisodeOutcome:
        """The current episode so far."""
        sim = self.sim
        return EpisodeOutcome(
            self.episode,
            self.seed,
            self._frames,
            sim.time_s,
            sim.tip_to_target(),
            sim.tip_in_target(),
            sim.collisions,
        )

    def _report_episode(self) -> None:
        """Log how the episode ended (ground truth, for the user: the policy never sees it)."""
        if self._frames == 0:
            return
        o = self.outcome()
        logger.info(
            "sim episode %d (seed %d) ended after %d frames (%.1f s simulated): needle tip "
            "%.2f mm from the lesion centre, %s the lesion; %d arm collisions",
            o.episode,
            o.seed,
            o.frames,
            o.time_s,
            1e3 * o.tip_to_target_m,
            "inside" if o.tip_in_target else "outside",
            o.collisions,
        )

    def observe(self) -> FollowerFrame:
        announced = self._announcements.take()
        if announced is not None:
            self.start_episode(announced)
        error = None
        try:
            obs = self._last_observation = self.sim.observe()
        except Exception as exc:  # a camera failed to render: a degraded frame (module doc)
            error = f"{type(exc).__name__}: {exc}"
            obs = self._degraded_observation()
        probe, needle = self.sim.measured_tool_poses()
        return FollowerFrame(
            obs.images,
            obs.state,
            probe,
            needle,
            self.episode,
            self.sim.time_s,
            obs,
            self.episode_start,
            self.sim.monitor.image_frozen,
            error,
        )

    def _degraded_observation(self) -> Observation:
        """This frame without new images: the episode's last ones, the measured poses and
        joints, the monitor's last phase and plan."""
        sim, last = self.sim, self._last_observation
        probe, needle = sim.measured_tool_poses()
        phase, plan = sim.monitor.tracker.phase, sim.monitor.planner.plan()
        state = features.state_vector(
            probe.as_vector(),
            needle.as_vector(),
            sim.scene.joint_positions("probe"),
            sim.scene.joint_positions("needle"),
            phase,
            plan.as_vector(),
        )
        return Observation(last.images, state, phase, plan, last.ultrasound)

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
        self._frames += 1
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
        """Restart the current episode, gated and observed with this calibration."""
        self.sim.use_calibration(calibration.fr3_T_panda)
        self._report_episode()
        self._restart()
