"""Both arms' command path: workspace clamp and target queue per arm, one collision gate.

`submit` takes commands at the command rate (teleoperation or policy); `tick` runs at the
control rate and returns the pair the arms execute. A rejected command (NaN/inf, a zero or
too short quaternion, wrong shape) raises ValueError and changes nothing: the arms keep
heading to, then hold, their last accepted targets.

A goal the collision gate blocks is kept, not dropped. While the gate holds an arm on its
last safe target, the arm's queue keeps its goal and restarts its segment from the held
pose every tick, so the arm resumes toward the goal as soon as its next step is safe,
without a new command, and never jumps (it moves on from where it was held, from rest and
within the speed caps). A new command replaces the goal, as always. Why: whoever commands a pose, a
clinician or a policy, expects it to be reached once it is safe to; dropping the goal
would leave the arm silently short until a new command, which never comes when a policy
sends one goal and waits, or while the Robot holds. Each `TickResult` says which arm is held
this tick (``*_blocked``) and whose goal is still to be reached (``*_pending``); the gate
counts the held ticks (``blocked_count``, ``probe_blocked_count``,
``needle_blocked_count``). The gate plans no detour: arms whose straight paths block each
other (sent through each other) both wait, flagged every tick, until a new command moves
one of them.

Allocation: in steady state `submit` and `tick` allocate nothing, the collision gate's
`filter` included (tests/control/test_tick_allocations.py): commands are validated into
plain floats, the queues keep plain floats, and the poses and results they return are
buffers the pipeline and the gate reuse.
`TickResult` (and its poses) stay as they are until the next tick and `SubmitResult`
until the next submit: copy what you keep (`TickResult.copy`, `Pose.copy`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lerobot_daiss.control.collision_gate import (
    CollisionGate,
    check_capsules,
    check_length,
    check_segment,
)
from lerobot_daiss.control.limits import FR3_CARTESIAN_LIMITS, PANDA_CARTESIAN_LIMITS
from lerobot_daiss.control.target_queue import (
    FACE_DECELERATION,
    RESUME_ACCELERATION,
    TargetQueue,
)
from lerobot_daiss.control.workspace import WorkspaceLimits
from lerobot_daiss.geometry.pose import Pose, pose_floats
from lerobot_daiss.geometry.transform import check_rigid_transform, invert_transform


@dataclass(slots=True)
class SubmitResult:
    """The targets `DualArmCommandPipeline.submit` queued; the pipeline reuses this object
    and its poses, so it holds until the next submit."""

    probe: Pose
    """The probe target queued (after clamping), FR3 base frame."""
    needle: Pose
    """The needle target queued (after clamping), Panda base frame."""
    probe_clamped: bool
    needle_clamped: bool


@dataclass(slots=True)
class TickResult:
    """What the arms execute in one control period (`DualArmCommandPipeline.tick`); the
    pipeline updates this one object every tick (its poses too): use it before the next
    tick, or keep a `copy`."""

    probe: Pose
    """Probe tool-tip target to execute (FR3 base frame)."""
    needle: Pose
    """Needle tool-tip target to execute (Panda base frame)."""
    d_min: float
    """Centre-segment distance (m) of the executed pair, ≥ 2r + c."""
    probe_blocked: bool
    """The gate holds the probe on its last safe target this tick; its goal is kept."""
    needle_blocked: bool
    """The gate holds the needle on its last safe target this tick; its goal is kept."""
    probe_pending: bool
    """The probe has not reached its goal (``probe_queue.goal``) yet: it is on its way, or
    held and will resume."""
    needle_pending: bool
    """The needle has not reached its goal (``needle_queue.goal``) yet."""

    def copy(self) -> TickResult:
        """This result with its poses in new arrays, for keeping across ticks."""
        return replace(self, probe=self.probe.copy(), needle=self.needle.copy())


class _GateSlots:
    """Two pose buffers of one arm, so that the pose the collision gate holds is never
    overwritten.

    The gate keeps the last pose it executed for each arm, by reference, and returns it
    for as long as it holds that arm. Each tick the queue writes its target into `free`,
    the buffer the gate does not hold; when the gate executes it, the buffers swap roles.
    """

    def __init__(self) -> None:
        self.free = Pose.buffer()
        self._other = Pose.buffer()

    def executed(self, pose: Pose) -> None:
        """The gate executed ``pose`` (and now holds it)."""
        if pose is self.free:
            self.free, self._other = self._other, self.free


class DualArmCommandPipeline:
    """Command path of the two arms; targets in each arm's base frame."""

    def __init__(
        self,
        probe_queue: TargetQueue,
        needle_queue: TargetQueue,
        probe_workspace: WorkspaceLimits,
        needle_workspace: WorkspaceLimits,
        gate: CollisionGate,
    ):
        self.probe_queue = probe_queue
        self.needle_queue = needle_queue
        self.probe_workspace = probe_workspace
        self.needle_workspace = needle_workspace
        probe_queue.workspace = probe_workspace  # each queue comes to rest at its box's faces
        needle_queue.workspace = needle_workspace
        self.gate = gate
        self.clamped_commands = 0
        self._probe_slots, self._needle_slots = _GateSlots(), _GateSlots()
        self._submitted = SubmitResult(Pose.buffer(), Pose.buffer(), False, False)
        probe, needle = probe_queue.current, needle_queue.current
        self._ticked = TickResult(probe, needle, float("nan"), False, False, False, False)
        gate.reset(probe, needle)

    def reset(self, probe: Pose, needle: Pose) -> None:
        """Hold the measured poses (e.g. after connecting or an episode reset)."""
        probe = Pose.checked(*probe, name="probe")
        needle = Pose.checked(*needle, name="needle")
        self.gate.reset(probe, needle)
        self.probe_queue.reset(probe)
        self.needle_queue.reset(needle)

    def submit(self, probe: Pose, needle: Pose) -> SubmitResult:
        """Validate both commands, clamp them to their workspaces, queue them.

        Nothing is queued unless both are valid. The result is reused (module docstring).
        """
        probe_position, probe_quat = pose_floats(probe.position, probe.quat, "probe command")
        needle_position, needle_quat = pose_floats(needle.position, needle.quat, "needle command")
        probe_position, probe_clamped = self.probe_workspace.clamp_floats(probe_position)
        needle_position, needle_clamped = self.needle_workspace.clamp_floats(needle_position)
        submitted = self._submitted
        submitted.probe.write(probe_position, probe_quat)
        submitted.needle.write(needle_position, needle_quat)
        submitted.probe_clamped, submitted.needle_clamped = probe_clamped, needle_clamped
        self.probe_queue.push_floats(probe_position, probe_quat)
        self.needle_queue.push_floats(needle_position, needle_quat)
        if probe_clamped or needle_clamped:  # (adding 0 would still make a new int)
            self.clamped_commands += probe_clamped + needle_clamped
        return submitted

    def tick(
        self, probe_measured: Pose | None = None, needle_measured: Pose | None = None
    ) -> TickResult:
        """One control period: interpolate both arms, then gate the pair.

        ``probe_measured`` (FR3 base), ``needle_measured`` (Panda base): the arms' measured
        tool-tip poses now, over whose lag the gate sweeps the targets (`CollisionGate`);
        None: that arm is taken to be on its target.

        A blocked arm's queue keeps its goal and restarts its segment from the pose it holds
        (module docstring), so it resumes from where it is: executed targets move
        continuously (at most the speed cap per tick) and cannot jump through the other arm.
        The result is reused (module docstring).
        """
        probe_queue, needle_queue = self.probe_queue, self.needle_queue
        probe_slots, needle_slots = self._probe_slots, self._needle_slots
        probe, needle = probe_queue.step(probe_slots.free), needle_queue.step(needle_slots.free)
        result = self.gate.filter(probe, needle, probe_measured, needle_measured)
        probe_slots.executed(result.probe)
        needle_slots.executed(result.needle)
        if result.probe_blocked:
            probe_queue.resume_from(result.probe)
        if result.needle_blocked:
            needle_queue.resume_from(result.needle)
        ticked = self._ticked
        ticked.probe, ticked.needle, ticked.d_min = result.probe, result.needle, result.d_min
        ticked.probe_blocked, ticked.needle_blocked = result.probe_blocked, result.needle_blocked
        ticked.probe_pending = not probe_queue.settled
        ticked.needle_pending = not needle_queue.settled
        return ticked


