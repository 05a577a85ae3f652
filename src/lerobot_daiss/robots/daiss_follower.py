"""The DAISS follower as a LeRobot Robot: both arms, their cameras, the phase and the plan.

* Actions (`features.action_names`): the 14 target tool-tip poses, each arm in its own
  base frame. `send_action` passes them through the command path (workspace clamp, target
  queue at the control rate, collision gate) and returns the targets actually queued.
* Observations: ``observation.state`` by name (`features.state_names`: measured poses,
  joints, the live ``phase`` from the phase tracker, the plan) and the four images.
* Calibration: the hand-eye + base-to-base chain giving ``fr3_T_panda``, saved as
  ``<calibration_dir>/<id>.json`` and reloaded on connect.

A rejected action (any value that is not one real number, NaN, inf, a zero quaternion, a
missing or unknown key: `control.action_validation`) is counted in ``rejected_actions``,
logged (rate-limited) and not executed: the arms hold their last accepted targets, and the
returned action says so. `hold` (LeRobot's command-hold opt-in, used by ``lerobot-rollout``
while the policy has no action) is the same safety hold without a command.

Sensor faults (`sensor_faults`): a camera that fails mid-episode makes the backend repeat
its last image and the follower hold both arms, refusing every command until the next
episode, so the loop and its recording go on instead of ending in a traceback; a frozen
ultrasound image holds the needle arm until the image is live again. One log line per
onset.
"""

from __future__ import annotations

import logging
from functools import cached_property
from pathlib import Path

import numpy as np
from lerobot.robots.robot import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_daiss import features
from lerobot_daiss.control.action_validation import (
    RejectedAction,
    RejectionLog,
    action_from_mapping,
)
from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots import follower_link
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.follower_backend import FollowerBackend
from lerobot_daiss.robots.sensor_faults import SensorFaults

logger = logging.getLogger(__name__)

DEFAULT_ID = "daiss"
"""Robot id when none is given (names the calibration file and the follower link)."""


def make_follower_backend(config: DaissFollowerConfig) -> FollowerBackend:
    """The backend ``config.backend`` names, built from its section of the config (imported
    only then: MuJoCo for ``sim``, the Franka drivers and cameras for ``franka``)."""
    if config.backend == "sim":
        from lerobot_daiss.robots.sim_follower_backend import SimFollowerBackend

        return SimFollowerBackend(config.sim)
    from lerobot_daiss.robots.franka.franka_follower_backend import FrankaFollowerBackend

    return FrankaFollowerBackend(config.franka)


