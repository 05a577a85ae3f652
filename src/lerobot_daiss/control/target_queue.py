"""Target queue: absolute targets in at any rate, smooth targets out at the control rate.

Each new target starts a segment from the pose last emitted (so nothing jumps when a
target arrives mid-interpolation) to the new target; position is LERPed and orientation
SLERPed (hemisphere-consistent, `SlerpArc`) over ``max(command_period, distance / v_max,
angle / ω_max)``. Along a segment the interpolation parameter α only grows to 1, so the
output never overshoots the target, and no control step moves faster than the caps.

Braking at the workspace faces. Given its arm's `workspace` box (`DualArmCommandPipeline`
gives each queue its own), the queue heads for a face no faster than the speed from which
it can stop at that face decelerating at ``face_deceleration`` (`braking_speed`), so a
target clamped onto a face is reached at rest. Without it the output arrived at the face
at full speed and stopped dead, a step of the velocity to zero, and the arm following it
overshot the face by 2–4 mm at 0.25 m/s (tests/control/test_workspace_overshoot.py). The
braking shortens α's step, never leaves the segment, and only slows the output.

Starting from a hold. `resume_from` (the collision gate held the arm) restarts from rest:
the output's speed caps ramp up from 0 at ``resume_acceleration`` (the angular cap in
proportion), instead of the segment's first step being a full-speed one. The gate charges
each step's length against the clearance (the arm may stray by its whole lag), so an arm
held closer to the other than one full-speed step (4.2 mm at 60 Hz) could never move off
again, even straight away from it: ``daiss-safety-eval`` had 8 of 200 manoeuvres end held.
The first step after a hold is ``a·Δt²`` (0.17 mm at 0.6 m/s², 60 Hz).

Allocation: `push_validated`, `resume_from` and `step` allocate nothing. The state is
plain floats and `step` writes into a pose buffer (the queue's own, or ``out``).
"""

from __future__ import annotations

import math

from lerobot_daiss.control.limits import PANDA_CARTESIAN_LIMITS, CartesianSpeedLimits
from lerobot_daiss.control.workspace import WorkspaceLimits
from lerobot_daiss.geometry.pose import Floats3, Pose, pose_floats
from lerobot_daiss.geometry.quaternion import Floats4
from lerobot_daiss.geometry.slerp import SlerpArc

FACE_DECELERATION = 0.6
"""Default deceleration (m/s²) of the output coming to rest at a workspace face. Far below
Franka's Cartesian limits (Panda 13, FR3 9 m/s²): what sets it is how closely the arm
follows its target (the bound is derived in tests/control/test_workspace_overshoot.py).
From the sim's 0.25 m/s cap, braking starts 52 mm before a face."""

RESUME_ACCELERATION = 0.6
"""Default acceleration (m/s²) of the output's speed cap from rest after a hold
(`TargetQueue.resume_from`): full speed (0.25 m/s) after 0.42 s."""