PROBE_HEAD_CAPSULES = tuple(
    (x, -0.009, -0.003, x, 0.009, -0.003, 0.00425)
    for x in (-0.021, -0.015, -0.009, -0.003, 0.003, 0.009, 0.015, 0.021)
) + tuple((x, -0.009, -0.015, x, 0.009, -0.015, 0.015) for x in (-0.012, 0.012))
"""The probe head (``probe_head`` in sim_assets/fr3.xml: 48 × 18 × 24 mm, x × y × z, from
the face z = 0 back to z = −24 mm, probe tool-tip frame), in capsules along the elevation
axis y (±9 mm), each covering one cell of the head's x–z section: eight 6 × 6 mm cells
along the face (radius 4.25 mm, 1.25 mm at most past the face or the sides), two
24 × 18 mm cells behind them (radius 15 mm, up to the face, 3 mm past the sides). Small
cells at the face's edges, where the in-plane needle passes: a corner cell's capsule
reaches at most ≈ 0.15 mm farther toward a needle at 30–60° than the head's edge."""

NEEDLE_SHAFT_CAPSULES = ((0.0, 0.0, -0.0006, 0.0, 0.0, -0.12, 0.0006),)
"""The needle shaft (``needle_shaft`` in sim_assets/panda.xml: 12 cm, radius 0.6 mm,
needle tool-tip frame)."""


