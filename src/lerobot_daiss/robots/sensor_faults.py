"""The follower's holds for sensor faults, each announced by one log line per onset.

`SensorFaults.observe` reads every `FollowerFrame`; `DaissFollower.send_action` asks it what
to refuse. Two faults, each a small state machine:

* **camera lost** (``frame.sensor_error``: a camera failed to deliver; the backend repeats
  its last image): OK → LOST. Both arms hold their last targets and every command is
  refused until the next episode starts (``frame.episode_start`` changes; on hardware, a
  new connection): nothing resumes by itself while nobody has looked at the cause. The
  frames keep coming, so LeRobot's loop and the recording carry on to the end of the
  episode instead of a traceback that would discard it.
* **ultrasound frozen** (``frame.image_frozen``, `perception.frozen_image`): LIVE → FROZEN →
  LIVE. While it lasts the needle arm holds its last target (no needle motion guided by
  an image that no longer shows it); the probe arm follows commands, e.g. to bring the
  image back. The first live frame ends it.

One WARNING/ERROR line per onset with the running count; the end of a frozen image one
INFO line. Nothing is logged per frame.
"""

from __future__ import annotations

import logging
from enum import Enum

from lerobot_daiss import features
from lerobot_daiss.phases import Phase
from lerobot_daiss.robots.follower_backend import FollowerFrame

_PHASE_INDEX = features.state_names().index("phase")


class CameraState(Enum):
    OK = "ok"
    LOST = "lost"
    """A camera failed this episode: both arms hold until the next episode."""


class UltrasoundState(Enum):
    LIVE = "live"
    FROZEN = "frozen"
    """The image repeats itself: the needle arm holds."""


class SensorFaults:
    """What the follower refuses because of a sensor, and the counts of each fault."""

    def __init__(self, logger: logging.Logger, source: str):
        self._logger = logger
        self._source = source
        self.camera = CameraState.OK
        self.ultrasound = UltrasoundState.LIVE
        self.camera_faults = 0
        """Camera-loss onsets since the follower was made."""
        self.frozen_images = 0
        """Frozen-ultrasound onsets since the follower was made."""
        self.refused_commands = 0
        """Commands not executed (both arms held) because a camera was lost."""
        self._episode_start: int | None = None
        self._frozen_since_frame = 0
        self._frames = 0

    @property
    def holds_both(self) -> bool:
        """Both arms hold: a camera was lost this episode."""
        return self.camera is CameraState.LOST

    @property
    def holds_needle(self) -> bool:
        """The needle arm holds: the ultrasound image is frozen."""
        return self.ultrasound is UltrasoundState.FROZEN

    def observe(self, frame: FollowerFrame) -> None:
        """Advance both state machines on one observation."""
        self._frames += 1
        if frame.episode_start != self._episode_start:
            self._episode_start = frame.episode_start
            self.camera = CameraState.OK
        self._observe_camera(frame)
        self._observe_ultrasound(frame)

    def clear(self) -> None:
        """A new connection: both holds released (the counts stay)."""
        self.camera = CameraState.OK
        self.ultrasound = UltrasoundState.LIVE
        self._episode_start = None

    def refuse(self) -> None:
        """Count one command not executed because a camera is lost."""
        self.refused_commands += 1

    def _observe_camera(self, frame: FollowerFrame) -> None:
        if frame.sensor_error is None or self.camera is CameraState.LOST:
            return
        self.camera = CameraState.LOST
        self.camera_faults += 1
        self._logger.error(
            "%s: camera fault #%d in episode %d: %s. Both arms hold their last targets and "
            "every command is refused until the next episode; the episode goes on (its frames "
            "are kept, the failed camera's last image repeated): end it, then check the camera",
            self._source,
            self.camera_faults,
            frame.episode,
            frame.sensor_error,
        )

    def _observe_ultrasound(self, frame: FollowerFrame) -> None:
        if frame.image_frozen and self.ultrasound is UltrasoundState.LIVE:
            self.ultrasound = UltrasoundState.FROZEN
            self.frozen_images += 1
            self._frozen_since_frame = self._frames
            phase = Phase(int(frame.state[_PHASE_INDEX]))
            self._logger.warning(
                "%s: ultrasound image frozen (#%d): the image repeats its last frames; the "
                "phase holds at %d (%s) and the needle arm holds its last target until the "
                "image changes",
                self._source,
                self.frozen_images,
                int(phase),
                phase.name,
            )
        elif not frame.image_frozen and self.ultrasound is UltrasoundState.FROZEN:
            self.ultrasound = UltrasoundState.LIVE
            self._logger.info(
                "%s: ultrasound image live again after %d frozen frames: the needle arm "
                "follows commands again",
                self._source,
                self._frames - self._frozen_since_frame,
            )
