"""Configuration of the DAISS leader: two optically tracked tools, probe and needle.

``--teleop.type=daiss_leader`` with ``--teleop.backend=`` ``ndi`` (a Polaris over serial,
one ROM file per tool), ``sim`` (the scripted clinician holding the tools in front of an
emulated tracker) or ``replay`` (a tracker log written with ``--teleop.log_path``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

BACKENDS = ("ndi", "sim", "replay")
TOOL_NAMES = ("probe", "needle")
"""Leader tools, in the order of the follower arms they drive."""

IDENTITY_ROTATION = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


@TeleoperatorConfig.register_subclass("daiss_leader")
@dataclass
class DaissLeaderConfig(TeleoperatorConfig):
    backend: str = "sim"
    """``ndi``, ``sim`` or ``replay``."""

    # -- ndi -----------------------------------------------------------------------------
    serial_port: str = ""
    """NDI: the tracker's serial port, e.g. ``/dev/ttyUSB0``."""
    rom_files: list[str] = field(default_factory=list)
    """NDI: the probe tool's ROM file, then the needle tool's."""
    silence_timeout_s: float = 0.5
    """NDI: without a new frame for this long (s) the tracker counts as silent."""

    # -- replay --------------------------------------------------------------------------
    replay_path: str = ""
    """Replay: the tracker log to play back."""

    # -- sim -----------------------------------------------------------------------------
    seed: int = 0
    """Sim: seed of the clinician's variation (speed, tremor, hesitation) in episode 0; each
    episode adds one."""
    tracker: SimulatedTrackerConfig = field(default_factory=SimulatedTrackerConfig)
    """Sim: the emulated tracker's rate, jitter, latency and dropouts."""

    # -- all backends ------------------------------------------------------------------------
    follower_id: str | None = None
    """Id of the `daiss_follower` this leader drives (None: the only one connected)."""
    dock_still_s: float = 0.5
    """A tool that rests this long (s) within ``dock_tolerance_m`` is docked: its pose
    and the follower's become the zero-reference of the mapping."""
    dock_tolerance_m: float = 0.002
    stale_after_s: float = 0.1
    """A tool sample older than this (s), or a missing tool, holds its arm; when the tool is
    seen again the mapping re-engages on the held target (clutch, no jump)."""
    scale: float = 1.0
    """Motion scale from leader to follower displacement."""
    probe_tracker_to_base: list[float] = field(default_factory=lambda: list(IDENTITY_ROTATION))
    """Rotation of tracker axes into the FR3 base frame, 9 numbers row-major (identity:
    the leader stand is aligned with the robot, as in the paper)."""
    needle_tracker_to_base: list[float] = field(default_factory=lambda: list(IDENTITY_ROTATION))
    """Rotation of tracker axes into the Panda base frame, 9 numbers row-major."""
    log_path: str | None = None
    """Write every new tracker frame to this JSON-lines file (replayable)."""

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.backend == "ndi":
            if not self.serial_port:
                raise ValueError("backend=ndi needs --teleop.serial_port (e.g. /dev/ttyUSB0)")
            if len(self.rom_files) != len(TOOL_NAMES):
                raise ValueError(
                    f"backend=ndi needs one ROM file per tool {TOOL_NAMES}, got {self.rom_files}"
                )
        if self.backend == "replay" and not self.replay_path:
            raise ValueError("backend=replay needs --teleop.replay_path (a tracker log)")
        for name in ("dock_still_s", "dock_tolerance_m", "stale_after_s", "silence_timeout_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"scale must be a positive number, got {self.scale}")
        if tuple(self.tracker.tool_names) != TOOL_NAMES:
            raise ValueError(f"tracker.tool_names must be {TOOL_NAMES}")
        for name in ("probe_tracker_to_base", "needle_tracker_to_base"):
            self.rotation(name)

    def rotation(self, name: str) -> np.ndarray:
        """``probe_tracker_to_base`` or ``needle_tracker_to_base`` as a checked 3×3."""
        rot = np.asarray(getattr(self, name), dtype=float)
        if rot.size != 9:
            raise ValueError(f"{name} must have 9 numbers (3×3 row-major), got {rot.size}")
        rot = rot.reshape(3, 3)
        if not (np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) and np.linalg.det(rot) > 0):
            raise ValueError(f"{name} must be a rotation matrix, got\n{rot}")
        return rot
