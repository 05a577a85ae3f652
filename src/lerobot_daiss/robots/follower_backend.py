"""The interface between `DaissFollower` (LeRobot's Robot API) and what moves the arms.

Two implementations: `SimFollowerBackend` (the MuJoCo system) and
`FrankaFollowerBackend` (the real FR3 and Panda with LeRobot cameras). Both run the same
command path (workspace clamp → target queue → collision gate) and the same
`ProcedureMonitor`, so their observations and actions mean the same thing.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np

from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.geometry import Pose


class FollowerFrame(NamedTuple):
    """One observation of the follower."""

    images: dict[str, np.ndarray]
    """``uint8 (H, W, 3)`` by camera name."""
    state: np.ndarray
    """``observation.state`` in `features.state_names` order."""
    probe: Pose
    """Measured probe tool tip (FR3 base)."""
    needle: Pose
    """Measured needle tool tip (Panda base)."""
    episode: int
    """Index of the current episode (sim: one procedure on seed ``robot.sim.seed + episode``;
    always 0 on hardware)."""
    time_s: float
    """Simulated time (sim) or host ``time.monotonic()`` (hardware), s."""
    detail: Any = None
    """Backend-specific: the sim's full `Observation`."""
    episode_start: int = 0
    """Episode starts since connect, a restarted episode's too: changes whenever a new
    procedure begins (always 0 on hardware)."""
    image_frozen: bool = False
    """The procedure monitor found the ultrasound image frozen (`perception.frozen_image`):
    the follower holds the needle arm while it lasts."""
    sensor_error: str | None = None
    """Why this frame is degraded: a camera failed to deliver (its last image stands in;
    the state is measured, phase and plan are the monitor's last). The follower then holds
    both arms until the next episode."""


class FollowerBackend(ABC):
    """Both arms, their cameras and the command path of one follower."""

    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    @property
    @abstractmethod
    def camera_shapes(self) -> dict[str, tuple[int, int, int]]:
        """``(H, W, 3)`` of every camera, by name."""

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def disconnect(self) -> None: ...

    @abstractmethod
    def observe(self) -> FollowerFrame: ...

    @abstractmethod
    def send(self, probe: Pose, needle: Pose) -> tuple[Pose, Pose]:
        """Queue both targets (each in its arm's base frame) through the command path and
        return the targets actually queued (after the workspace clamp). A rejected command
        (NaN, zero quaternion) raises ValueError and leaves the arms on their last targets.
        """

    @abstractmethod
    def targets(self) -> tuple[Pose, Pose]:
        """The targets the arms are heading to or holding."""

    @abstractmethod
    def hold(self) -> None:
        """The follower's safety hold, in place of a command: no new targets, so both arms
        keep heading to, then hold, their last accepted `targets`, with the collision gate
        still holding an arm on its last safe target."""

    @abstractmethod
    def calibrate(self) -> BaseToBaseCalibration:
        """Run the hand-eye + base-to-base calibration and return its result."""

    @abstractmethod
    def use_calibration(self, calibration: BaseToBaseCalibration) -> None:
        """Gate and observe with this ``fr3_T_panda`` from now on."""
