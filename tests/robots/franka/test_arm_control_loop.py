"""DualArmControlLoop: against fake drivers (contract, error propagation) and against two
franky-sim FR3 servers (targets reached; a killed server stops both arms).

The franky-sim tests drive two FR3s, one standing in for the Panda (panda-python cannot talk
to franky-sim, see test_panda_driver.py); its base is placed 1 m along the FR3's y axis.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest
from arm_checks import SECOND_SIM_HOST, SIM_HOST, offset_goal, pose_errors

from lerobot_daiss.control import (
    CollisionGate,
    DualArmCommandPipeline,
    TargetQueue,
    UnsafeStartError,
    WorkspaceLimits,
)
from lerobot_daiss.geometry import Pose, make_transform, quaternion
from lerobot_daiss.robots.franka import arm_control_loop
from lerobot_daiss.robots.franka.arm_control_loop import DEFAULT_CONTROL_RATE, DualArmControlLoop
from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError, ArmMotionError, ArmState

MAX_LINEAR_SPEED = 0.05
"""m/s, the target queues' cap in these tests."""
MAX_ANGULAR_SPEED = 0.5
"""rad/s."""

FR3_T_PANDA = make_transform(np.eye(3), [0.0, 1.0, 0.0])
"""The needle arm's base 1 m along the probe arm's y axis (m)."""

TOOL_SEGMENT = [[0.0, 0.0, 0.0], [0.0, 0.0, -0.2]]
"""Centre segment of each tool's bounding cylinder, tool-tip frame (m)."""

DOWN = np.array([0.0, 1.0, 0.0, 0.0])
"""Tool z axis pointing down (scalar-first)."""

PROBE_MEASURED = Pose(np.array([0.45, 0.05, 0.30]), DOWN)
"""Where the fake probe arm's tip is (FR3 base frame)."""
NEEDLE_MEASURED = Pose(
    np.array([0.35, -0.10, 0.40]),
    quaternion.multiply([math.cos(0.2), 0.0, 0.0, math.sin(0.2)], DOWN),
)
"""Where the fake needle arm's tip is (Panda base frame)."""


def make_pipeline(rate: float = DEFAULT_CONTROL_RATE) -> DualArmCommandPipeline:
    """Both arms' pipeline with queues at ``rate`` (Hz), a 2 m box, a 4 cm cylinder gate."""

    def queue() -> TargetQueue:
        return TargetQueue(
            PROBE_MEASURED,  # a placeholder: start() resets to the measured poses
            control_period=1.0 / rate,
            command_period=1.0 / 30.0,
            max_linear_speed=MAX_LINEAR_SPEED,
            max_angular_speed=MAX_ANGULAR_SPEED,
        )

    box = WorkspaceLimits([-1.0, -1.0, -0.2], [1.0, 1.0, 1.2])
    gate = CollisionGate(TOOL_SEGMENT, TOOL_SEGMENT, 0.04, 0.02, FR3_T_PANDA)
    return DualArmCommandPipeline(queue(), queue(), box, box, gate)


