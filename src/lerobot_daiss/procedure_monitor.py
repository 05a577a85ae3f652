"""From one frame of measurements to the state vector, with the live phase and plan.

The simulation and the real Robot observe the procedure the same way: the B-mode image
gives contact, the target and the needle (`extract_features`); the needle planner turns
target sightings and the probe pose into the plan; the phase tracker decides the phase
from those observations and the measured tool poses. `ProcedureMonitor` is that one
definition, so the gym env, the Robot's ``sim`` backend and its ``franka`` backend produce
identical ``observation.state`` vectors for identical measurements.

A frame that repeats the one before (`perception.frozen_image`: identical, or within
noise) is no new observation: the planner takes no sighting from it and the phase tracker
does not count it towards a transition, so a frozen image can never advance the phase.
Once the repeats make the image frozen (``frozen_image.frozen_frames`` of them while the
probe or the needle moves) `image_frozen` is True — the follower then holds the needle —
and the frames counted towards the next transition are discarded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.geometry import Pose, check_rigid_transform
from lerobot_daiss.perception import (
    DetectorConfig,
    ImagingGeometry,
    UltrasoundFeatures,
    extract_features,
)
from lerobot_daiss.perception.frozen_image import FrozenImageConfig, FrozenImageDetector
from lerobot_daiss.phases import Phase, PhaseTracker, PhaseTrackerConfig
from lerobot_daiss.planning import NeedlePlan, NeedlePlanner, PlannerConfig


@dataclass
class MonitorConfig:
    """Settings of the procedure monitor: ``--env.sim.monitor.*`` (gym env),
    ``--robot.sim.simulation.monitor.*`` and ``--robot.franka.monitor.*`` (follower)."""

    tracker: PhaseTrackerConfig = field(default_factory=PhaseTrackerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """Thresholds of the ultrasound image detectors."""
    frozen_image: FrozenImageConfig = field(default_factory=FrozenImageConfig)
    """When a B-mode frame repeats the one before, and when the image counts as frozen."""


class ProcedureState(NamedTuple):
    """What the monitor concluded from one frame."""

    state: np.ndarray
    """``observation.state`` (float32, `features.state_names` order)."""
    phase: Phase
    plan: NeedlePlan
    ultrasound: UltrasoundFeatures


class ProcedureMonitor:
    """Phase tracker + needle planner over one episode; `update` once per frame."""

    def __init__(self, imaging: ImagingGeometry, config: MonitorConfig | None = None):
        self.imaging = imaging
        self.config = config or MonitorConfig()
        self.tracker = PhaseTracker(self.config.tracker)
        self._planner_config = self.config.planner
        self.planner: NeedlePlanner | None = None
        self.frozen_image = FrozenImageDetector(self.config.frozen_image)
        self._fr3_T_panda = np.eye(4)
        self._since_observation = 0.0
        """Time (s) since the last new observation the tracker took: repeated frames in
        between add theirs, so its speeds are over the time the probe really had."""

    def reset(self, prior_target, surface_height: float, fr3_T_panda: np.ndarray) -> None:
        """Start an episode.

        ``prior_target``: pre-operative target estimate (FR3 base, m); ``surface_height``:
        prior height of the phantom surface (FR3 base z, m); ``fr3_T_panda``: the
        base-to-base calibration (4×4), used to see the needle in the FR3 frame.
        """
        self._fr3_T_panda = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        if self.planner is None:
            self.planner = NeedlePlanner(prior_target, surface_height, self._planner_config)
        else:
            self.planner.reset(prior_target, surface_height)
        self.tracker.reset()
        self.frozen_image.reset()
        self._since_observation = 0.0

    @property
    def image_frozen(self) -> bool:
        """The B-mode image is frozen (`perception.frozen_image`): the latest frames repeat one
        another although a tool moved, or for ``frozen_image.frozen_frames_still`` frames."""
        return self.frozen_image.frozen

    def needle_in_fr3(self, needle: Pose) -> Pose:
        """A pose in the Panda base frame expressed in the FR3 base frame."""
        return needle.in_frame(self._fr3_T_panda)

    def update(
        self,
        b_mode: np.ndarray,
        probe: Pose,
        needle: Pose,
        probe_joints: np.ndarray,
        needle_joints: np.ndarray,
        dt: float,
    ) -> ProcedureState:
        """One frame: the B-mode image ``uint8 (H, W)``, the measured tool-tip poses (each in
        its arm's base frame), the joint positions (rad) and the time since the last frame
        (s)."""
        if self.planner is None:
            raise RuntimeError("ProcedureMonitor.update before reset()")
        if not dt > 0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        needle_fr3 = self.needle_in_fr3(needle)
        self.frozen_image.update(b_mode, (probe, needle_fr3))
        us = extract_features(b_mode, self.imaging, self.config.detector)
        self._since_observation += dt
        if self.frozen_image.new_observation:
            plan = self.planner.observe(probe, us.contact.in_contact, us.target)
            phase = self.tracker.update(us, probe, needle_fr3, plan.entry, self._since_observation)
            self._since_observation = 0.0
        else:  # a repeated frame: nothing new to plan or decide on
            if self.frozen_image.frozen:
                self.tracker.discard_streak()
            plan = self.planner.plan()
            phase = self.tracker.phase
        state = features.state_vector(
            probe.as_vector(),
            needle.as_vector(),
            probe_joints,
            needle_joints,
            phase,
            plan.as_vector(),
        )
        return ProcedureState(state, phase, plan, us)
