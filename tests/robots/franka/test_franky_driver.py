"""FrankyArmDriver against franky-sim servers (and, marked franka_hardware, the real FR3).

Tolerances were measured here (franky-control 2.0.0, franky-sim 1.0.4 with MuJoCo, 2 shared
CPU cores, the default 2500 N/m and 250 Nm/rad): after streaming a 17 mm / 5° offset of a
15 cm tool through a TargetQueue at 100 Hz, the tip rests 2.1–2.2 mm and 0.35–0.36° from
the target (Cartesian impedance has no integral action against the simulated joint
friction), so the tests allow 4 mm and 1°.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import franky
import numpy as np
import pytest
from arm_checks import (
    CONTROL_RATE,
    SECOND_SIM_HOST,
    SIM_HOST,
    flange_from_dh,
    fr3_config,
    hardware_ip,
    offset_goal,
    pose_errors,
    stream,
)

from lerobot_daiss.geometry import Pose, pose_to_transform
from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError, ArmMotionError
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.robots.franka.drivers import make_arm_driver
from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver

UNREACHABLE_HOST = "127.0.0.9"
"""A loopback address nothing listens on."""

POSITION_TOLERANCE = 0.004
"""m; see the module docstring."""
ROTATION_TOLERANCE = math.radians(1.0)

LINK_LOSS_DEADLINE = 1.5
"""s from a killed server to the driver's ArmConnectionError (libfranka's UDP timeout is 1 s)."""

FR3_HOME = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
"""franky-sim's initial joint positions (rad)."""

FR3_JOINT_LIMITS = np.array(
    [
        [-2.7437, 2.7437],
        [-1.7837, 1.7837],
        [-2.9007, 2.9007],
        [-3.0421, -0.1518],
        [-2.8065, 2.8065],
        [0.5445, 4.5169],
        [-3.0159, 3.0159],
    ]
)
"""rad, Franka's FR3 datasheet."""


@pytest.fixture(params=["franky-sim", pytest.param("hardware", marks=pytest.mark.franka_hardware)])
def fr3(request):
    """A connected FrankyArmDriver: on a franky-sim server, or the FR3 at $DAISS_FR3_IP."""
    if request.param == "franky-sim":
        yield request.getfixturevalue("sim_fr3")()[1]
        return
    driver = FrankyArmDriver(fr3_config(hardware_ip("DAISS_FR3_IP"), realtime=True))
    driver.connect()
    yield driver
    driver.disconnect()


@pytest.mark.timeout(60)
def test_connect_and_read_state(fr3, request):
    assert fr3.is_connected
    first = fr3.read_state()
    state = fr3.read_state()

    q = state.joint_positions
    assert q.shape == (7,) and np.isfinite(q).all()
    assert np.all(q >= FR3_JOINT_LIMITS[:, 0]) and np.all(q <= FR3_JOINT_LIMITS[:, 1])
    if "franky-sim" in request.node.callspec.id:
        np.testing.assert_allclose(q, FR3_HOME, atol=0.01)
    assert state.timestamp > first.timestamp

    # franky-sim's O_T_EE (its own FR3 model, sent as float32) and the DH reference
    # (test_franka_kinematics.py) agree to 1.0 µm and 2.4e-6 in the rotation entries
    # (measured here); 2e-5 still shows a DH entry 0.1 mm off. On the real FR3 (its
    # control box's own model, not checked here) the earlier 1 mm / 1e-3 stays.
    tolerance = 2e-5 if "franky-sim" in request.node.callspec.id else 1e-3
    base_T_flange = pose_to_transform(*state.flange)
    expected_flange = flange_from_dh(q)
    np.testing.assert_allclose(base_T_flange[:3, 3], expected_flange[:3, 3], atol=tolerance)
    np.testing.assert_allclose(base_T_flange[:3, :3], expected_flange[:3, :3], atol=tolerance)

    expected_tip = base_T_flange @ fr3.config.flange_to_tip_transform()
    np.testing.assert_allclose(pose_to_transform(*state.tool_tip), expected_tip, atol=1e-9)


@pytest.mark.timeout(60)
def test_small_tool_tip_offset_is_reached(fr3):
    start = fr3.read_state().tool_tip
    goal = offset_goal(start, [0.01, -0.01, 0.01], math.radians(5.0))

    call_times = stream([(fr3, goal)], duration=2.0)

    position_error, rotation_error = pose_errors(fr3.read_state().tool_tip, goal)
    print(
        f"tip error {position_error * 1e3:.2f} mm, {math.degrees(rotation_error):.3f}°; "
        f"command_tool_pose mean {np.mean(call_times) * 1e3:.3f} ms, "
        f"max {np.max(call_times) * 1e3:.3f} ms"
    )
    assert position_error < POSITION_TOLERANCE
    assert rotation_error < ROTATION_TOLERANCE
    assert np.mean(call_times) < 2e-3  # never blocks on the motion

    fr3.stop()
    assert pose_errors(fr3.read_state().tool_tip, goal)[0] < POSITION_TOLERANCE


