"""Safety level 2: inter-arm collision avoidance with two bounding cylinders.

The distal segment of each arm with its tool is a cylinder: a centre segment fixed in the
tool-tip frame plus a radius ``r`` (the same for both, as in the paper). A pair of
tool-tip targets is safe when the centre segments, expressed in the common frame (the
FR3 base frame), are at least ``2r + c`` apart (``c``: clearance).

When the commanded pair is unsafe, the arm whose command violates holds: the gate tries
(new probe, new needle), then (new probe, held needle), then (held probe, new needle),
and otherwise holds both. Every pair it returns is safe: its centre segments are at least
``2r + c`` apart, by `segment_distance`, which never over-estimates beyond rounding.

The gate filters one pair per control tick and keeps no goals. What happens to a held
arm's goal is the command pipeline's decision (`DualArmCommandPipeline.tick`): it is kept,
and the arm resumes toward it once the path is clear.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lerobot_daiss.geometry import quaternion
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.segments import segment_distance
from lerobot_daiss.geometry.transform import check_rigid_transform


class GateResult(NamedTuple):
    probe: Pose
    """Probe tool-tip target to execute (FR3 base frame)."""
    needle: Pose
    """Needle tool-tip target to execute (Panda base frame)."""
    d_min: float
    """Centre-segment distance (m) of the executed pair."""
    probe_blocked: bool
    """The probe is held on its last safe target instead of the commanded one."""
    needle_blocked: bool
    """The needle is held on its last safe target instead of the commanded one."""


class UnsafeStartError(ValueError):
    """The pair the gate is reset to is already closer than ``2r + c``."""


class CollisionGate:
    """Blocks tool-tip target pairs whose bounding cylinders would come too close."""

    def __init__(
        self,
        probe_segment,
        needle_segment,
        radius: float,
        clearance: float,
        fr3_T_panda,
    ):
        """Segments: ``(2, 3)`` end points (m) in each tool-tip frame; ``radius`` and
        ``clearance`` in m; ``fr3_T_panda``: 4×4 pose of the Panda base in the FR3 base."""
        self._probe_segment = _checked_segment(probe_segment, "probe_segment")
        self._needle_segment = _checked_segment(needle_segment, "needle_segment")
        for name, value in (("radius", radius), ("clearance", clearance)):
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a non-negative length in metres, got {value}")
        self.radius = float(radius)
        self.clearance = float(clearance)
        self.threshold = 2.0 * self.radius + self.clearance
        t = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        self._panda_rot = t[:3, :3].copy()
        self._panda_pos = t[:3, 3].copy()
        self._held: tuple[Pose, Pose] | None = None
        self._held_points: tuple[np.ndarray, np.ndarray] | None = None
        self._held_distance = float("nan")
        self.blocked_count = 0
        """Filtered pairs (control ticks, in the pipeline) in which at least one arm was held."""
        self.probe_blocked_count = 0
        """Filtered pairs in which the probe was held."""
        self.needle_blocked_count = 0
        """Filtered pairs in which the needle was held."""

    def segments(self, probe: Pose, needle: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Both centre segments ``(2, 3)`` in the FR3 base frame."""
        return self._probe_points(probe), self._needle_points(needle)

    def distance(self, probe: Pose, needle: Pose) -> float:
        """``d_min`` (m) between the two centre segments."""
        return _distance(self._probe_points(probe), self._needle_points(needle))

    def reset(self, probe: Pose, needle: Pose) -> float:
        """Hold this (measured) pair; raises `UnsafeStartError` if it is already unsafe."""
        probe_pts, needle_pts = self.segments(probe, needle)
        d = _distance(probe_pts, needle_pts)
        if d < self.threshold:
            raise UnsafeStartError(
                f"start pair is {d * 1e3:.1f} mm apart, below 2r + c = "
                f"{self.threshold * 1e3:.1f} mm; move the arms apart before enabling teleoperation"
            )
        self._held = (probe, needle)
        self._held_points = (probe_pts, needle_pts)
        self._held_distance = d
        return d

    @property
    def held(self) -> tuple[Pose, Pose]:
        """The last safe pair (what the arms hold when a command is blocked)."""
        if self._held is None:
            raise RuntimeError("the collision gate has no safe pair yet: call reset() first")
        return self._held

    def filter(self, probe: Pose, needle: Pose) -> GateResult:
        """The pair to execute for a commanded pair (see the module docstring)."""
        held_probe, held_needle = self.held
        held_probe_pts, held_needle_pts = self._held_points
        probe_pts, needle_pts = self._probe_points(probe), self._needle_points(needle)
        for probe_ok, needle_ok in ((True, True), (True, False), (False, True)):
            d = _distance(
                probe_pts if probe_ok else held_probe_pts,
                needle_pts if needle_ok else held_needle_pts,
            )
            if d >= self.threshold:
                break
        else:
            self.blocked_count += 1
            self.probe_blocked_count += 1
            self.needle_blocked_count += 1
            return GateResult(held_probe, held_needle, self._held_distance, True, True)
        if not (probe_ok and needle_ok):
            self.blocked_count += 1
            self.probe_blocked_count += not probe_ok
            self.needle_blocked_count += not needle_ok
        executed = (probe if probe_ok else held_probe, needle if needle_ok else held_needle)
        self._held = executed
        self._held_points = (
            probe_pts if probe_ok else held_probe_pts,
            needle_pts if needle_ok else held_needle_pts,
        )
        self._held_distance = d
        return GateResult(*executed, d, not probe_ok, not needle_ok)

    def _probe_points(self, probe: Pose) -> np.ndarray:
        return self._probe_segment @ quaternion.to_matrix(probe.quat).T + probe.position

    def _needle_points(self, needle: Pose) -> np.ndarray:
        rot = self._panda_rot @ quaternion.to_matrix(needle.quat)
        return self._needle_segment @ rot.T + (self._panda_rot @ needle.position + self._panda_pos)


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return segment_distance(a[0], a[1], b[0], b[1])[0]


def _checked_segment(segment, name: str) -> np.ndarray:
    segment = np.asarray(segment, dtype=float)
    if segment.shape != (2, 3) or not np.all(np.isfinite(segment)):
        raise ValueError(f"{name} must be two finite 3-D points, shape (2, 3); got {segment}")
    return segment
