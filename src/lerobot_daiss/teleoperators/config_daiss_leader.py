"""Configuration of the DAISS leader: two optically tracked tools, probe and needle.

``--teleop.type=daiss_leader`` with ``--teleop.backend=`` ``ndi`` (a Polaris over serial,
one ROM file per tool: ``--teleop.ndi.*``), ``sim`` (the scripted clinician holding the
tools in front of an emulated tracker: ``--teleop.sim.*``) or ``replay`` (a tracker log
written with ``--teleop.log_path``: ``--teleop.replay.*``). A setting of the backend not
selected is an error, not silently ignored. Importing this module does not import MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_daiss.geometry import check_rotation
from lerobot_daiss.robots.backend_sections import check_unselected
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

BACKENDS = ("ndi", "sim", "replay")
TOOL_NAMES = ("probe", "needle")
"""Leader tools, in the order of the follower arms they drive."""

IDENTITY_ROTATION = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


def _check_positive(name: str, value: float) -> None:
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value}")


@dataclass
class NDILeaderConfig:
    """The ``ndi`` backend: a Polaris over serial (``--teleop.ndi.*``)."""

    serial_port: str = ""
    """The tracker's serial port, e.g. ``/dev/ttyUSB0``."""
    rom_files: list[str] = field(default_factory=list)
    """The probe tool's ROM file, then the needle tool's."""
    silence_timeout_s: float = 0.5
    """Without a new frame for this long (s) the tracker counts as silent."""

    def __post_init__(self):
        _check_positive("silence_timeout_s", self.silence_timeout_s)

    def check_complete(self) -> None:
        """ValueError unless the port and one ROM file per tool are set."""
        if not self.serial_port:
            raise ValueError("backend=ndi needs --teleop.ndi.serial_port (e.g. /dev/ttyUSB0)")
        if len(self.rom_files) != len(TOOL_NAMES):
            raise ValueError(
                f"backend=ndi needs one ROM file per tool {TOOL_NAMES} in "
                f"--teleop.ndi.rom_files, got {self.rom_files}"
            )


@dataclass
class SimLeaderConfig:
    """The ``sim`` backend: the scripted clinician and the emulated tracker
    (``--teleop.sim.*``)."""

    seed: int = 0
    """Seed of the clinician's variation (speed, tremor, hesitation) in episode 0; each
    episode adds one."""
    tracker: SimulatedTrackerConfig = field(default_factory=SimulatedTrackerConfig)
    """The emulated tracker's rate, jitter, latency and dropouts."""

    def __post_init__(self):
        if tuple(self.tracker.tool_names) != TOOL_NAMES:
            raise ValueError(f"tracker.tool_names must be {TOOL_NAMES}")


@dataclass
class ReplayLeaderConfig:
    """The ``replay`` backend (``--teleop.replay.*``)."""

    path: str = ""
    """The tracker log to play back."""

    def check_complete(self) -> None:
        """ValueError unless a log is named."""
        if not self.path:
            raise ValueError("backend=replay needs --teleop.replay.path (a tracker log)")


@TeleoperatorConfig.register_subclass("daiss_leader")
@dataclass
class DaissLeaderConfig(TeleoperatorConfig):
    backend: str = "sim"
    """``ndi``, ``sim`` or ``replay``."""
    ndi: NDILeaderConfig = field(default_factory=NDILeaderConfig)
    sim: SimLeaderConfig = field(default_factory=SimLeaderConfig)
    replay: ReplayLeaderConfig = field(default_factory=ReplayLeaderConfig)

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
        sections = {"ndi": self.ndi, "sim": self.sim, "replay": self.replay}
        check_unselected("teleop", self.backend, sections)
        if self.backend == "ndi":
            self.ndi.check_complete()
        if self.backend == "replay":
            self.replay.check_complete()
        for name in ("dock_still_s", "dock_tolerance_m", "stale_after_s", "scale"):
            _check_positive(name, getattr(self, name))
        for name in ("probe_tracker_to_base", "needle_tracker_to_base"):
            self.rotation(name)

    def rotation(self, name: str) -> np.ndarray:
        """``probe_tracker_to_base`` or ``needle_tracker_to_base`` as a checked 3×3."""
        rot = np.asarray(getattr(self, name), dtype=float)
        if rot.size != 9:
            raise ValueError(f"{name} must have 9 numbers (3×3 row-major), got {rot.size}")
        return check_rotation(rot.reshape(3, 3), name)
