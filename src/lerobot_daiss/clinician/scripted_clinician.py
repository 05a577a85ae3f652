"""A scripted clinician: completes a DAISS procedure from observations only.

`ScriptedClinician.act` maps one `ProcedureState` (measured tool-tip poses, phase, plan and
the ultrasound image features) to the 14-D action, like a sonographer and an
interventionalist working together. It never reads simulator ground truth. It is a state
machine over `Step`s, one method each:

0. TRAVEL, DESCEND, PRESS: probe over the start of the sweep, ``sweep_half_range`` before
   the plan target (the pre-operative prior until refined) along the probe's elevation
   axis, descend until the image shows contact, press ``press_depth`` further;
1. SWEEP, RETURN, CENTRE, HOLD_VIEW: sweep along the elevation axis (to
   ``sweep_half_range`` past the prior) while reading the image, stop once the target
   has come and gone, go back to the elevation of the largest lesion cross-section
   (`largest_section`), centre the lesion laterally and hold still; nothing found:
   SWEEP_START back to a wider sweep's start and again. One direction of sweep per pass,
   so a policy imitating it sees the probe go one way over the lesion before it has
   passed it (it used to land on the prior, sweep back to the start, then forward: the
   same view, pose and plan, with opposite actions). The moment the
   tracker accepts a view (phase 2), wherever the sweep is, the probe holds it there
   (`_follow_tracker`): in a demonstration the phase alone says whether the probe scans;
2. NEEDLE_ALIGN, NEEDLE_PRE_ENTRY, NEEDLE_APPROACH (tracker in phase 2): needle to a
   stand-off, then a pre-entry pose back along the plan direction from the entry point,
   needle +z along the direction, then approach the entry point;
3. INSERT, CONFIRM, FINISHED (tracker in phase 3): insert along the direction until the
   tip reaches the target (image-detected needle tip against the planned target when the
   needle is visible, else the proprioceptive tip against the plan), stop. The probe holds
   the view meanwhile. A needle tip inside the lesion hides the lesion from the image, so
   the sonographer then shifts the probe in elevation just far enough to clear the needle
   from the slice and holds there until the lesion shows where the plan puts it. For a
   lesion too small to still show well that far off its centre, the needle line is kept
   off the imaging plane (`needle_plane_offset`), so that this shift stays small.

Human-like variation from the seed: per-episode speed factors, a low-pass filtered tremor
(~0.1–0.2 mm) on both tools, and short hesitation pauses between steps.

Frames: the clinician works in the FR3 base frame (= world); it sees the measured needle
pose and commands the needle through the base-to-base calibration ``fr3_T_panda`` (which
the real system has from calibration). Metres, radians, seconds.
"""

from __future__ import annotations

from enum import Enum, auto
from typing import NamedTuple

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.clinician.config_clinician import ClinicianConfig
from lerobot_daiss.clinician.lesion_view import (
    Sighting,
    largest_section,
    lesion_at_plan,
    lesion_cluster,
    needle_plane_offset,
)
from lerobot_daiss.geometry import Pose, invert_transform, make_transform, quaternion, slerp
from lerobot_daiss.perception import image_point_to_frame
from lerobot_daiss.phases import Phase
from lerobot_daiss.planning import NeedlePlan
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
LATERAL, ELEVATION, BEAM = quaternion.to_matrix(PROBE_DOWN).T
"""The probe's array, elevation and beam axes in the FR3 base while it points down."""

_STATE_INDEX = {name: i for i, name in enumerate(features.state_names())}
_POSE_INDEX = {arm: [_STATE_INDEX[n] for n in features.pose_names(arm)] for arm in features.ARMS}
"""Where each arm's measured tool-tip pose (``x y z qw qx qy qz``) sits in the state."""


class Step(Enum):
    """The clinician's own sub-steps (finer than the tracker's phases), in order."""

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


_SCANNING = frozenset(list(Step)[: list(Step).index(Step.NEEDLE_ALIGN)])
"""The probe's steps, before the tracker accepts a view."""
_ALIGNING = frozenset({Step.NEEDLE_ALIGN, Step.NEEDLE_PRE_ENTRY, Step.NEEDLE_APPROACH})
"""The needle's steps before the tracker accepts the alignment."""


