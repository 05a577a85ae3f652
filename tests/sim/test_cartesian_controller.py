"""Tool-tip pose targets → joints via mink IK, checked in the simulated physics."""

import mujoco
import numpy as np
import pytest

from lerobot_daiss.sim.cartesian_controller import CartesianController
from lerobot_daiss.sim.scene import DaissScene

MAX_POSITION_ERROR_M = 0.3e-3
MAX_ANGLE_ERROR_DEG = 0.1


def rotated(quaternion, axis, angle):
    """``quaternion`` turned by ``angle`` (rad) about ``axis`` (same frame)."""
    turn = np.empty(4)
    mujoco.mju_axisAngle2Quat(turn, np.asarray(axis, dtype=float), angle)
    out = np.empty(4)
    mujoco.mju_mulQuat(out, turn, quaternion)
    return out


def matrix_quaternion(rotation):
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(rotation).reshape(9))
    return quaternion


def angle_between_deg(q1, q2):
    difference = np.empty(3)
    mujoco.mju_subQuat(difference, q1, q2)
    return np.degrees(np.linalg.norm(difference))


def tracking_errors(scene, arm, target):
    position, quaternion = scene.tool_pose(arm)
    return np.linalg.norm(position - target[0]), angle_between_deg(quaternion, target[1])


def needle_in_plane_pose(scene, angle_to_surface_deg, entry_x=0.03, advance=-0.01):
    """Needle pose in the Panda base frame: point ``advance`` (m) along its axis past an
    entry point ``entry_x`` (m) along the phantom's x axis, tilted towards the phantom
    centre at ``angle_to_surface_deg`` in the phantom's x-z plane."""
    world_T_phantom = scene.world_T_phantom()
    tilt = np.deg2rad(90.0 - angle_to_surface_deg)
    z = np.array([-np.sin(tilt), 0.0, -np.cos(tilt)])
    y = np.array([0.0, -1.0, 0.0])
    rotation = world_T_phantom[:3, :3] @ np.column_stack([np.cross(y, z), y, z])
    entry = world_T_phantom[:3, :3] @ np.array([entry_x, 0.0, 0.0]) + world_T_phantom[:3, 3]
    position = entry + advance * rotation[:, 2]
    base_T_world = np.linalg.inv(scene.world_T_base("needle"))
    return (
        base_T_world[:3, :3] @ position + base_T_world[:3, 3],
        matrix_quaternion(base_T_world[:3, :3] @ rotation),
    )


