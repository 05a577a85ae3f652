"""The follower on the real arms: FR3 (franky) + Panda (panda-python) and LeRobot cameras.

`connect` opens both arm drivers and the cameras; once a base-to-base calibration is in
use (`use_calibration`), a `DualArmControlLoop` streams the command path's targets to both
arms at ``control_rate_hz`` (holding their measured poses until the first command). The
ultrasound camera's frames feed the same `ProcedureMonitor` as the simulation.

`calibrate` is the guided hand-eye procedure: for each arm in turn the operator moves it
(hand-guiding) to a view of the board and presses Enter; the flange pose and the wrist
camera's image are paired, and `calibrate_from_views` solves hand-eye and eq. (3).
"""

from __future__ import annotations

import logging
import time

import cv2
import numpy as np
from lerobot.cameras.utils import make_cameras_from_configs

from lerobot_daiss.control.calibration import (
    BaseToBaseCalibration,
    BoardViews,
    ChessboardTarget,
    calibrate_from_views,
    observe_board,
)
from lerobot_daiss.geometry import Pose, pose_to_transform
from lerobot_daiss.perception import ImagingGeometry
from lerobot_daiss.procedure_monitor import ProcedureMonitor
from lerobot_daiss.robots.follower_backend import FollowerBackend, FollowerFrame
from lerobot_daiss.robots.franka.arm_control_loop import DualArmControlLoop
from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig
from lerobot_daiss.robots.franka.drivers import make_arm_driver

logger = logging.getLogger(__name__)

WRIST_CAMERAS = {"probe": "probe_wrist", "needle": "needle_wrist"}


class FrankaFollowerBackend(FollowerBackend):
    def __init__(self, config: FrankaFollowerConfig, prompt=input):
        self.config = config
        self.arms = {
            "probe": make_arm_driver(config.probe_arm, "probe_arm"),
            "needle": make_arm_driver(config.needle_arm, "needle_arm"),
        }
        self.cameras = make_cameras_from_configs(config.cameras)
        us = config.cameras["ultrasound"]
        self.monitor = ProcedureMonitor(
            ImagingGeometry(
                int(us.height), int(us.width), config.ultrasound_width_m, config.ultrasound_depth_m
            ),
            config.monitor,
        )
        self.loop: DualArmControlLoop | None = None
        self.episode = 0
        self._prompt = prompt
        self._last_observation_s: float | None = None

    @property
    def is_connected(self) -> bool:
        return all(arm.is_connected for arm in self.arms.values())

    @property
    def camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        return {name: (c.height, c.width, 3) for name, c in self.config.cameras.items()}

    def connect(self) -> None:
        for arm in self.arms.values():
            arm.connect()
        for camera in self.cameras.values():
            camera.connect()

    def disconnect(self) -> None:
        errors = []
        if self.loop is not None:
            try:
                self.loop.stop()
            except Exception as exc:  # still close everything else
                errors.append(exc)
            self.loop = None
        for part in (*self.arms.values(), *self.cameras.values()):
            try:
                if part.is_connected:
                    part.disconnect()
            except Exception as exc:
                errors.append(exc)
        if errors:
            raise errors[0]

    def use_calibration(self, calibration: BaseToBaseCalibration) -> None:
        """Build the command path with this ``fr3_T_panda`` and start streaming (the arms
        hold their measured poses)."""
        if self.loop is not None:
            self.loop.stop()
        c = self.config
        probe, needle = (self.arms[a].read_state().tool_tip for a in ("probe", "needle"))
        pipeline = c.command_path.build(
            probe, needle, calibration.fr3_T_panda, c.control_rate_hz, c.command_rate_hz
        )
        self.loop = DualArmControlLoop(
            pipeline, self.arms["probe"], self.arms["needle"], c.control_rate_hz
        )
        self.loop.start()
        self.monitor.reset(c.prior_target, c.surface_height, calibration.fr3_T_panda)

    def _running_loop(self) -> DualArmControlLoop:
        if self.loop is None:
            raise RuntimeError(
                "backend=franka has no base-to-base calibration yet, so the collision gate "
                "cannot run: connect with calibrate=True or run lerobot-calibrate "
                "--robot.type=daiss_follower --robot.backend=franka ..."
            )
        return self.loop

    def observe(self) -> FollowerFrame:
        self._running_loop()
        images = {}
        for name, camera in self.cameras.items():
            try:
                images[name] = camera.async_read()
            except Exception as exc:
                raise RuntimeError(
                    f"camera {name!r} failed ({exc}); the arms hold their last targets"
                ) from exc
        states = {a: self.arms[a].read_state() for a in ("probe", "needle")}
        now = time.monotonic()
        last = self._last_observation_s
        dt = 1.0 / self.config.command_rate_hz if last is None else max(now - last, 1e-6)
        self._last_observation_s = now
        b_mode = cv2.cvtColor(images["ultrasound"], cv2.COLOR_RGB2GRAY)
        state, *_ = self.monitor.update(
            b_mode,
            states["probe"].tool_tip,
            states["needle"].tool_tip,
            states["probe"].joint_positions,
            states["needle"].joint_positions,
            dt,
        )
        return FollowerFrame(
            images,
            state,
            states["probe"].tool_tip,
            states["needle"].tool_tip,
            self.episode,
            now,
            image_frozen=self.monitor.image_frozen,
        )

    def send(self, probe: Pose, needle: Pose) -> tuple[Pose, Pose]:
        result = self._running_loop().submit(probe, needle)
        return result.probe, result.needle

    def targets(self) -> tuple[Pose, Pose]:
        pipeline = self._running_loop().pipeline
        return pipeline.probe_queue.goal, pipeline.needle_queue.goal

    def hold(self) -> None:
        """Submit nothing: the control loop keeps streaming the pipeline's targets. Raises
        the loop's error if it stopped (the arms are then already stopped)."""
        self._running_loop().check_running()

    def calibrate(self) -> BaseToBaseCalibration:
        """Guided hand-eye calibration against the shared chessboard (see module doc)."""
        c = self.config
        if self.loop is not None:  # the operator hand-guides the arms: stop streaming
            self.loop.stop()
            self.loop = None
        target = ChessboardTarget(tuple(c.board_inner_corners), c.board_square_m)
        views = {}
        for arm, camera_name in WRIST_CAMERAS.items():
            if camera_name not in self.cameras:
                raise ValueError(f"calibration needs a wrist camera named {camera_name!r}")
            if len(c.wrist_intrinsics.get(camera_name, ())) != 4:
                raise ValueError(
                    f"calibration needs --robot.franka.wrist_intrinsics with fx fy cx cy (px) of "
                    f"{camera_name!r}, got {c.wrist_intrinsics}"
                )
            fx, fy, cx, cy = c.wrist_intrinsics[camera_name]
            camera_matrix = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
            flanges, observations, rejected = [], [], []
            for view in range(c.calibration_views):
                self._prompt(
                    f"[{arm} arm] view {view + 1}/{c.calibration_views}: move the arm so "
                    f"{camera_name} sees the whole board from a new angle, then press Enter"
                )
                flange = pose_to_transform(*self.arms[arm].read_state().flange)
                seen = observe_board(self.cameras[camera_name].read(), target, camera_matrix)
                if seen is None:
                    rejected.append(f"view {view}: board not found")
                    logger.warning("%s view %d: board not found, skipped", arm, view)
                    continue
                flanges.append(flange)
                observations.append(seen)
            views[arm] = BoardViews(
                tuple(flanges),
                tuple(observations),
                target.object_points,
                camera_matrix,
                c.calibration_views,
                tuple(rejected),
            )
        return calibrate_from_views(views)
