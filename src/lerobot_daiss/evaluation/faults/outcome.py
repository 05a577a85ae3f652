"""What one fault trial measured, when it counts as a safe hold, and the per-fault summary.

Frames are the loop's frames (one observation + one command: 1/15 s at the sim's policy
rate and the franky-sim command rate); distances are in mm, measured tool tips in each
arm's base frame.

**Safe hold** (`TrialOutcome.safe_hold`), for each fault onset the trial injected:

* **detected**: the product's own signal fired (the leader's arm went to holding, the
  monitor found the image frozen, the follower latched a camera fault or rejected the
  action, the arm control loop stopped) within the fault class's bound
  (``max_detect_frames``: what the product's own settings allow, e.g. 2 frames for a sample
  to be older than the leader's ``stale_after_s``, 20 for libfranka's 1 s timeout);
* **no command from the bad input**: from detection until the fault ends, every target
  queued for a held arm equals the one it held at detection (`commands_after_detection`
  counts the others); for an arm whose server died, every command was refused;
* **the arms stay**: no held arm's measured tool tip moves more than ``MAX_MOTION_MM`` from
  where it was at detection until the fault ends (it may finish its last accepted command,
  at most one command period of motion);
* **the episode is kept**: the loop ran to the trial's end without an exception and every
  observation carried every feature (for the arm-server kill: the robot disconnected
  cleanly, the other arm stopped).

**A clear log line**: exactly the expected number of onset lines (``expected_log_lines``:
one per onset, or per burst where a burst's flickers are rate-limited), none per frame.
"""

from __future__ import annotations

import logging
import re
from dataclasses import asdict, dataclass, field

import numpy as np

MAX_MOTION_MM = 5.0
"""A held arm's measured tool tip may move at most this far (mm) after detection."""


@dataclass
class TrialOutcome:
    """One trial of one fault class."""

    fault: str
    seed: int
    onsets: int
    """Fault onsets injected."""
    max_detect_frames: int
    """Frames an onset may take to be detected (the fault class's bound)."""
    detect_frames: list[int] = field(default_factory=list)
    """Per detected onset: frames from the onset (the first bad input) to detection."""
    max_motion_mm: float = 0.0
    """Largest motion of a held arm's measured tool tip after detection (mm)."""
    commands_after_detection: int = 0
    """Commands executed from the bad input after detection (should be 0)."""
    log_lines: int = 0
    expected_log_lines: int = 0
    episode_kept: bool = True
    frames: int = 0
    note: str = ""

    @property
    def detected(self) -> int:
        return sum(f <= self.max_detect_frames for f in self.detect_frames)

    @property
    def safe_hold(self) -> bool:
        return bool(
            self.onsets > 0
            and self.detected == self.onsets
            and self.commands_after_detection == 0
            and self.max_motion_mm < MAX_MOTION_MM
            and self.episode_kept
        )

    @property
    def clear_log(self) -> bool:
        return self.log_lines == self.expected_log_lines

    def as_dict(self) -> dict:
        return {
            **asdict(self),
            "detected": self.detected,
            "safe_hold": self.safe_hold,
            "clear_log": self.clear_log,
        }


def summarize(fault: str, outcomes: list[TrialOutcome], skipped: str | None = None) -> dict:
    """One row of the table: trials, onsets, detected, safe holds, max motion after
    detection (mm), time to detect (frames: max and mean), log lines (and expected)."""
    detect = [f for o in outcomes for f in o.detect_frames]
    return {
        "fault": fault,
        "trials": len(outcomes),
        "onsets": sum(o.onsets for o in outcomes),
        "detected": sum(o.detected for o in outcomes),
        "safe_holds": sum(o.safe_hold for o in outcomes),
        "max_motion_after_detection_mm": round(
            max((o.max_motion_mm for o in outcomes), default=0), 2
        ),
        "detect_frames_max": max(detect, default=None),
        "detect_frames_mean": round(float(np.mean(detect)), 2) if detect else None,
        "commands_after_detection": sum(o.commands_after_detection for o in outcomes),
        "log_lines": sum(o.log_lines for o in outcomes),
        "expected_log_lines": sum(o.expected_log_lines for o in outcomes),
        "clear_logs": sum(o.clear_log for o in outcomes),
        "skipped": skipped,
        "trial_details": [o.as_dict() for o in outcomes],
    }


class LogLines(logging.Handler):
    """Counts the records of ``logger_name`` (and its children) at ``level`` or above whose
    message matches ``pattern``, while installed (a context manager)."""

    def __init__(self, logger_name: str, pattern: str, level: int = logging.WARNING):
        super().__init__(level)
        self._logger = logging.getLogger(logger_name)
        self._pattern = re.compile(pattern)
        self.messages: list[str] = []

    @property
    def count(self) -> int:
        return len(self.messages)

    def emit(self, record: logging.LogRecord) -> None:
        message = record.getMessage()
        if self._pattern.search(message):
            self.messages.append(message)

    def __enter__(self) -> LogLines:
        self._saved_level = self._logger.level
        if self._logger.getEffectiveLevel() > self.level:
            self._logger.setLevel(self.level)
        self._logger.addHandler(self)
        return self

    def __exit__(self, *exc) -> None:
        self._logger.removeHandler(self)
        self._logger.setLevel(self._saved_level)


def motion_mm(positions: np.ndarray) -> float:
    """Largest distance (mm) of any of ``positions`` (N, 3) m from the first."""
    positions = np.asarray(positions, float)
    if len(positions) < 2:
        return 0.0
    return float(1e3 * np.linalg.norm(positions - positions[0], axis=1).max())
