"""Tool-tip pose targets → joint position commands for both simulated arms (mink IK).

Each arm has its own differential-IK problem on its own MJCF (``fr3.xml`` /
``panda.xml`` loaded alone, so the model's world frame IS that arm's base frame and the
targets need no transform). One tick of the controller, at ``control_rate_hz``:

1. per arm, one ``mink.solve_ik`` QP (solver ``daqp``): a ``FrameTask`` on the tool-tip
   site, a low-cost ``PostureTask`` towards the ready pose for the redundant (null-space)
   direction, ``ConfigurationLimit`` (joint limits) and ``VelocityLimit``
   (`IK_JOINT_SPEED`, below Franka's published joint speed limits: one 15 Hz frame moves
   a joint by at most `IK_JOINT_SPEED` / 15 Hz = 0.1 rad);
2. the velocity is integrated over the tick in the controller's own IK configuration
   (open loop: the IK state is not reset to the measured joints, so a held target
   converges exactly and servo lag does not wind up);
3. the scene's joint position servos are driven along a straight line in joint space from
   the previous command to the new one, over the tick's physics steps, with that line's
   velocity as feed-forward (`scene.servo_lead`), so all joints lag it by the same time
   and the tool stays on its path.

Why 60 Hz IK rather than IK every physics step: one tick costs two small QPs, about
0.2 ms for both arms (``benchmarks/sim_ik.py``); at 60 Hz that is 4 solve pairs per 15 Hz
policy step instead of 40, and the joint-space interpolation keeps the servo targets smooth at
the physics rate. 60 Hz divides both the policy rate (15 Hz) and the physics rate
(600 Hz) exactly.

Poses are ``(position m, quaternion wxyz)`` in the arm's base frame.
"""

from __future__ import annotations

from collections.abc import Mapping

import mink
import mujoco
import numpy as np

from lerobot_daiss.sim.scene import ARM_SPECS, N_ARM_JOINTS, DaissScene, sim_assets_dir

Pose = tuple[np.ndarray, np.ndarray]

JOINT_SPEED_LIMITS = {
    "fr3": (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
    "panda": (2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
}
"""Franka's published maximum joint speeds (rad/s)."""

IK_JOINT_SPEED = 1.5
"""Joint speed cap (rad/s) of the IK, every joint of both arms: 69 % of the slowest
published Franka joint speed (Panda joints 1-4, 2.175 rad/s).

At Franka's full speeds a joint could move 0.145-0.35 rad in one 15 Hz frame. When a joint
reaches its limit while the tool is turning (e.g. Panda joint 6 as the needle tilts to
30 deg from the Panda side), the task falls on joints with less leverage for that rotation,
and at full speed they swung 0.4 rad in three frames (joints 1, 3, 7). With the cap a
frame moves a joint by at most 0.1 rad and the arm lags its target instead; the scripted
clinician's fastest turns (needle alignment, up to 1.9 rad/s at the Panda's wrist) lag
by a few mm for a moment."""


def ik_joint_speeds(robot: str) -> np.ndarray:
    """Per-joint speed limits (rad/s) the IK enforces for ``robot`` (``"fr3"``/``"panda"``):
    Franka's published limits, capped at `IK_JOINT_SPEED`."""
    return np.minimum(np.asarray(JOINT_SPEED_LIMITS[robot], dtype=float), IK_JOINT_SPEED)


POSTURE_COST = 1e-3
"""Cost of the ready-pose posture task relative to the tool-tip task (cost 1 per m, rad).

The posture task competes with the tool-tip task, so it biases the converged tool pose;
at 1e-3 the bias stays at a few micrometres (1e-2 gave 0.1-0.2 mm)."""


class _ArmIK:
    """Differential IK of one arm on its own model (world = the arm's base frame)."""

    def __init__(self, arm: str) -> None:
        spec = ARM_SPECS[arm]
        model = mujoco.MjModel.from_xml_path(str(sim_assets_dir() / spec.mjcf_file))
        self.configuration = mink.Configuration(model)
        self.tool_task = mink.FrameTask(
            frame_name=spec.tip_site,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=1.0,
        )
        self.posture_task = mink.PostureTask(model, cost=POSTURE_COST)
        self.posture_task.set_target(np.array(spec.ready_q))
        speeds = ik_joint_speeds(spec.robot)
        self.limits = [
            mink.ConfigurationLimit(model),
            mink.VelocityLimit(model, {f"joint{i + 1}": speeds[i] for i in range(N_ARM_JOINTS)}),
        ]

    def sync(self, q: np.ndarray) -> None:
        self.configuration.update(q)

    def solve(self, target: Pose, dt: float) -> np.ndarray:
        position, quaternion = target
        quaternion = np.asarray(quaternion, dtype=float)
        self.tool_task.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3(quaternion / np.linalg.norm(quaternion)), np.asarray(position)
            )
        )
        velocity = mink.solve_ik(
            self.configuration,
            [self.tool_task, self.posture_task],
            dt,
            solver="daqp",
            limits=self.limits,
        )
        self.configuration.integrate_inplace(velocity, dt)
        return self.configuration.q.copy()

    def tool_pose(self) -> Pose:
        """Tool-tip pose of the IK configuration (base frame)."""
        pose = self.configuration.get_transform_frame_to_world(self.tool_task.frame_name, "site")
        return pose.translation().copy(), pose.rotation().wxyz.copy()


