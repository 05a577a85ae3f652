"""Procedure phases of DAISS and the rule-based phase tracker.

The ids are a contract (docs/architecture.md, "Phases"). The tracker decides transitions
only from what a real system observes: ultrasound image features
(`lerobot_daiss.perception`), proprioception (tool-tip poses in the FR3 base frame, via the
base-to-base calibration) and the plan. It never reads simulator ground truth, so the same
code runs on hardware. Phases only move forward within an episode; each transition needs
its condition to hold for several consecutive frames, so a signal flickering at a threshold
cannot trigger it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.quaternion import to_matrix

if TYPE_CHECKING:
    from lerobot_daiss.perception import UltrasoundFeatures


class Phase(IntEnum):
    """The four phases of an ultrasound-guided needle insertion, in procedure order."""

    PROBE_POSITIONING = 0
    ANATOMICAL_SCANNING = 1
    NEEDLE_ALIGNMENT = 2
    NEEDLE_INSERTION = 3


N_PHASES = len(Phase)


class ViewCheck(NamedTuple):
    """One scanning frame's stable-view test (`PhaseTracker.last_view_check`); NaN where a
    quantity is not defined on this frame (the lesion not visible, too few frames)."""

    visible: bool
    """The lesion is detected in the image."""
    offset: float
    """|lateral offset| of its centroid from the centre line (m)."""
    speed: float
    """The probe's net speed over the view window (m/s)."""
    jitter: float
    """How far the centroid moved since the previous frame (m)."""
    stable: bool
    """All within the limits: the frame counts towards NEEDLE_ALIGNMENT."""


