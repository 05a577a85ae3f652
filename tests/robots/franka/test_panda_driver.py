"""PandaArmDriver: the real panda-python against loopback servers, its logic against a faked
``panda_py.Panda``, and (marked franka_hardware) the real Panda.

panda-python 1.1.1 from PyPI bundles libfranka 0.9.2, which cannot talk to franky-sim
(franky-sim speaks the FR3's protocol version 10; libfranka 0.9.2 rejects its state
messages with "incorrect object size"). So the streaming logic is tested against
`FakePanda`: a minimal stand-in for ``panda_py.Panda`` and its ``CartesianImpedance``
controller whose arm jumps to each commanded pose. The fake's measured ``O_T_EE`` comes from
panda-python's own forward kinematics (``panda_py.fk``), never from the DH table in
arm_checks that the tests check the driver's flange against (that table is itself checked
against hand-derived poses in test_franka_kinematics.py).
"""

from __future__ import annotations

import math
import re
import socket
import sys
import time

import numpy as np
import pytest
from arm_checks import (
    PANDA_JOINT_LIMITS,
    PANDA_PY_HAND,
    SIM_HOST,
    flange_from_dh,
    hardware_ip,
    offset_goal,
    pose_errors,
    stream,
)

from lerobot_daiss.geometry import pose_to_transform, quaternion, transform_to_pose
from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError, ArmMotionError
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.robots.franka.drivers import make_arm_driver
from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver
from lerobot_daiss.robots.franka.panda_driver import PandaArmDriver, import_panda_py

panda_py = import_panda_py()  # with its controllers and libfranka submodules
PANDA_PY_FK = panda_py.fk
"""panda-python's forward kinematics (C++): ``O_T_EE`` for the `PANDA_PY_HAND` end effector."""

FAKE_HOST = "127.0.0.4"
"""Where a bare TCP listener stands in for the Panda's FCI port (the driver probes it)."""

NEEDLE_TOOL = [
    0.0,
    0.0,
    0.25,
    math.cos(math.radians(-22.5)),
    0.0,
    0.0,
    math.sin(math.radians(-22.5)),
]
"""A needle guide 25 cm beyond the flange, turned −45° about the flange z axis."""

PANDA_START = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
"""panda-python's start posture (rad)."""

