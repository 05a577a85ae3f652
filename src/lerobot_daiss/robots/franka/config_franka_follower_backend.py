"""Settings of the follower's ``franka`` backend (``--robot.franka.*``); no MuJoCo, no drivers.

The real arms (``--robot.franka.probe_arm.ip=…``, ``--robot.franka.needle_arm.ip=…``),
LeRobot cameras (``--robot.franka.cameras=…``, one of them named ``ultrasound``: the
ultrasound machine's video through a capture card), the command path, the procedure monitor
and the guided hand-eye calibration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig

from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.procedure_monitor import MonitorConfig
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig


@dataclass
class FrankaFollowerConfig:
    """The FR3 + probe, the Panda + needle and their cameras (SI units, FR3 base frame)."""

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
    """Speed caps, workspace box and collision capsules of the real arms. The tool capsules
    default to the simulated tools' dimensions (``probe_tool``: the probe head,
    ``needle_tool``: a 12 cm shaft of radius 0.6 mm): measure the real probe and needle and
    set them (``--robot.franka.command_path.probe_tool=…``), each row
    ``x0 y0 z0 x1 y1 z1 radius`` in m, tool-tip frame."""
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
    """Calibration: board views per arm (hand-eye needs rotation between views)."""
    board_inner_corners: list[int] = field(default_factory=lambda: [8, 5])
    """Calibration: the chessboard's inner corners (columns, rows); columns + rows must be
    odd, so that every view numbers the corners from the same board corner."""
    board_square_m: float = 0.025
    """Calibration: the chessboard's square size (m)."""
    wrist_intrinsics: dict[str, list[float]] = field(default_factory=dict)
    """Calibration: ``fx fy cx cy`` (px) of ``probe_wrist`` and ``needle_wrist`` at their
    configured resolution (e.g. from the RealSense factory calibration)."""

    def __post_init__(self):
        if not (self.control_rate_hz > 0 and self.command_rate_hz > 0):
            raise ValueError("control_rate_hz and command_rate_hz must be positive")
        if self.control_rate_hz < self.command_rate_hz:
            raise ValueError(
                f"control_rate_hz ({self.control_rate_hz}) must be ≥ command_rate_hz "
                f"({self.command_rate_hz})"
            )
        if len(self.prior_target) != 3:
            raise ValueError(f"prior_target must be x y z (m), got {self.prior_target}")
        for name, camera in self.cameras.items():
            for attr in ("width", "height", "fps"):
                if getattr(camera, attr) is None:
                    raise ValueError(f"camera {name!r} needs its {attr} (--robot.franka.cameras)")

    def check_complete(self) -> None:
        """ValueError unless both arms and the ultrasound camera are configured (the backend
        is selected; the defaults leave them unset)."""
        for name, arm, model in (
            ("probe_arm", self.probe_arm, "fr3"),
            ("needle_arm", self.needle_arm, "panda"),
        ):
            if arm is None:
                raise ValueError(
                    f"backend=franka needs --robot.franka.{name}.ip "
                    f"(and --robot.franka.{name}.model={model})"
                )
        if "ultrasound" not in self.cameras:
            raise ValueError(
                "backend=franka needs a camera named 'ultrasound' (the ultrasound video, e.g. "
                f"an OpenCV capture card) in --robot.franka.cameras; got {list(self.cameras)}"
            )
