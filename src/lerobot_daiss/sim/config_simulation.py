"""Settings of the simulated DAISS system; importing this module does not import MuJoCo.

`SimulationConfig` is the one definition of the simulation's rates, image sizes and
episode length: the Robot's ``sim`` backend (``--robot.sim.simulation.*``), the gym env and
``--env.type=daiss`` all build theirs from it. The command path (speed caps, workspace,
collision capsules) and the procedure monitor (phase tracker, planner, ultrasound
detector) are nested configs of their own, shared with the real arms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.procedure_monitor import MonitorConfig

MAX_SEED = 2**32 - 1

EPISODE_S = 45.0
"""Longest simulated procedure (s): ample for the scripted clinician (≈ 30 s)."""


def check_seed(seed) -> int:
    """A seed usable by NumPy and MuJoCo-side randomisation; ValueError otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    if not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {seed}")
    return int(seed)


@dataclass
class SimulationConfig:
    """Rates, image sizes and sensing of the simulated system (SI units)."""

    policy_rate_hz: float = 15.0
    control_rate_hz: float = 60.0
    """Rate of the target queue and the IK; a multiple of the policy rate."""
    episode_s: float = EPISODE_S
    """Longest episode (s) of the gym env and of the evaluations."""
    camera_height: int = 96
    camera_width: int = 128
    """Size (px) of the two wrist cameras and the overhead camera."""
    ultrasound_height: int = 128
    ultrasound_width: int = 128
    contact_force_n: float = 0.3
    """Probe force on the gel (N) from which the ultrasound is acoustically coupled."""
    prior_error_m: tuple[float, float] = (0.003, 0.006)
    """Range of the pre-operative target estimate's error (m): a random direction."""
    command_path: CommandPathConfig = field(default_factory=CommandPathConfig)
    """Speed caps, workspace box and collision capsules of the simulated arms: the arm
    cylinders and the tools' capsules (probe head, needle shaft), whose defaults are sized
    on the simulated tools (sim_assets/fr3.xml, panda.xml)."""
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    """Phase tracker, needle planner and ultrasound detector."""

    def __post_init__(self) -> None:
        ratio = self.control_rate_hz / self.policy_rate_hz
        if not (self.policy_rate_hz > 0 and ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
            raise ValueError(
                f"control_rate_hz ({self.control_rate_hz}) must be a whole multiple of "
                f"policy_rate_hz ({self.policy_rate_hz})"
            )
        if not (np.isfinite(self.episode_s) and self.episode_s * self.policy_rate_hz >= 1):
            raise ValueError(f"episode_s must last at least one policy step, got {self.episode_s}")
        for name in ("camera_height", "camera_width", "ultrasound_height", "ultrasound_width"):
            if int(getattr(self, name)) < 16:
                raise ValueError(f"{name} must be at least 16 pixels, got {getattr(self, name)}")

    @property
    def ticks_per_step(self) -> int:
        """Control ticks per policy step."""
        return round(self.control_rate_hz / self.policy_rate_hz)

    @property
    def episode_steps(self) -> int:
        """Longest episode in policy steps (675 = 45 s at 15 Hz)."""
        return round(self.episode_s * self.policy_rate_hz)

    def image_shapes(self) -> dict[str, tuple[int, int, int]]:
        """``(H, W, 3)`` of each camera in `features.IMAGE_KEYS`, ultrasound included (the
        B-mode image is repeated on three channels like a capture card's frame)."""
        camera = (int(self.camera_height), int(self.camera_width), 3)
        ultrasound = (int(self.ultrasound_height), int(self.ultrasound_width), 3)
        return {
            name: ultrasound if name == "ultrasound" else camera for name in features.IMAGE_KEYS
        }