class DaissFollower(Robot):
    """FR3 + probe and Panda + needle (``--robot.type=daiss_follower``)."""

    config_class = DaissFollowerConfig
    name = "daiss_follower"
    supports_command_hold = True

    def __init__(self, config: DaissFollowerConfig):
        if config.id is None:
            config.id = DEFAULT_ID
        self.base_to_base: BaseToBaseCalibration | None = None
        super().__init__(config)  # loads an existing calibration file
        self.config = config
        self.backend = make_follower_backend(config)
        self._rejections = RejectionLog(logger, f"{self} send_action")
        self.sensor_faults = SensorFaults(logger, str(self))
        """Camera-loss and frozen-ultrasound holds, with their counts."""
        self._holding = False
        self.live_view = None
        """`viz.live_view.LiveView` while connected with ``config.live_view``."""

    @property
    def rejected_actions(self) -> int:
        """Actions `send_action` refused since the Robot was made (the arms held instead)."""
        return self._rejections.count

    # -- features --------------------------------------------------------------------------

    @cached_property
    def observation_features(self) -> dict:
        state = dict.fromkeys(features.state_names(), float)
        return {**state, **self.backend.camera_shapes}

    @cached_property
    def action_features(self) -> dict:
        return dict.fromkeys(features.action_names(), float)

    @property
    def cameras(self) -> dict:
        """Camera names (LeRobot sizes its image writer by ``len(robot.cameras)``)."""
        return self.backend.camera_shapes

    # -- connection and calibration ------------------------------------------------------

    @property
    def is_connected(self) -> bool:
        return self.backend.is_connected

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        self.sensor_faults.clear()
        self.backend.connect()
        if self.base_to_base is not None:
            logger.info("%s: fr3_T_panda from %s", self, self.calibration_fpath)
            self.backend.use_calibration(self.base_to_base)
        elif calibrate:
            self.calibrate()
        else:
            logger.warning("%s connected without a base-to-base calibration", self)
        self.configure()
        if self.config.live_view:
            from lerobot_daiss.viz.live_view import LiveView

            self.live_view = LiveView.start(self)

    @property
    def is_calibrated(self) -> bool:
        return self.base_to_base is not None

    @check_if_not_connected
    def calibrate(self) -> None:
        calibration = self.backend.calibrate()
        logger.info("%s calibrated: %s", self, calibration.summary())
        self.base_to_base = calibration
        self._save_calibration()
        self.backend.use_calibration(calibration)

    def _load_calibration(self, fpath: Path | None = None) -> None:
        self.base_to_base = BaseToBaseCalibration.load(fpath or self.calibration_fpath)

    def _save_calibration(self, fpath: Path | None = None) -> None:
        self.base_to_base.save(fpath or self.calibration_fpath)

    def configure(self) -> None:
        """Nothing to set beyond the connection (collision thresholds and gains are applied
        by the arm drivers when they connect)."""

    # -- loop ----------------------------------------------------------------------------

    @check_if_not_connected
    def get_observation(self) -> dict:
        frame = self.backend.observe()
        self.sensor_faults.observe(frame)
        probe_target, needle_target = self.backend.targets()
        follower_link.publish(
            self.id,
            follower_link.FollowerSnapshot(
                frame.probe,
                frame.needle,
                probe_target,
                needle_target,
                frame.episode,
                frame.time_s,
                frame.detail,
                frame.episode_start,
            ),
        )
        if self.live_view is not None:
            self.live_view.log_observation(frame)
        observation = dict(zip(features.state_names(), frame.state.tolist(), strict=True))
        observation.update(frame.images)
        return observation

    @check_if_not_connected
    def send_action(self, action: dict) -> dict:
        """Queue ``action``, a dict from exactly the 14 `features.action_names` (m, and
        quaternion components; each arm in its base frame) to real numbers, and return the
        targets queued: positions clamped to the workspace box, quaternions normalised.

        Each value is a Python int or float, a numpy real scalar, or a numpy array or torch
        tensor of one real element (`control.action_validation`). Anything else in any key
        (strings, numeric ones included; None; containers; bools; NaN or inf; values no
        float holds), a quaternion too short to normalise, a missing key or an unknown one
        (rejected: a misnamed key usually means a policy made for another robot) rejects
        the whole action without raising: the period runs as a `hold`, the arms keep
        their last accepted targets (which are returned), ``rejected_actions`` counts it and
        the log names the key and the problem (the first of each kind, then every
        `action_validation.LOG_EVERY`-th). Huge finite positions are clamped, not rejected.
        """
        names = features.action_names()
        probe, needle = self._queue(action)
        self._holding = False
        sent = np.concatenate((probe.as_vector(), needle.as_vector()))
        if self.live_view is not None:
            self.live_view.log_action(sent)
        return dict(zip(names, sent.tolist(), strict=True))

    def _queue(self, action) -> tuple[Pose, Pose]:
        """Send ``action`` through the command path and return the targets it queued; if it
        is rejected, run the period as a hold and return the targets the arms hold. While a
        camera is lost every command is refused (a hold); while the ultrasound image is
        frozen the needle arm keeps its last target."""
        if self.sensor_faults.holds_both:
            self.sensor_faults.refuse()
            self.backend.hold()
            return self.backend.targets()
        try:
            vector = action_from_mapping(action)
        except RejectedAction as exc:
            self._rejections.reject(exc)
            self.backend.hold()
            return self.backend.targets()
        probe, needle = Pose(vector[:3], vector[3:7]), Pose(vector[7:10], vector[10:])
        if self.sensor_faults.holds_needle:
            needle = self.backend.targets()[1]
        try:
            return self.backend.send(probe, needle)
        except ValueError as exc:  # the command path's own refusal (`FollowerBackend.send`)
            self._rejections.reject(exc)
            return self.backend.targets()

    @check_if_not_connected
    def hold(self) -> None:
        """The follower's safety hold until the next action: no new targets, so both arms
        keep heading to, then hold, their last accepted targets (the collision gate still
        holds an arm on its last safe target). Logged once per hold, not per call."""
        self.backend.hold()
        if not self._holding:
            self._holding = True
            probe, needle = self.backend.targets()
            logger.info(
                "%s holding until the next action: probe target %s m (FR3 base), needle "
                "target %s m (Panda base)",
                self,
                np.round(probe.position, 4).tolist(),
                np.round(needle.position, 4).tolist(),
            )

    @check_if_not_connected
    def disconnect(self) -> None:
        follower_link.withdraw(self.id)
        if self.live_view is not None:
            self.live_view.close()
            self.live_view = None
        self.backend.disconnect()