HAND = np.array(
    [
        [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
        [-math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.1034],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""``F_T_EE`` of the Franka Hand, as Desk configures it."""

POSITION_TOLERANCE = 0.004
"""m, on the real Panda: as measured for the FR3 on franky-sim (test_franky_driver.py)."""
ROTATION_TOLERANCE = math.radians(1.0)

REFLEX = 'libfranka: Move command aborted: motion aborted by reflex! ["cartesian_reflex"]'
UDP_TIMEOUT = "libfranka: UDP receive: Timeout"


def column_major(matrix) -> list[float]:
    return np.asarray(matrix).ravel(order="F").tolist()


class FakeDuration:
    def __init__(self, seconds: float):
        self.seconds = seconds

    def to_sec(self) -> float:
        return self.seconds


class FakeState:
    """The libfranka RobotState fields the driver reads."""

    def __init__(self, q, base_T_ee, clock: float):
        self.q = list(q)
        self.O_T_EE = column_major(base_T_ee)
        self.F_T_EE = column_major(HAND)
        self.time = FakeDuration(clock)


class FakeCartesianImpedance:
    """Records its gains; each ``set_control`` moves the fake arm there."""

    def __init__(self, impedance, damping_ratio=1.0, nullspace_stiffness=0.5, filter_coeff=1.0):
        self.impedance = np.asarray(impedance)
        self.nullspace_stiffness = nullspace_stiffness
        self.panda: FakePanda | None = None
        self.controls: list[tuple[np.ndarray, np.ndarray]] = []

    def set_control(self, position, orientation, q_nullspace=None):
        position, orientation = np.asarray(position), np.asarray(orientation)
        self.controls.append((position, orientation))
        self.panda.base_T_ee = pose_to_transform(position, np.roll(orientation, 1))


class FakePanda:
    """``panda_py.Panda`` reduced to what the driver calls; the last instance is ``latest``."""

    latest: FakePanda | None = None

    def __init__(self, hostname, name="panda", realtime_config=None):
        self.hostname = hostname
        self.realtime_config = realtime_config
        self.move_joints(PANDA_START)
        self.clock = 0.0
        self.clock_running = True
        self.collision_behavior = None
        self.controller = None
        self.error: Exception | None = None
        self.recoveries = 0
        FakePanda.latest = self

    def move_joints(self, q) -> None:
        """Put the arm at joints ``q`` (rad): ``O_T_EE`` by panda-python's kinematics, with
        its end effector swapped for the configured `HAND`."""
        self.q = np.array(q, dtype=float)
        self.base_T_ee = PANDA_PY_FK(self.q) @ np.linalg.inv(PANDA_PY_HAND) @ HAND

    def get_robot(self):
        return self

    def set_collision_behavior(self, *thresholds):
        self.collision_behavior = thresholds

    def get_state(self):
        if self.clock_running:
            self.clock += 0.001
        return FakeState(self.q, self.base_T_ee, self.clock)

    def start_controller(self, controller):
        controller.panda = self
        self.controller = controller

    def stop_controller(self):
        self.controller = None

    def is_moving(self):
        return self.controller is not None

    def raise_error(self):
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def recover(self):
        self.recoveries += 1

    def fail(self, message: str):
        """What panda-python does when libfranka ends the control loop with an error."""
        self.controller = None
        self.error = RuntimeError(message)


@pytest.fixture
def fake_fci():
    """A TCP listener on FAKE_HOST:1337 (the kernel completes the driver's probe)."""
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((FAKE_HOST, 1337))
    listener.listen(8)
    yield FAKE_HOST
    listener.close()


@pytest.fixture
def fake_panda_py(monkeypatch, fake_fci):
    """panda_py with ``Panda`` and ``controllers.CartesianImpedance`` faked (see the module
    docstring); everything else (e.g. ``libfranka.RealtimeConfig``) is the real module."""
    monkeypatch.setattr(panda_py, "Panda", FakePanda)
    monkeypatch.setattr(panda_py.controllers, "CartesianImpedance", FakeCartesianImpedance)
    return fake_fci


def needle_config(ip: str, realtime: bool, **overrides) -> FrankaArmConfig:
    return FrankaArmConfig(
        ip=ip, model="panda", realtime=realtime, flange_to_tip=NEEDLE_TOOL, **overrides
    )


@pytest.fixture(
    params=["fake-panda_py", pytest.param("hardware", marks=pytest.mark.franka_hardware)]
)
def panda(request):
    """A connected PandaArmDriver: on the faked panda_py, or the Panda at $DAISS_PANDA_IP."""
    if request.param == "fake-panda_py":
        yield request.getfixturevalue("connected_fake")
        return
    driver = PandaArmDriver(needle_config(hardware_ip("DAISS_PANDA_IP"), realtime=True))
    driver.connect()
    yield driver
    driver.disconnect()


@pytest.fixture
def connected_fake(fake_panda_py):
    """A connected PandaArmDriver on the faked panda_py (not realtime)."""
    driver = PandaArmDriver(needle_config(fake_panda_py, realtime=False))
    driver.connect()
    yield driver
    driver.disconnect()


@pytest.fixture
def streaming_fake(connected_fake):
    """`connected_fake` streaming its measured tool pose; returns the driver and that pose."""
    hold = connected_fake.read_state().tool_tip
    connected_fake.command_tool_pose(hold)
    return connected_fake, hold


@pytest.mark.timeout(60)
def test_connect_and_read_state(panda, request):
    state = panda.read_state()
    q = state.joint_positions
    assert q.shape == (7,) and np.isfinite(q).all()
    assert np.all(q >= PANDA_JOINT_LIMITS[:, 0]) and np.all(q <= PANDA_JOINT_LIMITS[:, 1])

    # The flange is O_T_EE · F_T_EE⁻¹. On the fake, O_T_EE is panda-python's FK, which
    # equals the DH reference to float precision (test_franka_kinematics.py): a wrong
    # table or a wrong composition in the driver shows far above 1e-9. On the real Panda
    # (its control box's own model, not checked here) the earlier 1 mm / 1e-3 stays.
    fake = request.node.callspec.params["panda"] == "fake-panda_py"
    base_T_flange = pose_to_transform(*state.flange)
    np.testing.assert_allclose(base_T_flange, flange_from_dh(q), atol=1e-9 if fake else 1e-3)
    expected_tip = base_T_flange @ panda.config.flange_to_tip_transform()
    np.testing.assert_allclose(pose_to_transform(*state.tool_tip), expected_tip, atol=1e-9)


@pytest.mark.timeout(60)
def test_small_tool_tip_offset_is_reached(panda, request):
    goal = offset_goal(panda.read_state().tool_tip, [0.01, 0.01, -0.01], math.radians(5.0))
    stream([(panda, goal)], duration=2.0)
    position_error, rotation_error = pose_errors(panda.read_state().tool_tip, goal)
    if request.node.callspec.params["panda"] == "fake-panda_py":
        # The queue covers 17.3 mm at 0.05 m/s and 5° at 0.5 rad/s in 35 of its 200 ticks
        # (counted, not timed), in steps of 0.5 mm (< max_position_error), and the fake arm
        # jumps to each target: the tip ends on the goal up to float rounding.
        assert position_error < 1e-9 and rotation_error < 1e-7
        return
    assert position_error < POSITION_TOLERANCE
    assert rotation_error < ROTATION_TOLERANCE


@pytest.mark.timeout(30)
def test_read_state_is_the_dh_flange_across_the_joint_space(connected_fake):
    """The fake arm put at 50 joint configurations: each read gives those joints and the
    DH reference's flange (see `test_connect_and_read_state` for the tolerance)."""
    rng = np.random.default_rng(0)
    for q in rng.uniform(PANDA_JOINT_LIMITS[:, 0], PANDA_JOINT_LIMITS[:, 1], size=(50, 7)):
        FakePanda.latest.move_joints(q)
        state = connected_fake.read_state()
        np.testing.assert_array_equal(state.joint_positions, q)
        np.testing.assert_allclose(pose_to_transform(*state.flange), flange_from_dh(q), atol=1e-9)
        expected_tip = flange_from_dh(q) @ connected_fake.config.flange_to_tip_transform()
        np.testing.assert_allclose(pose_to_transform(*state.tool_tip), expected_tip, atol=1e-9)


@pytest.mark.timeout(30)
def test_connect_sets_collision_behaviour_and_realtime(fake_panda_py):
    driver = PandaArmDriver(needle_config(fake_panda_py, realtime=True))
    driver.connect()
    fake = FakePanda.latest
    assert fake.hostname == fake_panda_py
    assert fake.realtime_config == panda_py.libfranka.RealtimeConfig.kEnforce
    torque, _, force, _ = fake.collision_behavior
    assert torque == [driver.config.collision_torque_threshold] * 7
    assert force == [driver.config.collision_force_threshold] * 6


@pytest.mark.timeout(30)
def test_commands_are_the_flange_frame_target_scalar_last(connected_fake):
    driver = connected_fake
    goal = offset_goal(driver.read_state().tool_tip, [0.005, 0.0, 0.0], 0.02)
    driver.command_tool_pose(goal)

    controller = FakePanda.latest.controller
    np.testing.assert_allclose(
        np.diag(controller.impedance), [2500.0] * 3 + [250.0] * 3
    )  # the config's defaults
    position, orientation = controller.controls[-1]
    expected = (
        pose_to_transform(*goal) @ np.linalg.inv(driver.config.flange_to_tip_transform()) @ HAND
    )
    expected_position, expected_quat = transform_to_pose(expected)
    np.testing.assert_allclose(position, expected_position, atol=1e-12)
    assert quaternion.angle_between(np.roll(orientation, 1), expected_quat) < 1e-9


@pytest.mark.timeout(30)
def test_a_far_target_is_bounded_to_the_force_limit(connected_fake):
    driver = connected_fake
    measured = transform_to_pose(FakePanda.latest.base_T_ee)
    driver.command_tool_pose(offset_goal(driver.read_state().tool_tip, [0.05, -0.05, 0.0], 0.5))

    position, orientation = FakePanda.latest.controller.controls[-1]
    offset = position - measured[0]
    np.testing.assert_allclose(np.abs(offset[:2]), driver.config.max_position_error, atol=1e-9)
    angle = quaternion.angle_between(measured[1], np.roll(orientation, 1))
    assert angle == pytest.approx(driver.config.max_rotation_error)


@pytest.mark.timeout(30)
def test_stop_ends_the_controller_and_the_next_command_starts_one(streaming_fake):
    driver, hold = streaming_fake
    first = FakePanda.latest.controller
    driver.stop()
    assert not FakePanda.latest.is_moving() and not driver.is_streaming
    driver.stop()  # a no-op once stopped

    driver.command_tool_pose(hold)
    assert FakePanda.latest.controller is not first and driver.is_streaming


@pytest.mark.timeout(30)
def test_an_error_reported_at_stop_is_the_motion_fault(streaming_fake):
    """panda-python keeps its control thread's last error until ``raise_error``."""
    driver, hold = streaming_fake
    FakePanda.latest.error = RuntimeError(REFLEX)
    with pytest.raises(ArmMotionError, match="stopping failed"):
        driver.stop()
    assert driver.is_connected and not driver.is_streaming
    with pytest.raises(ArmMotionError, match=r"call recover\(\)"):
        driver.command_tool_pose(hold)


@pytest.mark.timeout(30)
def test_lost_link_in_the_control_thread_disconnects(streaming_fake):
    driver, hold = streaming_fake

    FakePanda.latest.fail(UDP_TIMEOUT)
    with pytest.raises(ArmConnectionError, match=re.escape(f"needle_arm at {FAKE_HOST}")) as raised:
        driver.command_tool_pose(hold)
    assert str(raised.value.__cause__) == UDP_TIMEOUT
    assert not driver.is_connected
    with pytest.raises(ArmConnectionError, match="connection lost"):
        driver.read_state()


@pytest.mark.timeout(30)
def test_reflex_refuses_commands_until_recovered(streaming_fake):
    driver, hold = streaming_fake

    FakePanda.latest.fail(REFLEX)
    driver.read_state()  # the state stays readable; the reflex is kept as the fault
    with pytest.raises(ArmMotionError, match="reflex") as raised:
        driver.command_tool_pose(hold)
    assert str(raised.value.__cause__) == REFLEX
    assert driver.is_connected
    driver.recover()
    assert FakePanda.latest.recoveries == 1
    driver.command_tool_pose(hold)
    assert FakePanda.latest.is_moving()


@pytest.mark.timeout(30)
def test_a_stopped_robot_clock_is_a_lost_link(streaming_fake):
    driver, hold = streaming_fake

    FakePanda.latest.clock_running = False
    stopped_at = time.monotonic()
    with pytest.raises(ArmConnectionError, match="no state from the arm"):
        while time.monotonic() - stopped_at < 5.0:
            driver.command_tool_pose(hold)
            time.sleep(0.01)
    assert time.monotonic() - stopped_at < 1.5
    assert not driver.is_connected


@pytest.mark.timeout(30)
def test_make_arm_driver_picks_the_driver_and_each_refuses_the_other_model():
    fr3, panda = FrankaArmConfig(ip="172.16.0.2"), needle_config("172.16.0.3", realtime=True)
    assert isinstance(make_arm_driver(fr3, "probe_arm"), FrankyArmDriver)
    assert isinstance(make_arm_driver(panda, "needle_arm"), PandaArmDriver)
    for driver_type, config in ((PandaArmDriver, fr3), (FrankyArmDriver, panda)):
        with pytest.raises(ValueError, match=r"got model=.*make_arm_driver"):
            driver_type(config)


@pytest.mark.timeout(30)
def test_missing_panda_python_names_the_franka_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "panda_py", None)
    with pytest.raises(ImportError, match=re.escape("lerobot_robot_daiss[franka]")):
        make_arm_driver(needle_config("172.16.0.3", realtime=True), "needle_arm")


@pytest.mark.timeout(60)
def test_real_panda_python_on_franky_sim_reports_the_protocol_mismatch(franky_sim):
    """The real panda-python (libfranka 0.9.2) against a real FR3-protocol server."""
    franky_sim(SIM_HOST)
    driver = PandaArmDriver(needle_config(SIM_HOST, realtime=False))
    started = time.monotonic()
    with pytest.raises(ArmConnectionError, match="incorrect object size") as raised:
        driver.connect()
    assert time.monotonic() - started < 5.0
    assert "libfranka 0.9.2" in str(raised.value)
    assert not driver.is_connected


@pytest.mark.timeout(30)
def test_real_panda_python_unreachable_address_fails_fast():
    driver = PandaArmDriver(needle_config("127.0.0.9", realtime=False))
    started = time.monotonic()
    with pytest.raises(ArmConnectionError, match=re.escape("needle_arm at 127.0.0.9")):
        driver.connect()
    assert time.monotonic() - started < 1.0


@pytest.mark.timeout(30)
def test_real_panda_python_silent_address_fails_within_connect_timeout(silent_fci):
    """libfranka 0.9.2 alone would wait 60 s here."""
    driver = PandaArmDriver(needle_config(silent_fci, realtime=False, connect_timeout=1.0))
    started = time.monotonic()
    with pytest.raises(ArmConnectionError, match=re.escape("port 1337 (no answer within 1.0 s)")):
        driver.connect()
    assert time.monotonic() - started < 1.5
