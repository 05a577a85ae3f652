"""A LeRobot camera for tests: frames from a function, and a switch that makes it fail.

Registered as camera type ``daiss_test_frames`` only when a test imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from lerobot.cameras.camera import Camera
from lerobot.cameras.configs import CameraConfig


@CameraConfig.register_subclass("daiss_test_frames")
@dataclass
class FrameSourceCameraConfig(CameraConfig):
    pattern: int = 0
    """Grey level of the frames (0: a dark, uncoupled ultrasound image)."""


class FrameSourceCamera(Camera):
    failing: ClassVar[set[str]] = set()
    """Names (``pattern`` values as str) of cameras that currently fail to read."""

    def __init__(self, config: FrameSourceCameraConfig):
        super().__init__(config)
        self.config = config
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    @staticmethod
    def find_cameras() -> list[dict]:
        return []

    def connect(self, warmup: bool = True) -> None:
        self._connected = True

    def read(self) -> np.ndarray:
        if str(self.config.pattern) in self.failing:
            raise TimeoutError(f"camera {self.config.pattern} stopped delivering frames")
        return np.full((self.height, self.width, 3), self.config.pattern, np.uint8)

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self.read()

    def disconnect(self) -> None:
        self._connected = False
