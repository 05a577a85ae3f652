"""DaissFollower with backend=franka against two franky-sim servers (libfranka protocol).

Both simulated arms are FR3s (franky-sim serves the FR3 only; the Panda driver has its own
tests against a fake panda_py); the follower does not care which model each arm is.
"""

import time

import numpy as np
import pytest
from arm_checks import PROBE_TOOL, SECOND_SIM_HOST, SIM_HOST
from fake_camera import FrameSourceCamera, FrameSourceCameraConfig
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_daiss import features
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.geometry import make_transform, quaternion
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig

pytestmark = pytest.mark.timeout(120)

FR3_T_PANDA = make_transform(
    quaternion.to_matrix(np.array([np.cos(np.radians(-70)), 0, 0, np.sin(np.radians(-70))])),
    np.array([1.0, 0.4, 0.0]),
)


def write_calibration(directory, robot_id="daiss"):
    BaseToBaseCalibration(
        fr3_T_panda=FR3_T_PANDA,
        flange_T_camera={"probe": np.eye(4), "needle": np.eye(4)},
        n_views={"probe": 12, "needle": 12},
    ).save(directory / f"{robot_id}.json")


def franka_config(tmp_path):
    cameras = {
        "ultrasound": FrameSourceCameraConfig(grey=0, width=64, height=48, fps=30),
        "overhead": FrameSourceCameraConfig(grey=1, width=32, height=24, fps=30),
    }
    return DaissFollowerConfig(
        backend="franka",
        calibration_dir=tmp_path,
        franka=FrankaFollowerConfig(
            probe_arm=FrankaArmConfig(ip=SIM_HOST, realtime=False, flange_to_tip=PROBE_TOOL),
            needle_arm=FrankaArmConfig(ip=SECOND_SIM_HOST, realtime=False),
            cameras=cameras,
            command_rate_hz=15.0,
            control_rate_hz=250.0,
            command_path=CommandPathConfig(workspace_world=((-1, -1, 0.05), (1.5, 1.5, 1.0))),
        ),
    )


@pytest.fixture
def robot(franky_sim, tmp_path):
    servers = (franky_sim(SIM_HOST), franky_sim(SECOND_SIM_HOST))
    write_calibration(tmp_path)
    follower = DaissFollower(franka_config(tmp_path))
    follower.connect()
    yield follower, servers
    FrameSourceCamera.failing.clear()
    if follower.is_connected:
        follower.disconnect()


def test_observes_and_moves_both_arms_through_the_command_path(robot):
    follower, _ = robot
    np.testing.assert_allclose(follower.base_to_base.fr3_T_panda, FR3_T_PANDA)
    obs = follower.get_observation()
    assert obs["ultrasound"].shape == (48, 64, 3) and obs["overhead"].shape == (24, 32, 3)
    assert obs["phase"] == 0.0  # a dark ultrasound image: no contact yet
    start = np.array([obs[n] for n in ("probe.x", "probe.y", "probe.z")])
    action = {n: obs[n] for n in features.action_names()}
    action["probe.z"] -= 0.02
    action["needle.x"] += 5.0  # far outside the box: clamped, and the clamped value returned
    for _ in range(30):
        sent = follower.send_action(action)
        time.sleep(1 / 15)
    assert sent["needle.x"] == pytest.approx(
        follower.backend.loop.pipeline.needle_workspace.upper[0]
    )
    end = follower.get_observation()
    moved = np.array([end[n] for n in ("probe.x", "probe.y", "probe.z")]) - start
    np.testing.assert_allclose(moved, [0.0, 0.0, -0.02], atol=0.006)


def test_a_killed_arm_server_disconnects_the_robot_and_commands_are_refused(robot):
    follower, (probe_server, _) = robot
    obs = follower.get_observation()
    action = {n: obs[n] for n in features.action_names()}
    probe_server.kill()
    # Until the control loop notices the lost link (libfranka's timeout, within 2 s), an
    # action is queued as usual. The probe driver then drops its connection (so the robot
    # reports is_connected False, and send_action raises DeviceNotConnectedError) just
    # before the loop records the ArmConnectionError that every submit raises again. So a
    # call meets, in this order: "queued", at most in a narrow race "loop error" (it passed
    # the connection check just before the drop, and reached submit after the record), then
    # "disconnected". Any other exception, or another order, fails the test.
    order = ("queued", "loop error", "disconnected")
    outcomes = []
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        try:
            follower.send_action(action)
            outcomes.append("queued")
        except ArmConnectionError as exc:
            assert exc.arm == "probe_arm" and "arm control loop stopped" in str(exc)
            assert exc.__cause__ is follower.backend.loop.error
            outcomes.append("loop error")
        except DeviceNotConnectedError:
            outcomes.append("disconnected")
            break
        time.sleep(0.05)
    assert outcomes[-1] == "disconnected", outcomes
    assert outcomes == sorted(outcomes, key=order.index), outcomes
    assert not follower.is_connected
    loop_error = follower.backend.loop.error
    assert isinstance(loop_error, ArmConnectionError) and loop_error.arm == "probe_arm"
    with pytest.raises(DeviceNotConnectedError):
        follower.send_action(action)
    with pytest.raises(DeviceNotConnectedError):
        follower.hold()


def probe_position(follower) -> np.ndarray:
    return follower.backend.arms["probe"].read_state().tool_tip.position


def test_hold_keeps_the_last_target_until_the_next_action(robot):
    follower, _ = robot
    obs = follower.get_observation()
    start = np.array([obs[n] for n in ("probe.x", "probe.y", "probe.z")])
    action = {n: obs[n] for n in features.action_names()}
    action["probe.z"] -= 0.02
    follower.send_action(action)
    heading = follower.backend.targets()
    for _ in range(15):  # 1 s of holds, as lerobot-rollout sends while the policy waits
        follower.hold()
        time.sleep(1 / 15)
    held = follower.backend.targets()
    for before, after in zip(heading, held, strict=True):
        np.testing.assert_array_equal(after.position, before.position)
        np.testing.assert_array_equal(after.quat, before.quat)
    np.testing.assert_allclose(probe_position(follower), start - [0, 0, 0.02], atol=0.006)

    action["probe.z"] += 0.02  # the next action moves the arm again
    for _ in range(15):
        follower.send_action(action)
        time.sleep(1 / 15)
    np.testing.assert_allclose(probe_position(follower), start, atol=0.006)


def test_a_failing_camera_is_named_and_the_arms_keep_holding(robot):
    follower, _ = robot
    obs = follower.get_observation()
    held = np.array([obs[n] for n in ("probe.x", "probe.y", "probe.z")])
    FrameSourceCamera.failing.add("1")
    with pytest.raises(RuntimeError, match="camera 'overhead' failed"):
        follower.get_observation()
    time.sleep(0.5)
    state = follower.backend.arms["probe"].read_state()
    np.testing.assert_allclose(state.tool_tip.position, held, atol=0.003)
    FrameSourceCamera.failing.clear()
    assert follower.get_observation()["overhead"].shape == (24, 32, 3)


def test_without_a_calibration_the_franka_backend_refuses_to_run(franky_sim, tmp_path):
    franky_sim(SIM_HOST)
    franky_sim(SECOND_SIM_HOST)
    follower = DaissFollower(franka_config(tmp_path))
    follower.connect(calibrate=False)
    try:
        with pytest.raises(RuntimeError, match="no base-to-base calibration"):
            follower.get_observation()
    finally:
        follower.disconnect()
