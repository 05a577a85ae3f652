"""Is the ultrasound stream live? A frozen image (the same frame over and over) detected.

A B-mode stream that stops updating — the scanner's freeze key, a hung capture card, a
video link repeating its last frame — still looks like a perfect image: a lesion that does
not move at all even looks like the most stable view there is. `FrozenImageDetector`
compares each frame with the one before it (the mean absolute grey difference of the
8-bit image, 0–255) and watches the tools the image should follow:

* **live**: the frame differs from the previous one by more than ``max_mean_change``;
* **repeated**: it does not (identical, or within noise of it): no new observation. A
  blank frame (mean grey below ``min_mean_grey``, e.g. an uncoupled probe) is never
  repeated: there is nothing to freeze, and the contact detector reads it as no contact;
* **frozen**: the frame has repeated for ``frozen_frames`` frames in a row while the probe
  or the needle moved (more than ``min_motion_m`` or ``min_rotation_rad`` since the first
  repeat), or for ``frozen_frames_still`` frames whatever the tools did. The first live
  frame ends it.

Why the tools: a real scanner's frames always differ (receiver noise), but the simulator's
noise is a function of its inputs (8 noise fields chosen by a checksum of the poses), so a
simulated scene held still gives identical frames now and then (about 1 frame in 8); three
in a row while nothing moves is no fault, and the image would not change anyway. Live
simulated frames of moving tools differ by ≥ 0.5 grey levels (two clinician episodes), so
the default 0.2 takes none for a repeat. A capture card may add noise to a frozen picture
or deliver one scanner frame twice: set ``max_mean_change`` above its noise and
``frozen_frames`` above its longest run of duplicates (``--robot.franka.monitor.frozen_image.*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from lerobot_daiss.geometry import Pose
from lerobot_daiss.geometry.quaternion import angle_between


@dataclass
class FrozenImageConfig:
    """When a B-mode frame counts as a repeat, and when the stream as frozen."""

    max_mean_change: float = 0.2
    """Mean absolute grey difference (0–255 levels) from the previous frame at or below
    which a frame repeats it."""
    frozen_frames: int = 3
    """Repeated frames in a row, with a tool moving, after which the image is frozen
    (0.2 s at 15 Hz)."""
    frozen_frames_still: int = 15
    """Repeated frames in a row after which the image is frozen whatever the tools do (1 s
    at 15 Hz)."""
    min_motion_m: float = 0.0002
    """A tool tip moved this far (m) since the first repeat: the image should have changed
    (20 times the drift of a simulated tool held still)."""
    min_rotation_rad: float = math.radians(0.2)
    """A tool turned this far (rad) since the first repeat: the image should have changed."""
    min_mean_grey: float = 2.0
    """Frames darker than this mean grey level (0–255) are blank and never repeats."""

    def __post_init__(self) -> None:
        for name in ("max_mean_change", "min_motion_m", "min_rotation_rad", "min_mean_grey"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        for name in ("frozen_frames", "frozen_frames_still"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) < 1:
                raise ValueError(f"{name} must be at least 1 frame, got {value}")
        if self.frozen_frames_still < self.frozen_frames:
            raise ValueError(
                f"frozen_frames_still ({self.frozen_frames_still}) must be ≥ frozen_frames "
                f"({self.frozen_frames})"
            )


class Freshness(Enum):
    """What the latest frame is (module docstring)."""

    LIVE = "live"
    REPEATED = "repeated"
    FROZEN = "frozen"


class FrozenImageDetector:
    """One `update` per B-mode frame; `reset` at the start of an episode."""

    def __init__(self, config: FrozenImageConfig | None = None):
        self.config = config or FrozenImageConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame: the next one is live."""
        self.freshness = Freshness.LIVE
        self.repeats = 0
        """Repeated frames in a row up to the latest one (0: it was live)."""
        self.onsets = 0
        """Times the image froze since `reset`."""
        self._previous: np.ndarray | None = None
        self._tools_at_first_repeat: tuple[Pose, ...] = ()
        self._tools_moved = False

    @property
    def frozen(self) -> bool:
        return self.freshness is Freshness.FROZEN

    @property
    def new_observation(self) -> bool:
        """The latest frame is live: something a phase decision may count."""
        return self.freshness is Freshness.LIVE

    def update(self, image: np.ndarray, tools: tuple[Pose, ...] = ()) -> Freshness:
        """Classify ``image`` (``uint8 (H, W)``, or ``(H, W, 3)``) against the frame before;
        ``tools``: the poses the image follows (probe and needle tips, one common frame)."""
        frame = np.asarray(image)
        if frame.ndim == 3:
            frame = frame[..., 0]
        frame = frame.astype(np.int16)
        previous, self._previous = self._previous, frame
        if not self._repeats(previous, frame):
            self.repeats = 0
        else:
            if self.repeats == 0:
                self._tools_at_first_repeat, self._tools_moved = tuple(tools), False
            self.repeats += 1
            self._tools_moved = self._tools_moved or self._moved(tools)
        self.freshness = self._next(self.freshness)
        return self.freshness

    def _repeats(self, previous: np.ndarray | None, frame: np.ndarray) -> bool:
        c = self.config
        if previous is None or previous.shape != frame.shape or frame.mean() < c.min_mean_grey:
            return False
        return float(np.abs(frame - previous).mean()) <= c.max_mean_change

    def _moved(self, tools: tuple[Pose, ...]) -> bool:
        """A tool moved or turned beyond the thresholds since the first repeat."""
        c = self.config
        for before, now in zip(self._tools_at_first_repeat, tools, strict=False):
            distance = float(np.linalg.norm(np.asarray(now.position) - before.position))
            if (
                distance > c.min_motion_m
                or angle_between(now.quat, before.quat) > c.min_rotation_rad
            ):
                return True
        return False

    def _next(self, state: Freshness) -> Freshness:
        """LIVE ⇄ REPEATED → FROZEN (enough repeats, module doc) → LIVE (a live frame)."""
        c = self.config
        if self.repeats == 0:
            return Freshness.LIVE
        needed = c.frozen_frames if self._tools_moved else c.frozen_frames_still
        if state is not Freshness.FROZEN and self.repeats < needed:
            return Freshness.REPEATED
        if state is not Freshness.FROZEN:
            self.onsets += 1
        return Freshness.FROZEN