def wait_for(condition, timeout: float = 5.0) -> bool:
    """Poll ``condition`` until it holds (True) or ``timeout`` s pass (False)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


class FakeArm:
    """An ArmDriver stand-in whose tip jumps to each command; ``failure``, once set, is raised
    by the next command (an ArmConnectionError disconnects it, as a driver does)."""

    def __init__(
        self,
        name: str,
        tool_tip: Pose,
        command_time: float = 0.0,
        slow_commands: frozenset[int] | None = None,
        sleep=time.sleep,
    ):
        self.name = name
        self.tool_tip = tool_tip
        self.command_time = command_time
        """s each command takes (each of ``slow_commands``, if given)."""
        self.slow_commands = slow_commands
        """Indices of the commands that take ``command_time``; None: every command."""
        self.sleep = sleep
        """How a command takes its time (a `VirtualClock`'s, in the late-tick test)."""
        self.is_connected = True
        self.commands: list[Pose] = []
        self.commands_at_stop: list[int] = []
        """How many commands had been received at each `stop`."""
        self.failure: Exception | None = None
        self.stop_failure: Exception | None = None

    def read_state(self) -> ArmState:
        return ArmState(np.zeros(7), self.tool_tip, self.tool_tip, time.monotonic())

    def command_tool_pose(self, pose: Pose) -> None:
        if self.failure is not None:
            self.is_connected = not isinstance(self.failure, ArmConnectionError)
            raise self.failure
        if self.slow_commands is None or len(self.commands) in self.slow_commands:
            self.sleep(self.command_time)
        self.commands.append(pose.copy())  # the pipeline reuses its pose buffers
        self.tool_tip = self.commands[-1]

    def stop(self) -> None:
        self.commands_at_stop.append(len(self.commands))
        if self.stop_failure is not None:
            raise self.stop_failure


@pytest.fixture
def fakes():
    """A loop on two fake arms (probe, needle); stopped at teardown."""
    probe = FakeArm("probe_arm", PROBE_MEASURED)
    needle = FakeArm("needle_arm", NEEDLE_MEASURED)
    loop = DualArmControlLoop(make_pipeline(), probe, needle)
    yield loop, probe, needle
    loop.stop()


@pytest.mark.timeout(30)
def test_start_holds_each_arms_measured_pose(fakes):
    loop, probe, needle = fakes
    loop.start()
    assert wait_for(lambda: len(needle.commands) >= 5)
    for arm, measured in ((probe, PROBE_MEASURED), (needle, NEEDLE_MEASURED)):
        for command in arm.commands[:5]:
            np.testing.assert_allclose(command.position, measured.position, atol=1e-12)
            assert quaternion.angle_between(command.quat, measured.quat) < 1e-9
    assert loop.is_running and loop.error is None
    assert loop.ticks >= 5  # late ticks: test_late_ticks_are_exactly_the_overrunning_ones
    np.testing.assert_allclose(loop.last_result.probe.position, PROBE_MEASURED.position)


@pytest.mark.timeout(30)
def test_last_result_is_a_snapshot_the_next_ticks_do_not_change(fakes):
    """The pipeline rewrites one result object every tick; `last_result` hands out a copy,
    so a target read from another thread stays what it was while the arm moves on."""
    loop, _, _ = fakes
    loop.start()
    assert wait_for(lambda: loop.ticks >= 2)
    snapshot = loop.last_result
    before = snapshot.probe.position.copy()
    goal = Pose(PROBE_MEASURED.position + [0.0, 0.0, 0.02], PROBE_MEASURED.quat)
    loop.submit(goal, NEEDLE_MEASURED)
    assert wait_for(lambda: loop.last_result.probe.position[2] > before[2] + 0.005)
    np.testing.assert_array_equal(snapshot.probe.position, before)
    assert snapshot is not loop.last_result


@pytest.mark.timeout(30)
def test_targets_submitted_during_the_ticks_reach_their_own_arms_within_the_caps(fakes):
    """submit() from this thread while the loop ticks: each arm gets its own target, and no
    control step moves faster than the queue's speed caps (a torn queue update would)."""
    loop, probe, needle = fakes
    loop.start()
    for i in range(200):  # faster than the loop ticks, so submits and ticks interleave
        wobble = 0.002 * (i % 7)
        probe_goal = offset_goal(PROBE_MEASURED, [0.02 + wobble, 0.0, 0.0], 0.1)
        needle_goal = offset_goal(NEEDLE_MEASURED, [0.0, -0.02, wobble], -0.1)
        loop.submit(probe_goal, needle_goal)
        time.sleep(0.0005)
    assert wait_for(
        lambda: loop.pipeline.probe_queue.settled and loop.pipeline.needle_queue.settled
    )
    time.sleep(0.05)

    for arm, goal in ((probe, probe_goal), (needle, needle_goal)):
        assert pose_errors(arm.commands[-1], goal) == pytest.approx((0.0, 0.0), abs=1e-9)
        positions = np.array([command.position for command in arm.commands])
        quats = [command.quat for command in arm.commands]
        steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
        turns = [quaternion.angle_between(a, b) for a, b in itertools.pairwise(quats)]
        assert steps.max() <= MAX_LINEAR_SPEED * loop.period * (1 + 1e-6)
        assert max(turns) <= MAX_ANGULAR_SPEED * loop.period * (1 + 1e-6) + 1e-9


class OverlapCountingPipeline:
    """A pipeline whose ticks take 1 ms and which counts submits made while a tick runs."""

    def __init__(self, pipeline: DualArmCommandPipeline):
        self.pipeline = pipeline
        self.probe_queue, self.needle_queue = pipeline.probe_queue, pipeline.needle_queue
        self.ticking = False
        self.overlaps = 0

    def reset(self, probe: Pose, needle: Pose) -> None:
        self.pipeline.reset(probe, needle)

    def tick(self, *measured):
        self.ticking = True
        time.sleep(0.001)
        result = self.pipeline.tick(*measured)
        self.ticking = False
        return result

    def submit(self, probe: Pose, needle: Pose):
        self.overlaps += self.ticking
        return self.pipeline.submit(probe, needle)


@pytest.mark.timeout(30)
def test_submit_waits_for_a_running_tick():
    pipeline = OverlapCountingPipeline(make_pipeline())
    loop = DualArmControlLoop(
        pipeline, FakeArm("probe_arm", PROBE_MEASURED), FakeArm("needle_arm", NEEDLE_MEASURED)
    )
    loop.start()
    try:
        for _ in range(300):
            loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)
            time.sleep(0.0002)
        assert loop.ticks > 10
    finally:
        loop.stop()
    assert pipeline.overlaps == 0


