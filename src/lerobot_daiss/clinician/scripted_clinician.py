"""A scripted clinician: completes a DAISS procedure from observations only.

`ScriptedClinician.act` maps one `ProcedureState` (measured tool-tip poses, phase, plan and
the ultrasound image features) to the 14-D action, like a sonographer and an
interventionalist working together. It never reads simulator ground truth. Steps:

0. probe over the plan target (the pre-operative prior until refined), descend until the
   image shows contact, press ``press_depth`` further;
1. sweep along the probe's elevation axis (±``sweep_half_range`` around the prior) while
   reading the image, stop once the target has come and gone, go back to the elevation of
   the largest lesion cross-section, centre the lesion laterally and hold still;
2. (tracker in phase 2) needle to a pre-entry pose ``pre_entry_distance`` back along the
   plan direction from the entry point, needle +z along the direction, then approach the
   entry point;
3. (tracker in phase 3) insert along the direction until the tip reaches the target
   (image-detected needle tip against the planned target when the needle is visible, else
   the proprioceptive tip against the plan), stop. The probe holds the view meanwhile.
   A needle tip inside the lesion hides the lesion from the image, so the sonographer then
   shifts the probe in elevation just far enough to clear the needle from the slice and
   holds there until the lesion shows where the plan puts it. For a lesion too small to
   still show well that far off its centre, the needle line is kept off the imaging plane
   (by up to ``needle_clearance - min_view_offset``, see `needle_plane_offset`), so that
   this shift stays small.

Human-like variation from the seed: per-episode speed factors, a low-pass filtered tremor
(~0.1–0.2 mm) on both tools, and short hesitation pauses between steps.

Frames: the expert works in the FR3 base frame (= world); the needle action is converted to
the Panda base frame with the base-to-base calibration ``fr3_T_panda`` (which the real
system has from calibration). Metres, radians, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, auto

import numpy as np

from lerobot_daiss.geometry import invert_transform, make_transform, quaternion, slerp
from lerobot_daiss.perception.ultrasound_features import frame_point_to_image, image_point_to_frame
from lerobot_daiss.phases import Phase
from lerobot_daiss.procedure_monitor import ProcedureState


def nominal_fr3_T_panda() -> np.ndarray:
    """The scene's Panda base in the FR3 base frame: at (1, 0.4, 0) m, yawed −140°."""
    yaw = np.deg2rad(-140.0)
    rot = np.array(
        [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    )
    return make_transform(rot, np.array([1.0, 0.4, 0.0]))


PROBE_DOWN = np.array([0.0, 1.0, 0.0, 0.0])
"""Probe orientation in the FR3 base: beam (+z) down, array (+x) along world +x."""


@dataclass
class ClinicianConfig:
    """Nominal motion parameters (SI units), scaled per episode by the speed factors."""

    policy_rate_hz: float = 15.0
    travel_speed: float = 0.06
    """Probe and needle free-space speed (m/s)."""
    hover_height: float = 0.008
    """Height above the prior surface (m) from which the probe descends slowly."""
    descend_speed: float = 0.006
    press_depth: float = 0.0015
    """Indentation (m) past the first contact frame."""
    sweep_half_range: float = 0.015
    sweep_speed: float = 0.006
    sweep_slow_speed: float = 0.0025
    """Sweep speed (m/s) once the lesion has been seen: more views of its cross-sections."""
    sweep_past: float = 0.003
    """Sweep this far (m) past the last sighting before stopping."""
    cluster_distance: float = 0.003
    """Sightings closer than this (m, laterally and in depth in the image) are taken for
    the same structure."""
    min_sighting_extent: float = 0.001
    """Elevation range (m) over which a structure must show to be taken for the lesion."""
    min_sightings: int = 3
    """Sightings a structure needs to be taken for the lesion."""
    sighting_gap: float = 0.0015
    """Largest elevation gap (m) between sightings of one structure."""
    hold_timeout_s: float = 5.0
    """Time (s) holding the view without the tracker moving on after which the scan
    restarts, wider."""
    search_window: float = 0.012
    """Lesion sightings farther than this (m, laterally or in depth) from where the
    pre-operative prior puts it are taken for other structures and ignored."""
    lost_view_s: float = 2.0
    """Time (s) without the lesion in view while centring after which the scan restarts."""
    scan_speed: float = 0.005
    """Return-to-centre and centring speed of the probe (m/s)."""
    centre_tolerance: float = 0.0005
    """Lateral centroid offset (m) accepted as centred."""
    angular_speed: float = 0.6
    """Needle re-orientation speed (rad/s)."""
    stand_off: float = 0.05
    """Alignment waypoint distance (m) back along the direction from the entry point."""
    pre_entry_distance: float = 0.015
    approach_speed: float = 0.008
    approach_gap: float = 0.001
    """Needle tip stops this far (m) before the entry point, waiting for phase 3."""
    insert_speed: float = 0.006
    max_insert_lead: float = 0.0008
    """Farthest (m) the needle command may run ahead of the measured tip along the
    insertion direction (enough to push through the tissue's friction)."""
    stop_tolerance: float = 0.0002
    """Remaining distance (m) to the target at which the insertion counts as done."""
    speed_factor_range: tuple[float, float] = (0.8, 1.25)
    tremor_range: tuple[float, float] = (0.0001, 0.0002)
    """Per-episode tremor standard deviation range (m), per axis."""
    tremor_time_constant: float = 0.25
    """Tremor low-pass time constant (s)."""
    pause_probability: float = 0.3
    """Chance of a hesitation pause at each step boundary."""
    pause_range: tuple[float, float] = (0.2, 0.6)
    radius_bias: float = 0.00065
    """How far (m) the image-measured radius (the dark interior's half-way edge, which the
    point-spread function and the capsule's echoes narrow) falls short of the lesion's
    cross-section radius."""
    final_view_radius: float = 0.0019
    """Lesion cross-section radius (m) the final view (beside the inserted needle) should
    keep: a smaller disc is too few speckle cells to tell from the tissue reliably."""
    min_view_offset: float = 0.0005
    """Smallest final offset (m) of the imaging plane from the lesion centre; the needle
    line is then kept ``needle_clearance - min_view_offset`` off the plane at most."""
    needle_clearance: float = 0.0015
    """Needle distance from the imaging plane (m) at which it leaves the image (half the
    slice thickness plus the needle radius, with a margin)."""
    confirm_steps: tuple[float, ...] = (0.0, 0.00025, 0.0005)
    """Extra probe shifts (m) past the clearance, tried in turn on the side away from the
    needle, then the other, until the lesion shows beside the inserted needle."""
    confirm_frames: int = 2
    """Frames that must show the lesion where the plan puts it, within ``confirm_dwell``
    frames at one offset."""
    confirm_dwell: int = 8
    """Frames spent at one confirmation offset before the next is tried."""
    target_match_distance: float = 0.0025
    """Largest distance (m, in the image) between a detection and the planned target's
    image position for the detection to count as the lesion after the insertion (or the
    lesion's measured radius, if larger)."""
    final_hold_s: float = 1.0
    """Hold time (s) after the confirmation before `done` turns True."""


def needle_plane_offset(measured_radius: float, config: ClinicianConfig) -> float:
    """Distance (m) to keep the needle line off the imaging plane, for a lesion whose
    largest cross-section measured ``measured_radius`` (m) in the image.

    After the insertion the probe shifts away from the needle until the needle leaves the
    slice (``needle_clearance`` between them), so the plane ends up ``needle_clearance -
    offset`` from the lesion centre. The offset is the smallest that leaves a cross-section
    of ``final_view_radius`` there, for the lesion radius ``measured_radius +
    radius_bias``, and it keeps the final plane at least ``min_view_offset`` off the
    centre (0 for a large lesion: the needle in plane).
    """
    c = config
    radius = measured_radius + c.radius_bias
    view_offset = np.sqrt(max(radius**2 - c.final_view_radius**2, 0.0))
    return c.needle_clearance - float(np.clip(view_offset, c.min_view_offset, c.needle_clearance))


def lesion_at_plan(obs: ProcedureState, max_distance: float) -> bool:
    """Whether the image of ``obs`` shows the lesion where the plan puts it: a target
    detection within ``max_distance`` (m, in the image plane) of the planned target's image
    position, from the measured probe pose; a dark patch elsewhere does not count."""
    us = obs.ultrasound
    if not (us.contact.in_contact and us.target.visible):
        return False
    probe_q = obs.state[3:7].astype(float)
    probe_rot = quaternion.to_matrix(probe_q / np.linalg.norm(probe_q))
    lateral, _, depth = frame_point_to_image(obs.plan.target, probe_rot, obs.state[0:3])
    miss = np.hypot(us.target.centroid[0] - lateral, us.target.centroid[1] - depth)
    return bool(miss <= max_distance)


def lesion_cluster(sightings, config: ClinicianConfig) -> np.ndarray | None:
    """Mask of the sightings that are the lesion, or None if none look like it.

    ``sightings``: rows ``(s, radius, lateral, depth)`` (m): the sweep elevation and the
    detection's radius and image position. A cluster is the sightings within
    ``cluster_distance`` of one sighting in the image and, in elevation, in one run without
    gaps over ``sighting_gap``. The lesion's is the cluster with the most sightings, and it
    must hold ``min_sightings`` spread over at least ``min_sighting_extent``: a lesion
    shows over a range of elevations, while a lesion-like speckle patch changes as soon as
    the plane moves on by a speckle cell.
    """
    if len(sightings) == 0:
        return None
    s, _, lateral, depth = np.asarray(sightings, dtype=float).T
    d = config.cluster_distance
    close = (np.abs(lateral[:, None] - lateral) <= d) & (np.abs(depth[:, None] - depth) <= d)
    order = np.argsort(s)
    best, best_count = None, 0
    for i in range(len(s)):
        members = order[close[i, order]]  # sorted by elevation
        runs = np.concatenate([[0], np.cumsum(np.diff(s[members]) > config.sighting_gap)])
        run = members[runs == runs[np.searchsorted(s[members], s[i])]]  # the run holding i
        if run.size > best_count:
            best, best_count = run, run.size
    if best_count < config.min_sightings or np.ptp(s[best]) < config.min_sighting_extent:
        return None
    mask = np.zeros(len(s), bool)
    mask[best] = True
    return mask


class Step(Enum):
    """The clinician's own sub-steps (finer than the tracker's phases)."""

    TRAVEL = auto()
    DESCEND = auto()
    PRESS = auto()
    SWEEP_START = auto()
    SWEEP = auto()
    RETURN = auto()
    CENTRE = auto()
    HOLD_VIEW = auto()
    NEEDLE_ALIGN = auto()
    NEEDLE_PRE_ENTRY = auto()
    NEEDLE_APPROACH = auto()
    INSERT = auto()
    CONFIRM = auto()
    FINISHED = auto()


def _toward(current: np.ndarray, goal: np.ndarray, max_step: float) -> tuple[np.ndarray, bool]:
    """Move ``current`` towards ``goal`` by at most ``max_step`` (m); True once there."""
    delta = goal - current
    distance = float(np.linalg.norm(delta))
    if distance <= max_step:
        return goal.copy(), True
    return current + delta * (max_step / distance), False


def _needle_orientation(direction: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """Quaternion (FR3 base) with +z along ``direction`` and +x as close to ``x_hint``."""
    z = direction / np.linalg.norm(direction)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return quaternion.from_matrix(np.column_stack((x, np.cross(z, x), z)))


class ScriptedClinician:
    """Seeded scripted expert; `reset` at each episode start, then `act` once per frame."""

    def __init__(
        self,
        seed: int,
        fr3_T_panda: np.ndarray | None = None,
        config: ClinicianConfig | None = None,
    ):
        """``fr3_T_panda``: Panda base pose in the FR3 base (4x4; nominal if None)."""
        self.config = config or ClinicianConfig()
        self.rng = np.random.default_rng(seed)
        self.fr3_T_panda = nominal_fr3_T_panda() if fr3_T_panda is None else fr3_T_panda
        self._panda_T_fr3 = invert_transform(self.fr3_T_panda)
        self.dt = 1.0 / self.config.policy_rate_hz

    # -- episode ----------------------------------------------------------------------

    def reset(self, first_obs: ProcedureState) -> None:
        """Start an episode from its first observation; draws this episode's style."""
        c = self.config
        self.probe_speed_factor = self.rng.uniform(*c.speed_factor_range)
        self.needle_speed_factor = self.rng.uniform(*c.speed_factor_range)
        self.tremor_std = self.rng.uniform(*c.tremor_range)
        self._tremor_decay = np.exp(-self.dt / c.tremor_time_constant)
        self._tremor = np.zeros((2, 3))
        probe, needle = self._measured(first_obs)
        self.probe_cmd = probe[0].copy()
        self.probe_quat = probe[1].copy()
        self.needle_cmd = needle[0].copy()
        self.needle_quat = needle[1].copy()
        self._needle_x_hint = quaternion.to_matrix(needle[1])[:, 0]
        self._last_quats = (probe[1].copy(), self._to_panda_quat(needle[1]))
        self.step = Step.TRAVEL
        self._pause = 0
        self._hold_count = 0
        self._scan_centre: np.ndarray | None = None
        self._sightings: list[tuple[float, float, float, float]] = []
        """(elevation s, radius, lateral, depth) of each plausible detection, metres."""
        self._prior = first_obs.plan.target.astype(float).copy()
        self._contact_z = float("nan")
        self._insert_direction: np.ndarray | None = None
        self._sweep_half_range = c.sweep_half_range
        self._section_radius = 0.0
        self._needle_shift = np.zeros(3)
        self._plane_offset = 0.0
        self._view_goal = self.probe_cmd.copy()
        self._confirm: list[np.ndarray] = []
        self._dwell = self._streak = 0
        self._target_visible = False

    @property
    def done(self) -> bool:
        """True once the needle is at the target and the final hold is over, with the lesion
        in view in the observation last given to `act` (or after three times the hold)."""
        held = self._hold_count * self.dt / self.config.final_hold_s
        return self.step == Step.FINISHED and (held >= 3 or (held >= 1 and self._target_visible))

    def act(self, obs: ProcedureState) -> np.ndarray:
        """The 14-D action: probe target pose (FR3 base) then needle target pose (Panda
        base), each ``x y z qw qx qy qz``."""
        match = max(self.config.target_match_distance, self._section_radius)
        self._target_visible = lesion_at_plan(obs, match)
        if self._pause > 0:
            self._pause -= 1
        else:
            self._advance(obs)
        return self._action()

    # -- observation helpers ------------------------------------------------------------

    def _measured(self, obs: ProcedureState) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Measured ``(position, quat)`` of the probe and the needle, both in FR3 base."""
        probe_p, probe_q = obs.state[0:3].astype(float), obs.state[3:7].astype(float)
        needle_p, needle_q = obs.state[7:10].astype(float), obs.state[10:14].astype(float)
        rot = self.fr3_T_panda[:3, :3]
        needle_fr3 = (
            rot @ needle_p + self.fr3_T_panda[:3, 3],
            quaternion.from_matrix(rot @ quaternion.to_matrix(needle_q / np.linalg.norm(needle_q))),
        )
        return (probe_p, probe_q / np.linalg.norm(probe_q)), needle_fr3

    def _to_panda_quat(self, quat_fr3: np.ndarray) -> np.ndarray:
        return quaternion.from_matrix(self._panda_T_fr3[:3, :3] @ quaternion.to_matrix(quat_fr3))

    def _hesitate(self) -> None:
        """Maybe pause for a moment (called at step boundaries)."""
        c = self.config
        if self.rng.uniform() < c.pause_probability:
            self._pause = round(self.rng.uniform(*c.pause_range) / self.dt)

    def _goto(self, step: Step) -> None:
        self.step = step
        self._hesitate()

    # -- the procedure --------------------------------------------------------------------

    def _advance(self, obs: ProcedureState) -> None:
        c = self.config
        probe_step = c.travel_speed * self.probe_speed_factor * self.dt
        scan_step = c.scan_speed * self.probe_speed_factor * self.dt
        needle_step = c.travel_speed * self.needle_speed_factor * self.dt
        (probe_p, _), (needle_p, _) = self._measured(obs)
        rot = quaternion.to_matrix(PROBE_DOWN)
        elevation = rot[:, 1]
        us = obs.ultrasound
        plan = obs.plan

        if self.step == Step.TRAVEL:
            self.probe_quat = PROBE_DOWN
            goal = np.array([plan.target[0], plan.target[1], plan.entry[2] + c.hover_height])
            self.probe_cmd, there = _toward(self.probe_cmd, goal, probe_step)
            if there:
                self._scan_centre = goal.copy()
                self._goto(Step.DESCEND)
        elif self.step == Step.DESCEND:
            if us.contact.in_contact:
                self._contact_z = float(probe_p[2])
                self._goto(Step.PRESS)
            else:
                self.probe_cmd[2] -= c.descend_speed * self.probe_speed_factor * self.dt
        elif self.step == Step.PRESS:
            goal = self.probe_cmd.copy()
            goal[2] = self._contact_z - c.press_depth
            self.probe_cmd, there = _toward(self.probe_cmd, goal, scan_step * 0.5)
            if there:
                self._scan_centre[2] = goal[2]
                self._goto(Step.SWEEP_START)
        elif self.step == Step.SWEEP_START:
            self._record_sighting(obs, probe_p, elevation)
            goal = self._scan_centre - self._sweep_half_range * elevation
            self.probe_cmd, there = _toward(self.probe_cmd, goal, scan_step)
            if there:
                self._goto(Step.SWEEP)
        elif self.step == Step.SWEEP:
            s = self._record_sighting(obs, probe_p, elevation)
            cluster = lesion_cluster(self._sightings, self.config)
            seen = np.array([sighting[0] for sighting in self._sightings])
            near = seen.size > 0 and bool(np.any(np.abs(seen - s) <= c.sweep_past))
            goal = self._scan_centre + self._sweep_half_range * elevation
            speed = c.sweep_slow_speed if near else c.sweep_speed
            step = speed * self.probe_speed_factor * self.dt
            self.probe_cmd, there = _toward(self.probe_cmd, goal, step)
            passed = cluster is not None and s > seen[cluster].max() + c.sweep_past
            if passed or (there and cluster is not None):
                self._set_view_goal(elevation, rot[:, 0])
                self._goto(Step.RETURN)
            elif there:  # no lesion-like sightings: widen the sweep and try again
                self._sightings.clear()
                self._sweep_half_range *= 1.5
                self._goto(Step.SWEEP_START)
        elif self.step == Step.RETURN:
            self.probe_cmd, there = _toward(self.probe_cmd, self._view_goal, scan_step)
            if there:
                self._hold_count = 0
                self._goto(Step.CENTRE)
        elif self.step == Step.CENTRE:
            self._hold_count += 1
            if self._hold_count * self.dt > c.lost_view_s:  # lesion gone: scan again, wider
                self._sightings.clear()
                self._sweep_half_range *= 1.5
                self._goto(Step.SWEEP_START)
            elif self._hold_count >= 4 and self._plausible(us.target, probe_p):
                lateral = float(us.target.centroid[0])
                if abs(lateral) > c.centre_tolerance:
                    self._view_goal = self._view_goal + lateral * rot[:, 0]
                    self._goto(Step.RETURN)
                else:
                    self._hold_count = 0
                    self._goto(Step.HOLD_VIEW)
        elif self.step == Step.HOLD_VIEW:
            self._hold_count += 1
            if obs.phase >= Phase.NEEDLE_ALIGNMENT:
                self._plane_offset = needle_plane_offset(self._section_radius, c)
                self._goto(Step.NEEDLE_ALIGN)
            elif self._hold_count * self.dt > c.hold_timeout_s:  # no stable view: rescan
                self._sightings.clear()
                self._sweep_half_range *= 1.5
                self._goto(Step.SWEEP_START)

        needle_steps = (Step.NEEDLE_ALIGN, Step.NEEDLE_PRE_ENTRY, Step.NEEDLE_APPROACH)
        if self.step in needle_steps:
            direction = plan.direction
            # the needle line (plan entry → target, shifted in elevation) ``_plane_offset``
            # on the −y side of the plane the probe holds
            plane_to_plan = float((plan.target - self.probe_cmd) @ elevation)
            plane_to_plan = float(np.clip(plane_to_plan, -c.needle_clearance, c.needle_clearance))
            self._needle_shift = -(self._plane_offset + plane_to_plan) * elevation
            goal_quat = _needle_orientation(direction, self._needle_x_hint)
            angle = float(quaternion.angle_between(self.needle_quat, goal_quat))
            max_angle = c.angular_speed * self.needle_speed_factor * self.dt
            if angle > 1e-9:
                self.needle_quat = slerp(self.needle_quat, goal_quat, min(1.0, max_angle / angle))
            aligned = angle <= max_angle
        if self.step == Step.NEEDLE_ALIGN:
            goal = plan.entry + self._needle_shift - c.stand_off * direction
            self.needle_cmd, there = _toward(self.needle_cmd, goal, needle_step)
            if there and aligned:
                self._goto(Step.NEEDLE_PRE_ENTRY)
        elif self.step == Step.NEEDLE_PRE_ENTRY:
            goal = plan.entry + self._needle_shift - c.pre_entry_distance * direction
            self.needle_cmd, there = _toward(self.needle_cmd, goal, needle_step * 0.5)
            if there and aligned:
                self._goto(Step.NEEDLE_APPROACH)
        elif self.step == Step.NEEDLE_APPROACH:
            goal = plan.entry + self._needle_shift - c.approach_gap * direction
            step = c.approach_speed * self.needle_speed_factor * self.dt
            self.needle_cmd, _ = _toward(self.needle_cmd, goal, step)
            if obs.phase >= Phase.NEEDLE_INSERTION:
                self._insert_direction = direction.copy()
                self._goto(Step.INSERT)
        elif self.step == Step.INSERT:
            remaining = self._remaining(obs, needle_p)
            step = c.insert_speed * self.needle_speed_factor * self.dt
            # the command may lead the measured tip by at most ``max_insert_lead``: when
            # friction holds the needle back the command does not wind up (and the tip then
            # overshoots the target once it breaks free)
            lead = float((self.needle_cmd - needle_p) @ self._insert_direction)
            advance = min(float(np.clip(remaining, -step, step)), c.max_insert_lead - lead)
            self.needle_cmd = self.needle_cmd + advance * self._insert_direction
            if abs(remaining) <= c.stop_tolerance:
                needle_elevation = float((needle_p - probe_p) @ elevation)
                side = -np.sign(needle_elevation) or 1.0
                clear = max(0.0, c.needle_clearance - abs(needle_elevation))
                offsets = [side * (clear + o) for o in c.confirm_steps]
                self._confirm = [
                    self.probe_cmd + o * elevation for o in offsets + [-o for o in offsets]
                ]
                self._confirm.append(self._confirm[0].copy())  # none showed it: stay clear
                self._dwell = self._streak = 0
                self.step = Step.CONFIRM
        elif self.step == Step.CONFIRM:
            self.probe_cmd, there = _toward(self.probe_cmd, self._confirm[0], scan_step)
            if there:
                self._dwell += 1
                self._streak += self._target_visible
                if self._streak >= c.confirm_frames or len(self._confirm) == 1:
                    self._hold_count = 0
                    self.step = Step.FINISHED
                elif self._dwell >= c.confirm_dwell:
                    self._confirm.pop(0)
                    self._dwell = self._streak = 0
        elif self.step == Step.FINISHED:
            self._hold_count += 1

    def _record_sighting(self, obs: ProcedureState, probe_p: np.ndarray, elevation: np.ndarray):
        """Note a plausible lesion detection at the probe's sweep elevation; returns that
        elevation ``s`` (m from the scan centre)."""
        s = float((probe_p - self._scan_centre) @ elevation)
        target = obs.ultrasound.target
        seen = obs.ultrasound.contact.in_contact and self._plausible(target, probe_p)
        if seen and np.isfinite(target.radius):
            lateral, depth = (float(v) for v in target.centroid)
            self._sightings.append((s, float(target.radius), lateral, depth))
        return s

    def _plausible(self, target, probe_p: np.ndarray) -> bool:
        """Whether a target detection is near where the prior puts the lesion."""
        if not target.visible:
            return False
        rot = quaternion.to_matrix(PROBE_DOWN)
        lateral, depth = (self._prior - probe_p) @ rot[:, 0], (self._prior - probe_p) @ rot[:, 2]
        window = self.config.search_window
        return bool(
            abs(target.centroid[0] - lateral) <= window
            and abs(target.centroid[1] - depth) <= window
        )

    def _set_view_goal(self, elevation: np.ndarray, lateral_axis: np.ndarray) -> None:
        """Probe goal at the elevation of the largest cross-section, lesion centred.

        Fits ``radius² = a + b s + c s²`` (a disc cut of a sphere at elevation ``s``) to the
        lesion's sightings (`lesion_cluster`) and takes the vertex; falls back to the
        largest sighting. The largest cross-section radius (the fit's vertex value, within
        the sightings' range) is kept as the lesion's measured radius.
        """
        cluster = lesion_cluster(self._sightings, self.config)
        s, radius, lateral, _ = (np.asarray(v)[cluster] for v in zip(*self._sightings, strict=True))
        best = int(np.argmax(radius))
        centre = s[best]
        self._section_radius = float(radius[best])
        strong = radius >= 0.5 * radius[best]
        if strong.sum() >= 5:
            c2, c1, c0 = np.polyfit(s[strong], radius[strong] ** 2, 2)
            if c2 < 0:
                centre = float(np.clip(-c1 / (2 * c2), s[strong].min(), s[strong].max()))
                peak = c0 + c1 * centre + c2 * centre**2
                self._section_radius = float(
                    np.clip(np.sqrt(max(peak, 0.0)), radius[strong].min(), radius[best])
                )
        near = np.abs(s - centre) <= 0.5 * radius[best]
        offset = float(np.mean(lateral[near])) if near.any() else float(lateral[best])
        self._view_goal = self._scan_centre + centre * elevation + offset * lateral_axis

    def _remaining(self, obs: ProcedureState, needle_tip: np.ndarray) -> float:
        """Distance (m) left along the insertion direction from the tip to the target.

        Tip from the image when the needle is visible (mapped to FR3 base with the measured
        probe pose), else from proprioception; target from the (image-refined) plan.
        """
        tip = needle_tip
        needle = obs.ultrasound.needle
        if obs.ultrasound.contact.in_contact and needle.visible:
            probe_p = obs.state[0:3].astype(float)
            probe_rot = quaternion.to_matrix(obs.state[3:7].astype(float))
            tip = image_point_to_frame(needle.tip[0], needle.tip[1], probe_rot, probe_p)
        return float((obs.plan.target - tip) @ self._insert_direction)

    # -- output -------------------------------------------------------------------------

    def _action(self) -> np.ndarray:
        """Commands plus tremor, as the 14-D action (needle converted to the Panda base)."""
        a = self._tremor_decay
        noise = self.rng.normal(size=(2, 3)) * self.tremor_std * np.sqrt(1 - a * a)
        self._tremor = a * self._tremor + noise
        probe_p = self.probe_cmd + self._tremor[0]
        needle_fr3 = self.needle_cmd + self._tremor[1]
        needle_p = self._panda_T_fr3[:3, :3] @ needle_fr3 + self._panda_T_fr3[:3, 3]
        probe_q = quaternion.same_hemisphere(self._last_quats[0], self.probe_quat)
        needle_q = quaternion.same_hemisphere(
            self._last_quats[1], self._to_panda_quat(self.needle_quat)
        )
        self._last_quats = (probe_q, needle_q)
        return np.concatenate((probe_p, probe_q, needle_p, needle_q))
