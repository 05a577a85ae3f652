"""Configuration of the DAISS follower: the FR3 with the probe and the Panda with the needle.

``--robot.type=daiss_follower --robot.backend=sim`` runs the embedded MuJoCo system, set with
``--robot.sim.*`` (`SimFollowerConfig`); ``--robot.backend=franka`` the real arms and LeRobot
cameras, set with ``--robot.franka.*`` (`FrankaFollowerConfig`). A setting of the backend not
selected is an error, not silently ignored. Importing this module does not import MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_daiss.robots.backend_sections import check_unselected
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig

BACKENDS = ("sim", "franka")


@RobotConfig.register_subclass("daiss_follower")
@dataclass
class DaissFollowerConfig(RobotConfig):
    backend: str = "sim"
    """``sim`` (MuJoCo, no hardware) or ``franka`` (FR3 through franky, Panda through
    panda-python)."""
    sim: SimFollowerConfig = field(default_factory=SimFollowerConfig)
    """The ``sim`` backend: seeds, episodes and the simulated system."""
    franka: FrankaFollowerConfig = field(default_factory=FrankaFollowerConfig)
    """The ``franka`` backend: arms, cameras, command path, monitor, calibration."""

    def __post_init__(self):
        super().__post_init__()
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        check_unselected("robot", self.backend, {"sim": self.sim, "franka": self.franka})
        if self.backend == "franka":
            self.franka.check_complete()