def failing(kind, arm: FakeArm) -> Exception:
    return kind(arm.name, "127.0.0.9", f"{kind.__name__} injected")


@pytest.mark.parametrize("kind", [ArmConnectionError, ArmMotionError])
@pytest.mark.parametrize("failing_arm", ["probe", "needle"])
@pytest.mark.timeout(30)
def test_a_driver_error_stops_both_arms_and_submit_raises_it(fakes, kind, failing_arm):
    loop, probe, needle = fakes
    arms = {"probe": probe, "needle": needle}
    broken = arms.pop(failing_arm)
    (other,) = arms.values()
    loop.start()
    assert wait_for(lambda: len(needle.commands) >= 3)

    injected = broken.failure = failing(kind, broken)
    assert wait_for(lambda: not loop.is_running)

    assert loop.error is injected
    assert other.commands_at_stop == [len(other.commands)]  # stopped, commanded no more
    if kind is ArmMotionError:
        assert broken.commands_at_stop == [len(broken.commands)]  # connected: stopped too
    for _ in range(2):  # every submit raises, not just the first
        with pytest.raises(kind, match=f"{broken.name} at .*arm control loop stopped") as raised:
            loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)
        assert raised.value.__cause__ is injected
    with pytest.raises(kind, match="arm control loop stopped"):  # what the Robot's hold checks
        loop.check_running()

    loop.stop()  # joins; the loop error is not raised again here
    broken.failure = None
    broken.is_connected = True
    loop.start()  # a fresh start clears the error and streams again
    assert loop.error is None and loop.is_running
    count = len(broken.commands)
    assert wait_for(lambda: len(broken.commands) > count)
    loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)


@pytest.mark.timeout(30)
def test_an_unexpected_exception_also_stops_both_arms(fakes):
    loop, probe, needle = fakes
    loop.start()
    injected = needle.failure = ZeroDivisionError("a bug")
    assert wait_for(lambda: not loop.is_running)
    assert probe.commands_at_stop == [len(probe.commands)]
    with pytest.raises(RuntimeError, match="ZeroDivisionError") as raised:
        loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)
    assert raised.value.__cause__ is injected


