"""Needle plan: the entry point and target point the policy is conditioned on.

The planner only uses what the system has observed. Until the target has been seen in the
ultrasound image, the plan carries the pre-operative estimate (e.g. from a prior CT, a few
mm off). Once the image shows the target, the planner places it from the image centroid
and the probe pose, and averages successive sightings. The entry point is on the phantom
surface in the imaging plane (in-plane insertion), on the needle arm's side of the probe,
at an insertion angle in [30°, 60°] chosen so that the entry clears the probe footprint.

All points are in the FR3 base frame (m); the surface height is learned from the probe
tip while the image shows contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.quaternion import to_matrix
from lerobot_daiss.geometry.transform import as_position
from lerobot_daiss.perception import TargetDetection, image_point_to_frame


@dataclass
class PlannerConfig:
    min_insertion_angle: float = np.deg2rad(30.0)
    max_insertion_angle: float = np.deg2rad(60.0)
    entry_clearance: float = 0.028
    """Lateral distance (m) the entry keeps from the probe axis (half the 40 mm array
    plus the probe housing and a margin)."""
    needle_side: float = 1.0
    """+1: the needle enters on the probe's +x (lateral) side, −1: on its −x side."""
    min_confidence: float = 0.5
    """Target detections below this confidence are ignored."""
    central_fraction: float = 0.85
    """The target estimate averages the sightings whose lesion cross-section radius is at
    least this fraction of the largest seen: the plane then cuts near the lesion centre
    (an off-centre cut shows a smaller disc whose centroid is off by the elevation)."""

    def __post_init__(self) -> None:
        lo, hi = self.min_insertion_angle, self.max_insertion_angle
        if not (0.0 < lo <= hi < np.pi / 2):
            raise ValueError(f"insertion angles must satisfy 0 < min ≤ max < 90°, got {lo}, {hi}")
        if self.needle_side not in (1.0, -1.0):
            raise ValueError(f"needle_side must be +1 or -1, got {self.needle_side}")
        if not 0.0 < self.central_fraction <= 1.0:
            raise ValueError(f"central_fraction must be in (0, 1], got {self.central_fraction}")
        if not self.entry_clearance > 0:
            raise ValueError(f"entry_clearance must be positive, got {self.entry_clearance}")


@dataclass(frozen=True)
class NeedlePlan:
    entry: np.ndarray
    """Planned needle entry point on the surface (FR3 base, m)."""
    target: np.ndarray
    """Planned target point (FR3 base, m)."""
    refined: bool
    """True once the target position comes from the ultrasound image."""

    @property
    def direction(self) -> np.ndarray:
        """Unit insertion direction, entry → target."""
        d = self.target - self.entry
        return d / np.linalg.norm(d)

    @property
    def insertion_angle(self) -> float:
        """Angle (rad) between the insertion direction and the horizontal surface."""
        return float(np.arcsin(min(1.0, -self.direction[2])))

    def as_vector(self) -> np.ndarray:
        """The 6 plan features ``entry.xyz, target.xyz``, in `features.PLAN_NAMES` order."""
        return np.concatenate((self.entry, self.target))


class NeedlePlanner:
    """Keeps the needle plan of one episode up to date from observations."""

    def __init__(self, prior_target, surface_height: float, config: PlannerConfig | None = None):
        """``prior_target``: pre-operative target estimate; ``surface_height``: prior z of
        the phantom surface (both FR3 base, m)."""
        self.config = config or PlannerConfig()
        self._prior_target = as_position(prior_target, "prior_target")
        if not np.isfinite(surface_height):
            raise ValueError(f"surface_height must be finite, got {surface_height}")
        self._prior_surface = float(surface_height)
        self.reset()

    def reset(self, prior_target=None, surface_height: float | None = None) -> None:
        if prior_target is not None:
            self._prior_target = as_position(prior_target, "prior_target")
        if surface_height is not None:
            self._prior_surface = float(surface_height)
        self._sightings: list[np.ndarray] = []
        self._radii: list[float] = []
        self._surface = self._prior_surface
        self._lateral_axis: np.ndarray | None = None

    @property
    def target(self) -> np.ndarray:
        if not self._sightings:
            return self._prior_target
        radii = np.asarray(self._radii)
        central = radii >= self.config.central_fraction * radii.max()
        return np.mean(np.asarray(self._sightings)[central], axis=0)

    def observe(self, probe: Pose, in_contact: bool, target: TargetDetection) -> NeedlePlan:
        """Update from one frame: the probe tool-tip pose (FR3 base), whether the image
        shows contact, and the target detection; returns the current plan."""
        if in_contact:
            self._surface = float(probe.position[2])
            rot = to_matrix(probe.quat)
            lateral = rot[:, 0] - rot[2, 0] * np.array([0.0, 0.0, 1.0])  # horizontal part
            if np.linalg.norm(lateral) > 1e-6:
                self._lateral_axis = lateral / np.linalg.norm(lateral)
            if target.visible and target.confidence >= self.config.min_confidence:
                point = image_point_to_frame(
                    target.centroid[0], target.centroid[1], rot, np.asarray(probe.position)
                )
                self._sightings.append(point)
                self._radii.append(float(target.radius))
        return self.plan()

    def plan(self) -> NeedlePlan:
        """Entry and target from the current estimates."""
        target = self.target
        depth = max(self._surface - target[2], 1e-3)
        c = self.config
        angle = np.arctan2(depth, c.entry_clearance)
        angle = float(np.clip(angle, c.min_insertion_angle, c.max_insertion_angle))
        lateral = self._lateral_axis if self._lateral_axis is not None else np.array([1.0, 0, 0])
        entry = target + c.needle_side * lateral * (depth / np.tan(angle))
        entry[2] = self._surface
        return NeedlePlan(entry=entry, target=target, refined=bool(self._sightings))