def probe_on_phantom_pose(scene, depth=0.001):
    """Probe face ``depth`` (m) into the phantom top centre, beam down, array along x."""
    world_T_phantom = scene.world_T_phantom()
    rotation = world_T_phantom[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    position = world_T_phantom[:3, 3] - depth * world_T_phantom[:3, 2]
    return position, matrix_quaternion(rotation)


def move_linearly(controller, goals, ticks):
    """Drive each arm from its current pose to ``goals[arm]`` over ``ticks`` ticks."""
    starts = {arm: controller.scene.tool_pose(arm) for arm in goals}
    for k in range(1, ticks + 1):
        alpha = k / ticks
        targets = {}
        for arm, (p_goal, q_goal) in goals.items():
            p_start, q_start = starts[arm]
            q_goal = q_goal if np.dot(q_start, q_goal) >= 0 else -q_goal
            q = (1 - alpha) * q_start + alpha * q_goal
            targets[arm] = ((1 - alpha) * p_start + alpha * p_goal, q / np.linalg.norm(q))
        controller.step(targets)


@pytest.fixture
def scene():
    s = DaissScene()
    yield s
    s.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_held_targets_are_tracked_to_sub_millimetre_in_the_physics(scene, seed):
    scene.reset(seed=seed)
    controller = CartesianController(scene)
    rng = np.random.default_rng(seed)
    targets = {}
    for arm in ("probe", "needle"):
        position, quaternion = scene.tool_pose(arm)
        axis = rng.normal(size=3)
        targets[arm] = (
            position + rng.uniform(-0.03, 0.03, size=3),
            rotated(quaternion, axis / np.linalg.norm(axis), np.deg2rad(8.0)),
        )
    for _ in range(90):
        controller.step(targets)
    for _ in range(30):
        controller.step(targets)
        for arm, target in targets.items():
            position_error, angle_error = tracking_errors(scene, arm, target)
            assert position_error <= MAX_POSITION_ERROR_M, arm
            assert angle_error <= MAX_ANGLE_ERROR_DEG, arm


@pytest.mark.parametrize("angle_to_surface_deg", [30.0, 45.0, 60.0])
def test_probe_on_phantom_and_in_plane_needle_approach_are_reachable_with_margin(
    scene, angle_to_surface_deg
):
    controller = CartesianController(scene)
    goals = {
        "probe": probe_on_phantom_pose(scene),
        "needle": needle_in_plane_pose(scene, angle_to_surface_deg),
    }
    move_linearly(controller, goals, 120)
    for _ in range(60):
        controller.step(goals)
    for arm, goal in goals.items():
        position_error, angle_error = tracking_errors(scene, arm, goal)
        # The probe presses 1 mm into the gel, so its servo yields a little under load.
        tolerance = 0.5e-3 if arm == "probe" else MAX_POSITION_ERROR_M
        assert position_error <= tolerance, arm
        assert angle_error <= MAX_ANGLE_ERROR_DEG, arm
        low, high = scene.joint_limits(arm)
        q = scene.joint_positions(arm)
        assert np.minimum(q - low, high - q).min() > 0.2, arm


def test_unreachable_targets_keep_joint_commands_within_limits(scene):
    controller = CartesianController(scene)
    far = {
        "probe": (np.array([2.0, 1.0, 1.5]), np.array([1.0, 0.0, 0.0, 0.0])),
        "needle": (np.array([-1.5, 0.5, -0.5]), np.array([0.0, 0.0, 1.0, 0.0])),
    }
    for _ in range(120):
        commands = controller.solve(far)
        for arm, q in commands.items():
            low, high = scene.joint_limits(arm)
            assert np.all(np.isfinite(q))
            assert np.all(q >= low - 1e-9) and np.all(q <= high + 1e-9), arm


def test_an_arm_without_a_target_keeps_its_command(scene):
    controller = CartesianController(scene)
    ready = scene.joint_targets("needle")
    position, quaternion = scene.tool_pose("probe")
    for _ in range(10):
        controller.step({"probe": (position + [0.0, 0.0, 0.02], quaternion)})
    np.testing.assert_array_equal(scene.joint_targets("needle"), ready)
    assert scene.tool_pose("probe")[0][2] > position[2] + 0.01


def test_commanded_tool_pose_is_the_ik_model_pose(scene):
    controller = CartesianController(scene)
    target = scene.tool_pose("needle")
    target = (target[0] + [0.01, 0.0, 0.0], target[1])
    for _ in range(60):
        controller.step({"needle": target})
    commanded, _ = controller.commanded_tool_pose("needle")
    assert np.linalg.norm(commanded - target[0]) < 1e-5


def test_control_period_must_be_a_whole_number_of_physics_steps(scene):
    assert CartesianController(scene).physics_steps_per_tick == 10
    with pytest.raises(ValueError, match="physics"):
        CartesianController(scene, control_rate_hz=70.0)


@pytest.mark.parametrize("arm", ["probe", "needle"])
def test_every_joint_lags_a_joint_ramp_by_the_same_time(scene, arm):
    """Each joint servo leads its reference by `servo_lead` (its own lag minus the fastest
    joint's), so on a ramp every joint trails by the same time, the fastest joint's lag.
    Without the lead the lags are the servos' own, 12-35 ms (joint 2 the slowest), and a
    straight tool path bends (tests/control/test_workspace_overshoot.py, tilted cases)."""
    from lerobot_daiss.sim.scene import servo_lead

    scene.reset()
    actuators = scene._ctrl[arm]
    m = scene.model
    kp = m.actuator_gainprm[actuators, 0]
    own_lag = (-m.actuator_biasprm[actuators, 2] + m.dof_damping[scene._dof[arm]]) / kp
    lead = servo_lead(m, actuators)
    np.testing.assert_allclose(lead + own_lag.min(), own_lag)  # what the lead is
    assert own_lag.max() > 2.5 * own_lag.min()  # the servos alone lag by different times

    start = scene.joint_targets(arm)
    speed = np.full(7, 0.2)  # rad/s, every joint; 0.3 s of ramp: ~0.06 rad
    for k in range(1, 181):  # 180 physics steps of 1/600 s
        scene.set_joint_targets(arm, start + speed * k * scene.timestep, speed)
        scene.step()
    lag_s = (scene.joint_targets(arm) - scene.joint_positions(arm)) / speed
    # Steady ramp of a linear servo: lag = (kv + d)/kp − lead = the fastest joint's lag,
    # less one physics step (each step's reference is the one at its end). 0.3 s is ≥ 8
    # settling times (≈ 35 ms); inertia couplings of a 0.06 rad move: below 1.5 ms.
    # Without the lead the spread is own_lag's, 23 ms.
    np.testing.assert_allclose(lag_s, own_lag.min() - scene.timestep, atol=1.5e-3)
    assert np.ptp(lag_s) < 1.5e-3