@pytest.mark.timeout(30)
def test_stop_stops_both_arms_and_raises_a_failed_stop_after_trying_both(fakes):
    loop, probe, needle = fakes
    loop.start()
    assert wait_for(lambda: loop.ticks >= 3)
    probe.stop_failure = ArmMotionError("probe_arm", "127.0.0.9", "did not come to rest")
    with pytest.raises(ArmMotionError, match="did not come to rest"):
        loop.stop()
    assert not loop.is_running
    assert probe.commands_at_stop == [len(probe.commands)]
    assert needle.commands_at_stop == [len(needle.commands)]
    probe.stop_failure = None
    loop.stop()  # safe to call twice
    with pytest.raises(RuntimeError, match="not running"):
        loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)


@pytest.mark.timeout(30)
def test_misuse_is_refused(fakes):
    loop, probe, needle = fakes
    with pytest.raises(RuntimeError, match=r"call start\(\) first"):
        loop.submit(PROBE_MEASURED, NEEDLE_MEASURED)
    loop.start()
    with pytest.raises(RuntimeError, match="already running"):
        loop.start()
    with pytest.raises(ValueError, match="probe command"):
        loop.submit(Pose(np.full(3, np.nan), DOWN), NEEDLE_MEASURED)
    assert loop.is_running and loop.error is None  # a bad command stops nothing
    with pytest.raises(ValueError, match="interpolates at 100 Hz"):
        DualArmControlLoop(make_pipeline(rate=100.0), probe, needle)  # the loop's default: 250
    with pytest.raises(ValueError, match="rate"):
        DualArmControlLoop(make_pipeline(), probe, needle, rate=0.0)


@pytest.mark.timeout(30)
def test_an_unsafe_measured_pair_does_not_start():
    """The needle tip measured 1 cm from the probe's (in the FR3 frame): the gate refuses."""
    needle_tip = Pose(PROBE_MEASURED.position - FR3_T_PANDA[:3, 3] + [0.01, 0.0, 0.0], DOWN)
    loop = DualArmControlLoop(
        make_pipeline(), FakeArm("probe_arm", PROBE_MEASURED), FakeArm("needle_arm", needle_tip)
    )
    with pytest.raises(UnsafeStartError):
        loop.start()
    assert not loop.is_running


class VirtualClock:
    """Stands in for the loop module's ``time``: ``sleep`` advances ``monotonic`` at once and
    nothing else does, so a tick's length is exactly what its commands take (virtually),
    whatever the machine's load."""

    def __init__(self):
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds
        time.sleep(1e-4)  # real time, so the test thread gets to poll the loop


@pytest.mark.parametrize(
    "slow", [None, frozenset({3, 7, 8, 20})], ids=["every tick", "ticks 3, 7, 8 and 20"]
)
@pytest.mark.timeout(30)
def test_late_ticks_are_exactly_the_overrunning_ones(slow, monkeypatch):
    """A tick counts as late when it ends (tick and both commands) after the next period
    has begun. On a virtual clock, the fake probe's slow commands take 1.5 periods, so each
    tick that sends one is late; every other tick takes no time, and after a late tick the
    schedule restarts from its end, so the next tick has a whole period again and is on
    time, even right after a late one (ticks 7 and 8). Hence the late count equals the
    number of slow commands among those sent: one more would mean the loop rushes through
    missed periods, one fewer that it missed an overrun."""
    rate = 20.0
    clock = VirtualClock()
    monkeypatch.setattr(arm_control_loop, "time", clock)
    probe = FakeArm(
        "probe_arm", PROBE_MEASURED, command_time=1.5 / rate, slow_commands=slow, sleep=clock.sleep
    )
    loop = DualArmControlLoop(
        make_pipeline(rate), probe, FakeArm("needle_arm", NEEDLE_MEASURED), rate=rate
    )
    loop.start()
    assert wait_for(lambda: loop.ticks >= 25, timeout=10.0)
    loop.stop()
    sent = len(probe.commands)
    assert loop.ticks == sent  # a stop ends the loop between ticks
    assert loop.late_ticks == (sent if slow is None else sum(i < sent for i in slow))
    # The virtual time is the sum of the periods and the overruns: nothing was skipped.
    late = sent if slow is None else loop.late_ticks
    assert clock.now == pytest.approx((sent - late) / rate + late * 1.5 / rate)