@pytest.mark.timeout(90)
def test_two_arms_on_two_servers_are_driven_at_once(sim_fr3):
    _, probe = sim_fr3(SIM_HOST, "probe_arm")
    _, needle = sim_fr3(SECOND_SIM_HOST, "needle_arm")
    probe_goal = offset_goal(probe.read_state().tool_tip, [0.0, 0.015, -0.01], 0.0)
    needle_goal = offset_goal(needle.read_state().tool_tip, [-0.01, 0.0, 0.01], 0.05)

    stream([(probe, probe_goal), (needle, needle_goal)], duration=2.0)

    for driver, goal in ((probe, probe_goal), (needle, needle_goal)):
        position_error, rotation_error = pose_errors(driver.read_state().tool_tip, goal)
        assert position_error < POSITION_TOLERANCE, driver.name
        assert rotation_error < ROTATION_TOLERANCE, driver.name


@pytest.mark.franka_hardware
@pytest.mark.timeout(90)
def test_both_real_arms_are_driven_at_once():
    """Hardware twin of the two-server test: the FR3 through franky, the Panda through
    panda-python, each 1 cm along its own base x axis."""
    fr3_ip, panda_ip = hardware_ip("DAISS_FR3_IP"), hardware_ip("DAISS_PANDA_IP")
    probe = make_arm_driver(fr3_config(fr3_ip, realtime=True), "probe_arm")
    needle = make_arm_driver(
        FrankaArmConfig(ip=panda_ip, model="panda", realtime=True), "needle_arm"
    )
    probe.connect()
    needle.connect()
    try:
        goals = [
            (driver, offset_goal(driver.read_state().tool_tip, [0.01, 0.0, 0.0], 0.0))
            for driver in (probe, needle)
        ]
        stream(goals, duration=2.0)
        for driver, goal in goals:
            assert pose_errors(driver.read_state().tool_tip, goal)[0] < POSITION_TOLERANCE
    finally:
        probe.disconnect()
        needle.disconnect()


def stream_until_connection_error(driver, hold: Pose, since: float) -> ArmConnectionError:
    """Command ``hold`` at CONTROL_RATE until the driver raises; fails after 5 s."""
    with pytest.raises(ArmConnectionError) as raised:
        while time.monotonic() - since < 5.0:
            driver.command_tool_pose(hold)
            time.sleep(1.0 / CONTROL_RATE)
    return raised.value


def assert_refuses_after_loss(driver, hold: Pose) -> None:
    assert not driver.is_connected
    for refused in (lambda: driver.command_tool_pose(hold), driver.read_state):
        with pytest.raises(ArmConnectionError, match="connection lost"):
            refused()
    driver.disconnect()  # a no-op, not an error


@pytest.mark.parametrize("loss", ["kill", "freeze"], ids=["server-killed", "server-silent"])
@pytest.mark.timeout(60)
def test_lost_server_mid_stream_raises_connection_error(sim_fr3, loss):
    """A killed server (the kernel closes its sockets) or a silent one (SIGSTOP, as after a
    pulled cable): libfranka's NetworkException within its 1 s UDP timeout, or sooner."""
    server, driver = sim_fr3()
    hold = driver.read_state().tool_tip
    stream([(driver, hold)], duration=0.3)

    getattr(server, loss)()
    lost_at = time.monotonic()
    error = stream_until_connection_error(driver, hold, lost_at)
    detected_after = time.monotonic() - lost_at

    print(f"link loss detected after {detected_after:.3f} s: {error}")
    assert detected_after < LINK_LOSS_DEADLINE
    assert isinstance(error.__cause__, franky.NetworkException)
    assert f"probe_arm at {SIM_HOST}" in str(error)
    assert_refuses_after_loss(driver, hold)


@pytest.mark.timeout(60)
def test_server_silent_as_the_stream_starts_is_caught_by_the_watchdog(sim_fr3):
    """libfranka waits without a timeout for a motion to start; the driver's watchdog on the
    arm's clock reports the loss instead, and the stuck connection does not block it."""
    server, driver = sim_fr3()
    hold = driver.read_state().tool_tip
    driver.command_tool_pose(hold)
    server.freeze()
    lost_at = time.monotonic()

    error = stream_until_connection_error(driver, hold, lost_at)

    assert time.monotonic() - lost_at < LINK_LOSS_DEADLINE
    assert isinstance(error.__cause__, TimeoutError)
    assert "no state from the arm" in str(error)
    assert_refuses_after_loss(driver, hold)


