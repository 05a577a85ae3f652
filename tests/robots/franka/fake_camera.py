"""A LeRobot camera for tests: daiss-fault-eval's still-frames camera with a switch that
makes it fail.

Registered as camera type ``daiss_test_frames`` only when a test imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from lerobot.cameras.configs import CameraConfig

from lerobot_daiss.evaluation.faults.franky_sim import StillFramesCamera, StillFramesCameraConfig


@CameraConfig.register_subclass("daiss_test_frames")
@dataclass
class FrameSourceCameraConfig(StillFramesCameraConfig):
    """Frames of one grey level (``grey``; 0: a dark, uncoupled ultrasound image)."""


class FrameSourceCamera(StillFramesCamera):
    failing: ClassVar[set[str]] = set()
    """Grey levels (as str) of the cameras that currently fail to read."""

    def read(self) -> np.ndarray:
        if str(self.config.grey) in self.failing:
            raise TimeoutError(f"camera {self.config.grey} stopped delivering frames")
        return super().read()