@dataclass
class PhaseTrackerConfig:
    """Thresholds of the transitions (SI units) and how long each must hold (frames)."""

    contact_frames: int = 3
    """0 → 1: frames in a row with the image showing coupled tissue."""
    view_frames: int = 5
    """1 → 2: frames in a row with the target in view, centred and the view stable."""
    max_target_offset: float = 0.0015
    """Target centroid's distance from the image centre line (m). The needle planner keeps
    the entry ``entry_clearance`` from the target's line, so a target this far off centre
    towards the needle's side brings the entry this much closer to the probe housing."""
    max_probe_speed: float = 0.004
    """Probe tool-tip speed (m/s) below which the view counts as stable: its net speed over
    the last ``view_frames`` frames (start to end displacement over the time between), so
    the tracker's and the arm's frame-to-frame jitter (0.1–0.3 mm a frame, 2–5 mm/s as a
    one-frame difference at 15 Hz) averages out while a probe still sweeping does not."""
    max_target_jitter: float = 0.0015
    """Target centroid motion between frames (m) below which the view counts as stable."""
    alignment_frames: int = 3
    """2 → 3: frames in a row with the needle converged on the plan."""
    max_entry_distance: float = 0.004
    """Needle tip's distance from the planned entry point (m)."""
    max_plane_distance: float = 0.002
    """Needle tip's distance from the imaging plane (m)."""
    max_plane_angle: float = np.deg2rad(4.0)
    """Angle between the needle axis and the imaging plane (rad)."""

    def __post_init__(self) -> None:
        for name in ("contact_frames", "view_frames", "alignment_frames"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1 frame, got {getattr(self, name)}")
        for name in (
            "max_target_offset",
            "max_probe_speed",
            "max_target_jitter",
            "max_entry_distance",
            "max_plane_distance",
            "max_plane_angle",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value}")


class PhaseTracker:
    """Forward-only phase decisions from observations, one `update` per frame."""

    def __init__(self, config: PhaseTrackerConfig | None = None):
        self.config = config or PhaseTrackerConfig()
        self.reset()

    def reset(self) -> None:
        """Back to PROBE_POSITIONING (the start command of an episode)."""
        self.phase = Phase.PROBE_POSITIONING
        self._streak = 0
        n = self.config.view_frames + 1
        self._probe_history = np.zeros((n, 3))
        """The probe positions of the last ``view_frames + 1`` frames (ring buffer, m)."""
        self._dt_history = np.zeros(n)
        """The time before each of those frames (s)."""
        self._frames_seen = 0
        self.last_view_check: ViewCheck | None = None
        """The stable-view test of the last scanning frame (None before one)."""
        self._last_target: tuple[float, float] | None = None

    def update(
        self,
        features: UltrasoundFeatures,
        probe: Pose,
        needle: Pose,
        entry: np.ndarray,
        dt: float,
    ) -> Phase:
        """Advance on this frame's observations and return the phase.

        ``probe`` and ``needle`` are the measured tool-tip poses in the FR3 base frame
        (the needle through ``FR3_T_Panda``); ``entry`` the planned entry point (FR3 base,
        m); ``dt`` the time since the previous frame (s).
        """
        if not dt > 0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        slot = self._frames_seen % len(self._dt_history)
        self._probe_history[slot] = probe.position
        self._dt_history[slot] = dt
        self._frames_seen += 1
        condition = self._next_condition(features, probe, needle, np.asarray(entry, float))
        self._last_target = features.target.centroid if features.target.visible else None
        if condition is None:
            return self.phase
        self._streak = self._streak + 1 if condition else 0
        if self._streak >= self._frames_needed():
            self.phase = Phase(self.phase + 1)
            self._streak = 0
        return self.phase

    def discard_streak(self) -> None:
        """Forget the consecutive frames counted towards the next transition (the image froze:
        they are no longer current); the phase stays."""
        self._streak = 0

    def _frames_needed(self) -> int:
        c = self.config
        return (c.contact_frames, c.view_frames, c.alignment_frames)[self.phase]

    def _next_condition(self, features, probe, needle, entry) -> bool | None:
        """Whether the condition to leave the current phase holds (None: final phase)."""
        if self.phase == Phase.PROBE_POSITIONING:
            return features.contact.in_contact
        if self.phase == Phase.ANATOMICAL_SCANNING:
            return features.contact.in_contact and self._view_is_stable(features)
        if self.phase == Phase.NEEDLE_ALIGNMENT:
            return features.contact.in_contact and self._needle_converged(probe, needle, entry)
        return None

    def _probe_speed(self) -> float:
        """The probe's net speed (m/s) over the last ``view_frames`` frames (fewer just
        after a reset), from the oldest position kept to this frame's."""
        n = len(self._dt_history)
        span = min(self._frames_seen, n) - 1
        newest = (self._frames_seen - 1) % n
        oldest = (self._frames_seen - 1 - span) % n
        elapsed = sum(self._dt_history[(newest - k) % n] for k in range(span))
        displacement = self._probe_history[newest] - self._probe_history[oldest]
        return float(np.linalg.norm(displacement) / elapsed)

    def _view_is_stable(self, features: UltrasoundFeatures) -> bool:
        c = self.config
        target = features.target
        nan = float("nan")
        offset = abs(float(target.centroid[0])) if target.visible else nan
        speed = self._probe_speed() if self._frames_seen >= 2 else nan
        jitter = nan
        if target.visible and self._last_target is not None:
            jitter = float(
                np.hypot(
                    target.centroid[0] - self._last_target[0],
                    target.centroid[1] - self._last_target[1],
                )
            )
        # (NaN compares False: an undefined quantity never passes its limit)
        stable = bool(
            offset <= c.max_target_offset
            and speed <= c.max_probe_speed
            and jitter <= c.max_target_jitter
        )
        self.last_view_check = ViewCheck(bool(target.visible), offset, speed, jitter, stable)
        return stable

    def _needle_converged(self, probe: Pose, needle: Pose, entry: np.ndarray) -> bool:
        c = self.config
        probe_rot = to_matrix(probe.quat)
        plane_normal = probe_rot[:, 1]  # probe tool-tip +y: elevation, normal of the image
        needle_axis = to_matrix(needle.quat)[:, 2]
        tip = np.asarray(needle.position, float)
        tip_off_plane = abs(plane_normal @ (tip - np.asarray(probe.position, float)))
        axis_off_plane = np.arcsin(min(1.0, abs(float(plane_normal @ needle_axis))))
        return bool(
            np.linalg.norm(tip - entry) <= c.max_entry_distance
            and tip_off_plane <= c.max_plane_distance
            and axis_off_plane <= c.max_plane_angle
        )