@pytest.mark.parametrize("loss", ["kill", "freeze"], ids=["server-killed", "server-silent"])
@pytest.mark.timeout(60)
def test_lost_server_while_idle_raises_on_read(sim_fr3, loss):
    """Observing at 30 Hz without streaming: the first read may still return the last state
    buffered in the socket; a later one hits libfranka's 1 s UDP timeout."""
    server, driver = sim_fr3()
    driver.read_state()

    getattr(server, loss)()
    killed_at = time.monotonic()
    with pytest.raises(ArmConnectionError, match=re.escape(SIM_HOST)) as raised:
        while time.monotonic() - killed_at < 5.0:
            driver.read_state()
            time.sleep(1.0 / 30.0)
    assert time.monotonic() - killed_at < LINK_LOSS_DEADLINE
    assert isinstance(raised.value.__cause__, franky.NetworkException)
    assert not driver.is_connected


@pytest.mark.timeout(30)
def test_unreachable_address_fails_fast_naming_it():
    driver = FrankyArmDriver(fr3_config(UNREACHABLE_HOST, realtime=False))
    started = time.monotonic()
    with pytest.raises(
        ArmConnectionError, match=re.escape(f"probe_arm at {UNREACHABLE_HOST}")
    ) as raised:
        driver.connect()
    assert time.monotonic() - started < 1.0
    assert isinstance(raised.value.__cause__, franky.NetworkException)
    assert not driver.is_connected
    with pytest.raises(ArmConnectionError, match="not connected"):
        driver.command_tool_pose(Pose(np.array([0.4, 0.0, 0.4]), np.array([0.0, 1.0, 0.0, 0.0])))


@pytest.mark.timeout(30)
def test_silent_address_fails_within_two_seconds(silent_fci):
    driver = FrankyArmDriver(fr3_config(silent_fci, realtime=False))
    started = time.monotonic()
    with pytest.raises(
        ArmConnectionError, match=re.escape(f"probe_arm at {silent_fci}") + ".*timeout"
    ):
        driver.connect()
    assert time.monotonic() - started < 2.0


@pytest.mark.timeout(60)
def test_realtime_is_enforced_as_configured(franky_sim):
    """realtime=True connects on a PREEMPT_RT kernel and fails clearly on any other."""
    franky_sim(SIM_HOST)
    driver = FrankyArmDriver(fr3_config(SIM_HOST, realtime=True))
    if Path("/sys/kernel/realtime").exists():
        driver.connect()
        assert driver.is_connected
        driver.disconnect()
        return
    with pytest.raises(ArmConnectionError, match="realtime=False") as raised:
        driver.connect()
    assert isinstance(raised.value.__cause__, franky.RealtimeException)
    assert not driver.is_connected


REFLEX = 'libfranka: Move command aborted: motion aborted by reflex! ["cartesian_reflex"]'


@pytest.mark.parametrize(
    ("method", "vendor_error"),
    [
        ("join_motion", franky.ControlException(REFLEX)),
        ("move", franky.CommandException("libfranka: Move command rejected: command not possible")),
        ("move", franky.InvalidOperationException("libfranka: cannot start a second motion")),
    ],
    ids=["reflex-in-stream", "command-rejected", "invalid-operation"],
)
@pytest.mark.timeout(60)
def test_motion_errors_refuse_commands_until_recovered(sim_fr3, method, vendor_error):
    """franky's own exception types, raised from a monkeypatched franky.Robot method."""
    _, driver = sim_fr3()
    hold = driver.read_state().tool_tip
    if method == "join_motion":
        driver.command_tool_pose(hold)  # the stream runs; its thread reports the reflex

    def fail(*args, **kwargs):
        raise vendor_error

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(driver._connection, method, fail)
        with pytest.raises(ArmMotionError, match=re.escape(f"probe_arm at {SIM_HOST}")) as raised:
            driver.command_tool_pose(hold)
    assert raised.value.__cause__ is vendor_error

    assert driver.is_connected
    driver.read_state()  # the state stays readable
    with pytest.raises(ArmMotionError, match=r"call recover\(\)"):
        driver.command_tool_pose(hold)
    driver.recover()
    driver.command_tool_pose(hold)
    assert driver.is_streaming


@pytest.mark.timeout(60)
def test_network_error_from_franky_drops_the_connection(sim_fr3):
    _, driver = sim_fr3()
    hold = driver.read_state().tool_tip
    driver.command_tool_pose(hold)
    robot = driver._connection
    lost = franky.NetworkException("libfranka: UDP receive: Timeout")

    def fail(*args, **kwargs):
        raise lost

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(driver._connection, "join_motion", fail)
        with pytest.raises(ArmConnectionError, match="connection lost") as raised:
            driver.command_tool_pose(hold)
    assert raised.value.__cause__ is lost
    assert not driver.is_connected
    robot.move(franky.TorqueStopMotion(), asynchronous=True)  # the real stream still runs
    robot.join_motion(timeout=3.0)
