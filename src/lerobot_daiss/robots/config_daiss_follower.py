"""Configuration of the DAISS follower: the FR3 with the probe and the Panda with the needle.

``--robot.type=daiss_follower --robot.backend=sim`` runs the embedded MuJoCo system;
``--robot.backend=franka`` the real arms (``--robot.probe_arm.ip=…``,
``--robot.needle_arm.ip=…``) and LeRobot cameras (``--robot.cameras=…``, one of them
named ``ultrasound``: the ultrasound machine's video through a capture card).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

from lerobot_daiss import features
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.procedure_monitor import MonitorConfig
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.sim.config_simulation import MAX_SEED, SimulationConfig

BACKENDS = ("sim", "franka")


@RobotConfig.register_subclass("daiss_follower")
@dataclass
class DaissFollowerConfig(RobotConfig):
    backend: str = "sim"
    """``sim`` (MuJoCo, no hardware) or ``franka`` (FR3 through franky, Panda through
    panda-python)."""

    # -- sim backend ------------------------------------------------------------------------
    seed: int = 0
    """Seed of the first simulated episode; each new episode takes the next seed."""
    new_episode_after_pause_s: float = 0.5
    """Sim: a pause of the command stream at least this long (s) starts a new episode with
    the next seed. ``lerobot-record`` pauses while it saves an episode, so each recorded
    episode is one procedure on a fresh phantom. 0 disables it."""
    sim: SimulationConfig = field(default_factory=SimulationConfig)
    """Sim: rates, image sizes, and the simulated command path (speed caps, workspace,
    collision cylinders)."""

    # -- franka backend -----------------------------------------------------------------------
    probe_arm: FrankaArmConfig | None = None
    """The FR3 holding the ultrasound probe (``model=fr3``)."""
    needle_arm: FrankaArmConfig | None = None
    """The Panda holding the needle (``model=panda``)."""
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    """LeRobot cameras by name; ``ultrasound`` (required) is the ultrasound video."""
    control_rate_hz: float = 250.0
    """Rate of the target queue and of the pose stream to both arms (Hz)."""
    command_rate_hz: float = 15.0
    """Rate of `send_action` calls (the record/policy fps): each command is interpolated
    over at least one such period."""
    command_path: CommandPathConfig = field(default_factory=CommandPathConfig)
    """Speed caps, workspace box and collision cylinders of the real arms."""
    prior_target: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.04])
    """Pre-operative target estimate (FR3 base frame, m), e.g. from CT registration."""
    surface_height: float = 0.07
    """Expected height of the phantom surface (FR3 base z, m)."""
    ultrasound_width_m: float = 0.040
    """Lateral width (m) the ultrasound image's columns span (the probe's aperture)."""
    ultrasound_depth_m: float = 0.060
    """Depth (m) the ultrasound image's rows span."""
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    """Phase tracker, needle planner and ultrasound detector of the real system."""
    calibration_views: int = 12
    """Franka calibration: board views per arm (hand-eye needs rotation between views)."""
    board_inner_corners: list[int] = field(default_factory=lambda: [8, 5])
    """Franka calibration: the chessboard's inner corners (columns, rows); columns + rows
    must be odd, so that every view numbers the corners from the same board corner."""
    board_square_m: float = 0.025
    """Franka calibration: the chessboard's square size (m)."""
    wrist_intrinsics: dict[str, list[float]] = field(default_factory=dict)
    """Franka calibration: ``fx fy cx cy`` (px) of ``probe_wrist`` and ``needle_wrist`` at
    their configured resolution (e.g. from the RealSense factory calibration)."""

    def __post_init__(self):
        super().__post_init__()
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if isinstance(self.seed, bool) or not 0 <= int(self.seed) <= MAX_SEED:
            raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {self.seed!r}")
        if not self.new_episode_after_pause_s >= 0:
            raise ValueError(
                f"new_episode_after_pause_s must be ≥ 0 s, got {self.new_episode_after_pause_s}"
            )
        if self.backend == "sim":
            if self.cameras:
                raise ValueError(
                    "backend=sim renders its own cameras "
                    f"{list(features.IMAGE_KEYS)}; remove --robot.cameras ({list(self.cameras)})"
                )
            return
        for name, arm, model in (
            ("probe_arm", self.probe_arm, "fr3"),
            ("needle_arm", self.needle_arm, "panda"),
        ):
            if arm is None:
                raise ValueError(
                    f"backend=franka needs --robot.{name}.ip (and --robot.{name}.model={model})"
                )
        if "ultrasound" not in self.cameras:
            raise ValueError(
                "backend=franka needs a camera named 'ultrasound' (the ultrasound video, e.g. "
                f"an OpenCV capture card); got cameras {list(self.cameras)}"
            )
        if not (self.control_rate_hz > 0 and self.command_rate_hz > 0):
            raise ValueError("control_rate_hz and command_rate_hz must be positive")
        if self.control_rate_hz < self.command_rate_hz:
            raise ValueError(
                f"control_rate_hz ({self.control_rate_hz}) must be ≥ command_rate_hz "
                f"({self.command_rate_hz})"
            )
        if len(self.prior_target) != 3:
            raise ValueError(f"prior_target must be x y z (m), got {self.prior_target}")