class CartesianController:
    """Drives a :class:`DaissScene` from tool-tip pose targets, one control tick at a time."""

    def __init__(self, scene: DaissScene, control_rate_hz: float = 60.0) -> None:
        self.scene = scene
        self.control_dt = 1.0 / control_rate_hz
        steps = self.control_dt / scene.timestep
        self.physics_steps_per_tick = round(steps)
        if abs(steps - self.physics_steps_per_tick) > 1e-6 or self.physics_steps_per_tick < 1:
            raise ValueError(
                f"control period {self.control_dt} s is not a whole number of physics "
                f"steps ({scene.timestep} s)"
            )
        self._ik = {arm: _ArmIK(arm) for arm in ARM_SPECS}
        self.reset()

    def reset(self) -> None:
        """Restart from the scene's measured joints (call after ``scene.reset``)."""
        for arm, ik in self._ik.items():
            ik.sync(self.scene.joint_positions(arm))

    def solve(self, targets: Mapping[str, Pose]) -> dict[str, np.ndarray]:
        """One IK tick: new joint position commands (rad) per arm.

        ``targets`` maps ``"probe"``/``"needle"`` to a tool-tip pose in that arm's base
        frame; an arm left out keeps its current command.
        """
        commands = {}
        for arm, ik in self._ik.items():
            if arm in targets:
                commands[arm] = ik.solve(targets[arm], self.control_dt)
            else:
                commands[arm] = ik.configuration.q.copy()
        return commands

    def step(self, targets: Mapping[str, Pose]) -> None:
        """One control tick: solve the IK, then run the tick's physics steps.

        The servo references move linearly in joint space from the previous command to the
        new one over the ``physics_steps_per_tick`` steps, at that line's velocity.
        """
        start = {arm: self.scene.joint_targets(arm) for arm in self._ik}
        goal = self.solve(targets)
        velocity = {arm: (goal[arm] - start[arm]) / self.control_dt for arm in self._ik}
        n = self.physics_steps_per_tick
        for k in range(1, n + 1):
            alpha = k / n
            for arm in self._ik:
                self.scene.set_joint_targets(
                    arm, start[arm] + alpha * (goal[arm] - start[arm]), velocity[arm]
                )
            self.scene.step()

    def commanded_tool_pose(self, arm: str) -> Pose:
        """Tool-tip pose (base frame) of the current joint command, per the IK model."""
        return self._ik[arm].tool_pose()