@pytest.fixture
def two_sim_arms(sim_fr3):
    """Two franky-sim FR3 servers: (probe server, probe driver, needle server, needle
    driver), the "needle" driver standing in for the Panda."""
    probe_server, probe = sim_fr3(SIM_HOST, "probe_arm")
    needle_server, needle = sim_fr3(SECOND_SIM_HOST, "needle_arm")
    return probe_server, probe, needle_server, needle


POSITION_TOLERANCE = 0.004
"""m, as in test_franky_driver.py (impedance without integral action on franky-sim)."""
ROTATION_TOLERANCE = math.radians(1.0)


@pytest.mark.timeout(90)
def test_targets_submitted_are_reached_on_both_sim_arms(two_sim_arms):
    _, probe, _, needle = two_sim_arms
    loop = DualArmControlLoop(make_pipeline(), probe, needle)
    loop.start()
    try:
        probe_goal = offset_goal(probe.read_state().tool_tip, [0.01, 0.015, -0.01], 0.05)
        needle_goal = offset_goal(needle.read_state().tool_tip, [-0.015, 0.0, 0.01], -0.05)
        loop.submit(probe_goal, needle_goal)
        queues = (loop.pipeline.probe_queue, loop.pipeline.needle_queue)
        assert wait_for(lambda: all(queue.settled for queue in queues))
        time.sleep(1.0)  # the impedance controllers settle

        for driver, goal in ((probe, probe_goal), (needle, needle_goal)):
            position_error, rotation_error = pose_errors(driver.read_state().tool_tip, goal)
            print(
                f"{driver.name}: {position_error * 1e3:.2f} mm, {math.degrees(rotation_error):.2f}°"
            )
            assert position_error < POSITION_TOLERANCE, driver.name
            assert rotation_error < ROTATION_TOLERANCE, driver.name
        assert loop.is_running and loop.error is None
        print(f"{loop.ticks} ticks, {loop.late_ticks} late")
    finally:
        loop.stop()
    assert not probe.is_streaming and not needle.is_streaming


LOSS_REPORTED_WITHIN = 2.0
"""s from a killed server to the loop's error (libfranka's UDP timeout is 1 s)."""


@pytest.mark.timeout(90)
def test_a_killed_server_stops_both_arms_and_submit_raises(two_sim_arms):
    """The probe's server dies while the needle arm moves 20 cm at 5 cm/s: the loop reports the
    ArmConnectionError, and the needle arm stops partway and holds."""
    probe_server, probe, _, needle = two_sim_arms
    loop = DualArmControlLoop(make_pipeline(), probe, needle)
    loop.start()
    try:
        probe_hold = probe.read_state().tool_tip
        needle_goal = offset_goal(needle.read_state().tool_tip, [0.0, 0.2, 0.0], 0.0)
        loop.submit(probe_hold, needle_goal)
        time.sleep(0.5)

        probe_server.kill()
        killed_at = time.monotonic()
        assert wait_for(lambda: loop.error is not None)
        reported_after = time.monotonic() - killed_at
        print(f"loss reported after {reported_after:.3f} s: {loop.error}")
        assert reported_after < LOSS_REPORTED_WITHIN
        assert isinstance(loop.error, ArmConnectionError) and loop.error.arm == "probe_arm"
        with pytest.raises(ArmConnectionError, match="probe_arm at") as raised:
            loop.submit(probe_hold, needle_goal)
        assert raised.value.__cause__ is loop.error

        assert wait_for(lambda: not loop.is_running)
        assert not probe.is_connected
        assert needle.is_connected and not needle.is_streaming
        before = needle.read_state().tool_tip
        time.sleep(0.3)
        after = needle.read_state().tool_tip
        assert pose_errors(after, before)[0] < 0.001  # holds still
        assert pose_errors(after, needle_goal)[0] > 0.05  # stopped partway
    finally:
        loop.stop()