class View(NamedTuple):
    """One frame as the clinician sees it."""

    obs: ProcedureState
    probe: Pose
    """Measured probe tool-tip pose, FR3 base."""
    needle: Pose
    """Measured needle tool-tip pose, FR3 base."""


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
        self._steps = {
            Step.TRAVEL: self._travel,
            Step.DESCEND: self._descend,
            Step.PRESS: self._press,
            Step.SWEEP_START: self._sweep_start,
            Step.SWEEP: self._sweep,
            Step.RETURN: self._return,
            Step.CENTRE: self._centre,
            Step.HOLD_VIEW: self._hold_view,
            Step.NEEDLE_ALIGN: self._needle_align,
            Step.NEEDLE_PRE_ENTRY: self._needle_pre_entry,
            Step.NEEDLE_APPROACH: self._needle_approach,
            Step.INSERT: self._insert,
            Step.CONFIRM: self._confirm,
            Step.FINISHED: self._finished,
        }

    # -- episode ----------------------------------------------------------------------

    def reset(self, first_obs: ProcedureState) -> None:
        """Start an episode from its first observation; draws this episode's style."""
        c = self.config
        self.probe_speed_factor = self.rng.uniform(*c.speed_factor_range)
        self.needle_speed_factor = self.rng.uniform(*c.speed_factor_range)
        self.tremor_std = self.rng.uniform(*c.tremor_range)
        self._tremor_decay = np.exp(-self.dt / c.tremor_time_constant)
        self._tremor = np.zeros((2, 3))
        view = self._view(first_obs)
        self.probe_cmd = view.probe.position.copy()
        self.probe_quat = view.probe.quat.copy()
        self.needle_cmd = view.needle.position.copy()
        self.needle_quat = view.needle.quat.copy()
        self._needle_x_hint = quaternion.to_matrix(view.needle.quat)[:, 0]
        self._last_quats = (view.probe.quat.copy(), self._in_panda_base(view.needle).quat)
        self.step = Step.TRAVEL
        self._pause = 0
        self._hold_count = 0
        """Frames spent in the current holding step (CENTRE, HOLD_VIEW, FINISHED)."""
        self._scan_centre: np.ndarray | None = None
        self._sightings: list[Sighting] = []
        self._prior = first_obs.plan.target.astype(float).copy()
        self._contact_z = float("nan")
        self._insert_direction: np.ndarray | None = None
        self._sweep_half_range = c.sweep_half_range
        self._section_radius = 0.0
        self._needle_shift = np.zeros(3)
        self._plane_offset = 0.0
        self._view_goal = self.probe_cmd.copy()
        self._confirm_goals: list[np.ndarray] = []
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
        view = self._view(obs)
        match = max(self.config.target_match_distance, self._section_radius)
        self._target_visible = lesion_at_plan(obs.ultrasound, view.probe, obs.plan.target, match)
        self._follow_tracker(view)
        if self._pause > 0:
            self._pause -= 1
        else:
            self._steps[self.step](view)
        return self._action()

    # -- frames and speeds ---------------------------------------------------------------

    def _view(self, obs: ProcedureState) -> View:
        """The measured tool-tip poses of ``obs``, both in the FR3 base."""
        probe = Pose.from_vector(obs.state[_POSE_INDEX["probe"]], "measured probe")
        needle = Pose.from_vector(obs.state[_POSE_INDEX["needle"]], "measured needle")
        return View(obs, probe, needle.in_frame(self.fr3_T_panda))

    def _in_panda_base(self, needle_fr3: Pose) -> Pose:
        return needle_fr3.in_frame(self._panda_T_fr3)

    def _probe_step(self, speed: float) -> float:
        """Distance (m) per frame at the nominal ``speed`` (m/s), this episode's probe pace."""
        return speed * self.probe_speed_factor * self.dt

    def _needle_step(self, speed: float) -> float:
        """Distance (m, or rad) per frame at the nominal ``speed``, this episode's needle
        pace."""
        return speed * self.needle_speed_factor * self.dt

    def _goto(self, step: Step, hesitate: bool = True) -> None:
        """Move on to ``step``; with ``hesitate``, maybe pause first for a moment."""
        self.step = step
        c = self.config
        if hesitate and self.rng.uniform() < c.pause_probability:
            self._pause = round(self.rng.uniform(*c.pause_range) / self.dt)

    # -- probe: positioning and scanning ------------------------------------------------

    def _travel(self, view: View) -> None:
        """Beam down, to ``hover_height`` above the prior surface over the sweep's start:
        ``sweep_half_range`` before the plan target along the elevation axis."""
        plan = view.obs.plan
        self.probe_quat = PROBE_DOWN
        centre = np.array(
            [plan.target[0], plan.target[1], plan.entry[2] + self.config.hover_height]
        )
        goal = centre - self._sweep_half_range * ELEVATION
        self.probe_cmd, there = _toward(
            self.probe_cmd, goal, self._probe_step(self.config.travel_speed)
        )
        if there:
            self._scan_centre = centre
            self._goto(Step.DESCEND)

    def _descend(self, view: View) -> None:
        """Down slowly until the image shows contact."""
        if view.obs.ultrasound.contact.in_contact:
            self._contact_z = float(view.probe.position[2])
            self._goto(Step.PRESS)
        else:
            self.probe_cmd[2] -= self._probe_step(self.config.descend_speed)

    def _press(self, view: View) -> None:
        """``press_depth`` past the first contact."""
        goal = self.probe_cmd.copy()
        goal[2] = self._contact_z - self.config.press_depth
        step = self._probe_step(self.config.scan_speed) * 0.5
        self.probe_cmd, there = _toward(self.probe_cmd, goal, step)
        if there:
            self._scan_centre[2] = goal[2]
            self._goto(Step.SWEEP)

    def _sweep_start(self, view: View) -> None:
        """Back to the (wider) sweep's −elevation end for a rescan, noting sightings on the
        way."""
        self._record_sighting(view)
        goal = self._scan_centre - self._sweep_half_range * ELEVATION
        step = self._probe_step(self.config.scan_speed)
        self.probe_cmd, there = _toward(self.probe_cmd, goal, step)
        if there:
            self._goto(Step.SWEEP)

    def _sweep(self, view: View) -> None:
        """Towards the +elevation end, slower near sightings, until the lesion has come and
        gone (then RETURN to its largest section); nothing lesion-like by the end: rescan."""
        c = self.config
        s = self._record_sighting(view)
        cluster = lesion_cluster(self._sightings, c)
        seen = np.array([sighting.elevation for sighting in self._sightings])
        near = seen.size > 0 and bool(np.any(np.abs(seen - s) <= c.sweep_past))
        goal = self._scan_centre + self._sweep_half_range * ELEVATION
        step = self._probe_step(c.sweep_slow_speed if near else c.sweep_speed)
        self.probe_cmd, there = _toward(self.probe_cmd, goal, step)
        passed = cluster is not None and s > seen[cluster].max() + c.sweep_past
        if passed or (there and cluster is not None):
            section = largest_section(np.asarray(self._sightings)[cluster])
            self._section_radius = section.radius
            self._view_goal = (
                self._scan_centre + section.elevation * ELEVATION + section.lateral * LATERAL
            )
            self._goto(Step.RETURN)
        elif there:
            self._rescan()

    def _return(self, view: View) -> None:
        """To the view goal (the largest section, the lesion centred as last seen)."""
        step = self._probe_step(self.config.scan_speed)
        self.probe_cmd, there = _toward(self.probe_cmd, self._view_goal, step)
        if there:
            self._hold_count = 0
            self._goto(Step.CENTRE)

    def _centre(self, view: View) -> None:
        """Let the view settle, then RETURN by the lesion's lateral offset until it is
        centred (then HOLD_VIEW); lesion not seen for ``lost_view_s``: rescan."""
        c = self.config
        target = view.obs.ultrasound.target
        self._hold_count += 1
        if self._hold_count * self.dt > c.lost_view_s:
            self._rescan()
        elif self._hold_count >= 4 and self._plausible(target, view.probe.position):
            lateral = float(target.centroid[0])
            if abs(lateral) > c.centre_tolerance:
                self._view_goal = self._view_goal + lateral * LATERAL
                self._goto(Step.RETURN)
            else:
                self._hold_count = 0
                self._goto(Step.HOLD_VIEW)

    def _hold_view(self, view: View) -> None:
        """Hold the view until the tracker enters needle alignment (`_follow_tracker`); no
        phase change within ``hold_timeout_s``: rescan."""
        self._hold_count += 1
        if self._hold_count * self.dt > self.config.hold_timeout_s:
            self._rescan()

    def _rescan(self) -> None:
        """The lesion was not found or not held: forget the sightings, sweep 1.5× wider."""
        self._sightings.clear()
        self._sweep_half_range *= 1.5
        self._goto(Step.SWEEP_START)

    def _record_sighting(self, view: View) -> float:
        """Note a plausible lesion detection at the probe's sweep elevation; returns that
        elevation ``s`` (m from the scan centre)."""
        probe_p = view.probe.position
        s = float((probe_p - self._scan_centre) @ ELEVATION)
        us = view.obs.ultrasound
        seen = us.contact.in_contact and self._plausible(us.target, probe_p)
        if seen and np.isfinite(us.target.radius):
            lateral, depth = (float(v) for v in us.target.centroid)
            self._sightings.append(Sighting(s, float(us.target.radius), lateral, depth))
        return s

    def _plausible(self, target, probe_p: np.ndarray) -> bool:
        """Whether a target detection is within ``search_window`` of where the prior puts
        the lesion in the image."""
        if not target.visible:
            return False
        lateral, depth = (self._prior - probe_p) @ LATERAL, (self._prior - probe_p) @ BEAM
        window = self.config.search_window
        return bool(
            abs(target.centroid[0] - lateral) <= window
            and abs(target.centroid[1] - depth) <= window
        )

    # -- following the tracker ----------------------------------------------------------

    def _follow_tracker(self, view: View) -> None:
        """Go on as soon as the phase tracker does: the phase in the observation is the
        procedure's, so the demonstrations never show the probe still sweeping in
        NEEDLE_ALIGNMENT or the needle still approaching in NEEDLE_INSERTION, and the labels
        follow the phase whoever drove there (a policy under DAgger).

        * NEEDLE_ALIGNMENT while scanning: the tracker has accepted this view, so the probe
          command stops where it is (the needle line's offset from the cross-section measured
          now) and the needle starts, after a hesitation maybe (as at every step);
        * NEEDLE_INSERTION while aligning: the insertion starts, along the plan direction.
        """
        phase = view.obs.phase
        if phase >= Phase.NEEDLE_ALIGNMENT and self.step in _SCANNING:
            target = view.obs.ultrasound.target
            visible = target.visible and np.isfinite(target.radius)
            self._section_radius = float(target.radius) if visible else self._section_radius
            self._plane_offset = needle_plane_offset(self._section_radius, self.config)
            self._goto(Step.NEEDLE_ALIGN)
        elif phase >= Phase.NEEDLE_INSERTION and self.step in _ALIGNING:
            self._insert_direction = view.obs.plan.direction.copy()
            self._goto(Step.INSERT)

    # -- needle: alignment and insertion --------------------------------------------------

    def _needle_align(self, view: View) -> None:
        """To the stand-off point ``stand_off`` back from the entry, turning onto the plan."""
        plan = view.obs.plan
        aligned = self._steer_needle(plan)
        goal = plan.entry + self._needle_shift - self.config.stand_off * plan.direction
        step = self._needle_step(self.config.travel_speed)
        self.needle_cmd, there = _toward(self.needle_cmd, goal, step)
        if there and aligned:
            self._goto(Step.NEEDLE_PRE_ENTRY)

    def _needle_pre_entry(self, view: View) -> None:
        """At half speed to ``pre_entry_distance`` back from the entry point."""
        plan = view.obs.plan
        aligned = self._steer_needle(plan)
        goal = plan.entry + self._needle_shift - self.config.pre_entry_distance * plan.direction
        step = self._needle_step(self.config.travel_speed) * 0.5
        self.needle_cmd, there = _toward(self.needle_cmd, goal, step)
        if there and aligned:
            self._goto(Step.NEEDLE_APPROACH)

    def _needle_approach(self, view: View) -> None:
        """To ``approach_gap`` before the entry point, until the tracker enters the
        insertion phase (`_follow_tracker`)."""
        plan = view.obs.plan
        self._steer_needle(plan)
        goal = plan.entry + self._needle_shift - self.config.approach_gap * plan.direction
        step = self._needle_step(self.config.approach_speed)
        self.needle_cmd, _ = _toward(self.needle_cmd, goal, step)

    def _steer_needle(self, plan: NeedlePlan) -> bool:
        """Update the needle line's elevation shift and turn the needle towards the plan
        direction by at most one frame's angle; True once aligned.

        The needle line is the plan's (entry → target) moved in elevation to
        ``_plane_offset`` on the −elevation side of the plane the probe holds.
        """
        c = self.config
        plane_to_plan = float((plan.target - self.probe_cmd) @ ELEVATION)
        plane_to_plan = float(np.clip(plane_to_plan, -c.needle_clearance, c.needle_clearance))
        self._needle_shift = -(self._plane_offset + plane_to_plan) * ELEVATION
        goal_quat = _needle_orientation(plan.direction, self._needle_x_hint)
        angle = float(quaternion.angle_between(self.needle_quat, goal_quat))
        max_angle = self._needle_step(c.angular_speed)
        if angle > 1e-9:
            self.needle_quat = slerp(self.needle_quat, goal_quat, min(1.0, max_angle / angle))
        return angle <= max_angle

    def _insert(self, view: View) -> None:
        """Along the insertion direction until the tip is ``stop_tolerance`` from the
        target, then straight on (no pause) to CONFIRM."""
        c = self.config
        needle_p = view.needle.position
        remaining = self._remaining(view)
        step = self._needle_step(c.insert_speed)
        # the command may lead the measured tip by at most ``max_insert_lead``: when
        # friction holds the needle back the command does not wind up (and the tip then
        # overshoots the target once it breaks free)
        lead = float((self.needle_cmd - needle_p) @ self._insert_direction)
        advance = min(float(np.clip(remaining, -step, step)), c.max_insert_lead - lead)
        self.needle_cmd = self.needle_cmd + advance * self._insert_direction
        if abs(remaining) <= c.stop_tolerance:
            self._confirm_goals = self._confirmation_views(view)
            self._dwell = self._streak = 0
            self._goto(Step.CONFIRM, hesitate=False)

    def _remaining(self, view: View) -> float:
        """Distance (m) left along the insertion direction from the tip to the target.

        Tip from the image when the needle is visible (mapped to FR3 base with the measured
        probe pose), else from proprioception; target from the (image-refined) plan.
        """
        tip = view.needle.position
        us = view.obs.ultrasound
        if us.contact.in_contact and us.needle.visible:
            probe_rot = quaternion.to_matrix(view.probe.quat)
            tip = image_point_to_frame(*us.needle.tip, probe_rot, view.probe.position)
        return float((view.obs.plan.target - tip) @ self._insert_direction)

    # -- probe: confirmation ----------------------------------------------------------------

    def _confirmation_views(self, view: View) -> list[np.ndarray]:
        """Probe goals that clear the inserted needle from the slice, to try in turn: on the
        side away from the needle, ``confirm_steps`` past the clearance, then the same on
        the other side, then back to the first."""
        c = self.config
        needle_elevation = float((view.needle.position - view.probe.position) @ ELEVATION)
        side = -np.sign(needle_elevation) or 1.0
        clear = max(0.0, c.needle_clearance - abs(needle_elevation))
        offsets = [side * (clear + o) for o in c.confirm_steps]
        goals = [self.probe_cmd + o * ELEVATION for o in offsets + [-o for o in offsets]]
        goals.append(goals[0].copy())  # none showed it: stay clear
        return goals

    def _confirm(self, view: View) -> None:
        """Dwell ``confirm_dwell`` frames at each confirmation view until ``confirm_frames``
        show the lesion at the plan (or the views run out), then (no pause) FINISHED."""
        c = self.config
        step = self._probe_step(c.scan_speed)
        self.probe_cmd, there = _toward(self.probe_cmd, self._confirm_goals[0], step)
        if not there:
            return
        self._dwell += 1
        self._streak += self._target_visible
        if self._streak >= c.confirm_frames or len(self._confirm_goals) == 1:
            self._hold_count = 0
            self._goto(Step.FINISHED, hesitate=False)
        elif self._dwell >= c.confirm_dwell:
            self._confirm_goals.pop(0)
            self._dwell = self._streak = 0

    def _finished(self, view: View) -> None:
        """Hold both tools; `done` counts the frames."""
        self._hold_count += 1

    # -- output -------------------------------------------------------------------------

    def _action(self) -> np.ndarray:
        """Commands plus tremor, as the 14-D action (needle converted to the Panda base)."""
        a = self._tremor_decay
        noise = self.rng.normal(size=(2, 3)) * self.tremor_std * np.sqrt(1 - a * a)
        self._tremor = a * self._tremor + noise
        probe_p = self.probe_cmd + self._tremor[0]
        needle = self._in_panda_base(Pose(self.needle_cmd + self._tremor[1], self.needle_quat))
        probe_q = quaternion.same_hemisphere(self._last_quats[0], self.probe_quat)
        needle_q = quaternion.same_hemisphere(self._last_quats[1], needle.quat)
        self._last_quats = (probe_q, needle_q)
        return np.concatenate((probe_p, probe_q, needle.position, needle_q))