class TargetQueue:
    """Interpolates one arm's tool-tip targets (arm base frame) to the control rate."""

    def __init__(
        self,
        start: Pose,
        control_period: float,
        command_period: float,
        max_linear_speed: float | None = None,
        max_angular_speed: float | None = None,
        ceiling: CartesianSpeedLimits = PANDA_CARTESIAN_LIMITS,
        workspace: WorkspaceLimits | None = None,
        face_deceleration: float = FACE_DECELERATION,
        resume_acceleration: float = RESUME_ACCELERATION,
    ):
        """Periods in s; speed caps in m/s and rad/s, default and upper bound ``ceiling``;
        ``workspace``: the box whose faces the output brakes for (None: no braking);
        ``face_deceleration`` and ``resume_acceleration`` in m/s²."""
        for name, value in (
            ("control_period", control_period),
            ("command_period", command_period),
            ("face_deceleration", face_deceleration),
            ("resume_acceleration", resume_acceleration),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number (SI units), got {value}")
        self.control_period = float(control_period)
        self.command_period = float(command_period)
        self.max_linear_speed = _checked_speed(
            "max_linear_speed", max_linear_speed, ceiling.linear, "m/s"
        )
        self.max_angular_speed = _checked_speed(
            "max_angular_speed", max_angular_speed, ceiling.angular, "rad/s"
        )
        self.workspace = workspace
        """The box (arm base frame) whose faces the output comes to rest at; None: none."""
        self.face_deceleration = float(face_deceleration)
        self.resume_acceleration = float(resume_acceleration)
        self._arc = SlerpArc((1.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        self._output = Pose.buffer()
        self.reset(start)

    def reset(self, pose: Pose) -> None:
        """Hold ``pose``: no segment in progress."""
        position, quat = pose
        position, quat = pose_floats(position, quat, "start")
        self._position: Floats3 = position
        """Emitted by the last `step` (m)."""
        self._quat: Floats4 = quat
        self._start: Floats3 = position
        """The segment: from ``_start`` by ``_offset`` (m) to the goal; rotation on ``_arc``."""
        self._offset: Floats3 = (0.0, 0.0, 0.0)
        self._goal_position: Floats3 = position
        self._goal_quat: Floats4 = quat
        self._arc.aim(quat, quat)
        self._alpha = 1.0
        """How far along the segment the output is, 0 → 1."""
        self._d_alpha = 1.0
        """α's step per control period at the speed caps."""
        self._length = 0.0
        self._angle = 0.0
        """The segment's length (m) and rotation angle (rad)."""
        self._ramp_speed = math.inf
        """The linear speed cap (m/s) while restarting from a hold; inf: not restarting."""

    @property
    def current(self) -> Pose:
        """The pose emitted by the last `step` (or the start pose), in new arrays."""
        return Pose.buffer().write(self._position, self._quat)

    @property
    def goal(self) -> Pose:
        """The latest target pushed, in new arrays (its quaternion in the hemisphere of
        the pose its segment started from)."""
        return Pose.buffer().write(self._goal_position, self._goal_quat)

    @property
    def settled(self) -> bool:
        """True once the emitted pose has reached the latest target."""
        return self._alpha >= 1.0

    def push(self, target: Pose) -> None:
        """Start moving from the current emitted pose to ``target``; ValueError on a
        NaN/inf or zero-length target, which then changes nothing."""
        position, quat = target
        position, quat = pose_floats(position, quat, "target")
        self._aim(position, quat)

    def push_validated(self, target: Pose) -> None:
        """`push` for a target already validated (by `Pose.checked`, or a `Pose.buffer`
        written from `pose_floats`); allocates nothing."""
        position, quat = target.floats()
        self._aim(position, quat)

    def push_floats(self, position: Floats3, quat: Floats4) -> None:
        """`push` for a target already validated into plain floats (`pose_floats`: m, unit
        quaternion); allocates nothing."""
        self._aim(position, quat)

    def resume_from(self, pose: Pose) -> None:
        """Head for the same goal again, from ``pose`` (a validated pose: where the collision
        gate holds the arm). The segment restarts there, from rest (module docstring), so
        the emitted poses stay continuous and within the caps; the goal is kept. Allocates
        nothing."""
        self._position, self._quat = pose.floats()
        self._ramp_speed = 0.0
        self._aim(self._goal_position, self._goal_quat)

    def step(self, out: Pose | None = None) -> Pose:
        """Advance one control period and return the interpolated target, written into
        ``out`` (a `Pose.buffer`) or, by default, into the queue's own buffer. The pose
        returned is overwritten by the next `step` into the same buffer: copy it to keep
        it. Allocates nothing."""
        if self._alpha < 1.0:
            self._advance()
        return (self._output if out is None else out).write(self._position, self._quat)

    def _aim(self, position: Floats3, quat: Floats4) -> None:
        """Start a segment from the pose last emitted to ``position``, ``quat``."""
        sx, sy, sz = self._position
        tx, ty, tz = position
        ox, oy, oz = tx - sx, ty - sy, tz - sz
        arc = self._arc
        arc.aim(self._quat, quat)
        distance = math.sqrt(ox * ox + oy * oy + oz * oz)
        angle = 2.0 * arc.theta  # rotation angle is twice the quaternion arc
        duration = _larger(
            self.command_period,
            _larger(distance / self.max_linear_speed, angle / self.max_angular_speed),
        )
        self._start = self._position
        self._offset = (ox, oy, oz)
        self._goal_position = position
        self._goal_quat = arc.end_wxyz
        self._alpha = 0.0
        self._d_alpha = self.control_period / duration
        self._length = distance
        self._angle = angle

    def _advance(self) -> None:
        """α's step: at the caps, shortened to brake for the faces ahead and, restarting
        from a hold, to the ramping speed cap."""
        d_alpha = self._d_alpha
        if self.workspace is not None:
            d_alpha = _smaller(d_alpha, self._braking_step())
        if self._ramp_speed < self.max_linear_speed:
            d_alpha = _smaller(d_alpha, self._ramp_step())
        alpha = _smaller(1.0, self._alpha + d_alpha)
        self._alpha = alpha
        if alpha >= 1.0:
            self._position, self._quat = self._goal_position, self._goal_quat
            return
        sx, sy, sz = self._start
        ox, oy, oz = self._offset
        self._position = (sx + alpha * ox, sy + alpha * oy, sz + alpha * oz)
        self._quat = self._arc.wxyz_at(alpha)

    def _ramp_step(self) -> float:
        """The largest α step within the ramping caps, which grow by ``resume_acceleration
        · Δt`` (the angular one in proportion) per step; the ramp ends at the caps."""
        dt = self.control_period
        speed = self._ramp_speed + self.resume_acceleration * dt
        self._ramp_speed = speed if speed < self.max_linear_speed else math.inf
        step = math.inf
        if self._length > 0.0:
            step = speed * dt / self._length
        if self._angle > 0.0:
            turn = speed / self.max_linear_speed * self.max_angular_speed * dt / self._angle
            step = _smaller(step, turn)
        return step

    def _braking_step(self) -> float:
        """The largest α step with which, on every axis, the output heads for the face
        ahead no faster than `braking_speed` for its distance to that face."""
        ox, oy, oz = self._offset
        px, py, pz = self._position
        bx, by, bz = self.workspace.bounds
        rest = 1.0 - self._alpha
        return _smaller(
            self._axis_braking_step(ox, px, bx, rest),
            _smaller(
                self._axis_braking_step(oy, py, by, rest),
                self._axis_braking_step(oz, pz, bz, rest),
            ),
        )

    def _axis_braking_step(
        self, offset: float, position: float, bounds: tuple[float, float], rest: float
    ) -> float:
        """α step for one axis: over α ∈ [0, 1] the segment moves ``offset`` (m) along it,
        ``rest`` of α is left, the output is at ``position`` and the box's faces at
        ``bounds`` (lower, upper)."""
        if offset == 0.0:
            return math.inf
        if offset > 0.0:
            size, to_face = offset, bounds[1] - position
        else:
            size, to_face = -offset, position - bounds[0]
        # At least what is left to the goal on this axis: a goal on the face is reached
        # even when rounding puts the output a hair beyond it.
        distance = _larger(to_face, rest * size)
        speed = braking_speed(distance, self.face_deceleration, self.control_period)
        return speed * self.control_period / size


def braking_speed(distance: float, deceleration: float, period: float) -> float:
    """The highest speed (m/s) from which steps of ``period`` (s), each slower by
    ``deceleration · period`` (m/s², s), stop within ``distance`` (m).

    Such a stop covers ``d = v²/(2a) + v·Δt/2``, so ``v = √(2ad + (aΔt/2)²) − aΔt/2``: the
    discrete-time form of ``v = √(2ad)``. An output held to this speed at every tick slows
    by exactly ``a·Δt`` per tick and arrives with a last step below ``a·Δt²``.
    """
    if distance <= 0.0:
        return 0.0
    half = 0.5 * deceleration * period
    return math.sqrt(2.0 * deceleration * distance + half * half) - half


def _smaller(a: float, b: float) -> float:
    """``min(a, b)`` for two floats; the builtin makes an iterator (an allocation) per call."""
    return a if a <= b else b


def _larger(a: float, b: float) -> float:
    """``max(a, b)`` for two floats, without the builtin's allocation."""
    return a if a >= b else b


def _checked_speed(name: str, value: float | None, ceiling: float, unit: str) -> float:
    if value is None:
        return float(ceiling)
    if not (math.isfinite(value) and 0.0 < value <= ceiling):
        raise ValueError(f"{name} must be in (0, {ceiling}] {unit} (the Franka limit), got {value}")
    return float(value)