@dataclass
class CommandPathConfig:
    """Speed caps, workspace box and collision capsules of the command path (SI units).

    Collision model (`CollisionGate`): per arm an arm cylinder (its distal segment, the
    tool's mount and the parts of the tool close to it, radius r) and tool capsules (the
    rest of the tool). Between an arm cylinder and anything of the other arm the gate keeps
    ``collision_clearance``; between the two tools' capsules ``tool_clearance``.
    """

    max_linear_speed: float = 0.25
    """Target-queue speed caps (m/s, rad/s), at most Franka's limits."""
    max_angular_speed: float = 1.0
    face_deceleration: float = FACE_DECELERATION
    """Deceleration (m/s²) at which a tool tip comes to rest at a workspace face
    (`TargetQueue`): lower keeps the arm's overshoot past the face smaller, higher lets it
    travel at full speed closer to the face."""
    resume_acceleration: float = RESUME_ACCELERATION
    """Acceleration (m/s²) from rest of a tool tip the collision gate held (`TargetQueue`):
    its first step after the hold is short enough to pass the gate beside the other arm."""
    workspace_world: tuple[tuple[float, ...], tuple[float, ...]] = (
        (0.3, -0.25, 0.02),
        (0.7, 0.3, 0.45),
    )
    """Lower and upper corner of the box (FR3 base frame, m) both tool tips must stay in;
    the needle arm gets the box around its corners in the Panda base frame. The far face
    (x = 0.7 m) is inside both arms' reach with the tools pointing down, so each stops at
    it within 0.5 mm (tests/control/test_workspace_overshoot.py)."""
    collision_radius: float = 0.02
    """Radius r of each arm cylinder (m); arm cylinders closer than 2r + clearance are held."""
    collision_clearance: float = 0.01
    """Clearance c (m) between an arm cylinder and any capsule of the other arm."""
    probe_segment: tuple[tuple[float, ...], ...] = ((0.0, 0.0, -0.024), (0.0, 0.0, -0.2))
    """Probe arm cylinder's centre segment in the probe tool-tip frame (m): from the top of
    the head (z = −24 mm) to the hand; it holds the probe body (``fr3.xml``: 24 × 20 × 90 mm
    above the head, ≤ 15.7 mm from the axis)."""
    needle_segment: tuple[tuple[float, ...], ...] = ((0.0, 0.0, -0.13), (0.0, 0.0, -0.3))
    """Needle arm cylinder's centre segment in the needle tool-tip frame (m): holder to hand;
    it holds the holder (``panda.xml``: 24 × 24 × 20 mm) and the hub (radius 4 mm)."""
    probe_tool: tuple[tuple[float, ...], ...] = PROBE_HEAD_CAPSULES
    """Probe tool capsules, rows ``(x0, y0, z0, x1, y1, z1, radius)`` (m) in the probe
    tool-tip frame (origin at the face centre, +z the beam, +x the array, +y the elevation
    axis): the head (`PROBE_HEAD_CAPSULES`). Empty: the probe is its arm cylinder only."""
    needle_tool: tuple[tuple[float, ...], ...] = NEEDLE_SHAFT_CAPSULES
    """Needle tool capsules, rows as ``probe_tool``, in the needle tool-tip frame (origin at
    the point, +z along the needle): the shaft (`NEEDLE_SHAFT_CAPSULES`)."""
    tool_clearance: float = 0.0
    """Clearance (m) between a probe tool capsule and a needle tool capsule. Not c: the
    in-plane insertion takes the shaft about a millimetre under the edge of the probe's face
    (1.1–2.8 mm over the scripted clinician's seeds 0–10), so the tools' capsules are only
    kept from touching."""

    approach_margin: float = 0.003
    """Margin (m) a command bringing the tools closer must keep beyond c on the arm-cylinder
    pairs, so that an arm the gate holds can always move off again (`CollisionGate`)."""

    collision_gate: bool = True
    """False: the gate executes every pair and checks nothing, to measure what it prevents
    (``daiss-safety-eval --no-gate``); the model above is still validated."""

    def __post_init__(self) -> None:
        for name in ("face_deceleration", "resume_acceleration"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number of m/s², got {value}")
        self.gate_arguments()  # raises ValueError naming a bad collision field

    def gate_arguments(self) -> dict:
        """The `CollisionGate` arguments of these fields (all but ``fr3_T_panda``),
        validated: ValueError naming the field."""
        return {
            "probe_segment": check_segment(self.probe_segment, "probe_segment"),
            "needle_segment": check_segment(self.needle_segment, "needle_segment"),
            "radius": check_length(self.collision_radius, "collision_radius"),
            "clearance": check_length(self.collision_clearance, "collision_clearance"),
            "probe_tool": check_capsules(self.probe_tool, "probe_tool"),
            "needle_tool": check_capsules(self.needle_tool, "needle_tool"),
            "tool_clearance": check_length(self.tool_clearance, "tool_clearance"),
            "approach_margin": check_length(self.approach_margin, "approach_margin"),
            "enabled": bool(self.collision_gate),
        }

    def gate(self, fr3_T_panda: np.ndarray) -> CollisionGate:
        """The collision gate of these fields, with the base-to-base transform (4×4)."""
        return CollisionGate(fr3_T_panda=fr3_T_panda, **self.gate_arguments())

    def without_gate(self) -> CommandPathConfig:
        """These settings with the gate off (``collision_gate=False``): it never blocks."""
        return replace(self, collision_gate=False)

    def build(
        self,
        probe: Pose,
        needle: Pose,
        fr3_T_panda: np.ndarray,
        control_rate_hz: float,
        command_rate_hz: float,
    ) -> DualArmCommandPipeline:
        """The pipeline holding the measured ``probe`` (FR3 base) and ``needle`` (Panda
        base) poses, with queues stepped at ``control_rate_hz`` and fed at
        ``command_rate_hz``."""
        fr3_T_panda = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        dt, command_dt = 1.0 / control_rate_hz, 1.0 / command_rate_hz
        lower, upper = (np.asarray(v, float) for v in self.workspace_world)
        corners = np.array(np.meshgrid(*zip(lower, upper, strict=True))).reshape(3, -1).T
        panda_T_fr3 = invert_transform(fr3_T_panda)
        in_panda = corners @ panda_T_fr3[:3, :3].T + panda_T_fr3[:3, 3]
        speeds = (self.max_linear_speed, self.max_angular_speed)
        braking = {
            "face_deceleration": self.face_deceleration,
            "resume_acceleration": self.resume_acceleration,
        }
        return DualArmCommandPipeline(
            TargetQueue(probe, dt, command_dt, *speeds, FR3_CARTESIAN_LIMITS, **braking),
            TargetQueue(needle, dt, command_dt, *speeds, PANDA_CARTESIAN_LIMITS, **braking),
            WorkspaceLimits(lower, upper),
            WorkspaceLimits(in_panda.min(axis=0), in_panda.max(axis=0)),
            self.gate(fr3_T_panda),
        )
