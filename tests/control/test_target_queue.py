import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lerobot_daiss.control import FR3_CARTESIAN_LIMITS, PANDA_CARTESIAN_LIMITS, TargetQueue
from lerobot_daiss.geometry import Pose, quaternion

DT = 1e-3
CMD = 1.0 / 60.0
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])

positions = arrays(float, 3, elements=st.floats(-0.5, 0.5))
quats = arrays(float, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


def run(queue, n):
    return [queue.step() for _ in range(n)]


def test_reaches_target_in_one_command_period_when_slow_enough():
    command_period = 0.016  # 16 control periods exactly
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, command_period)
    target = Pose(np.array([0.01, 0.0, 0.0]), IDENTITY)
    queue.push(target)
    out = run(queue, 16)
    np.testing.assert_allclose(out[-1].position, target.position, atol=1e-12)
    assert queue.settled
    # Constant speed along the segment (LERP): equal steps.
    steps = np.diff([p.position[0] for p in out])
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)


@given(positions, quats, positions, quats)
def test_never_overshoots_and_stays_on_the_segment(p0, q0, p1, q1):
    start = Pose(p0, quaternion.as_unit_quaternion(q0))
    queue = TargetQueue(start, DT, CMD, max_linear_speed=0.5, max_angular_speed=1.0)
    queue.push(Pose(p1, q1))
    goal = queue.goal
    total = np.linalg.norm(p1 - p0)
    angle = quaternion.angle_between(start.quat, goal.quat)
    last_remaining = total
    for pose in run(queue, 4000):
        remaining = np.linalg.norm(goal.position - pose.position)
        done = np.linalg.norm(pose.position - p0)
        assert remaining <= last_remaining + 1e-12  # monotone approach, no overshoot
        assert done + remaining == pytest.approx(total, abs=1e-9)  # on the segment
        assert quaternion.angle_between(pose.quat, start.quat) <= angle + 1e-7
        last_remaining = remaining
    np.testing.assert_allclose(queue.current.position, p1, atol=1e-12)
    assert quaternion.angle_between(queue.current.quat, q1 / np.linalg.norm(q1)) < 1e-6


@given(
    st.lists(st.tuples(positions, quats, st.integers(1, 40)), min_size=1, max_size=8),
    st.floats(0.01, 1.7),
    st.floats(0.05, 2.5),
)
def test_step_never_exceeds_the_speed_caps(targets, v_max, w_max):
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD, v_max, w_max)
    previous = queue.current
    for position, quat, ticks in targets:  # new targets arrive mid-interpolation
        queue.push(Pose(position, quat))
        for pose in run(queue, ticks):
            assert np.linalg.norm(pose.position - previous.position) <= v_max * DT * (1 + 1e-9)
            assert (
                quaternion.angle_between(pose.quat, previous.quat) <= w_max * DT * (1 + 1e-6) + 1e-9
            )
            previous = pose


def test_new_target_mid_interpolation_continues_from_the_current_pose():
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD)
    queue.push(Pose(np.array([0.01, 0.0, 0.0]), IDENTITY))
    mid = run(queue, 5)[-1]
    queue.push(Pose(np.array([0.0, 0.01, 0.0]), IDENTITY))
    first = queue.step()
    # One step from where it was, not from the old start or goal.
    assert np.linalg.norm(first.position - mid.position) < 0.011 / (CMD / DT) + 1e-12
    out = run(queue, 100)
    np.testing.assert_allclose(out[-1].position, [0.0, 0.01, 0.0], atol=1e-12)


def test_hemisphere_flip_of_the_target_takes_the_short_way():
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD)
    small = np.array([np.cos(0.05), 0.0, 0.0, np.sin(0.05)])
    queue.push(Pose(np.zeros(3), -small))  # same rotation, opposite sign
    out = run(queue, 100)
    assert max(quaternion.angle_between(p.quat, IDENTITY) for p in out) <= 0.1 + 1e-9


def test_default_caps_are_the_franka_limits_and_cannot_be_exceeded():
    start = Pose(np.zeros(3), IDENTITY)
    queue = TargetQueue(start, DT, CMD)
    assert queue.max_linear_speed == PANDA_CARTESIAN_LIMITS.linear
    assert queue.max_angular_speed == PANDA_CARTESIAN_LIMITS.angular
    fr3 = TargetQueue(start, DT, CMD, ceiling=FR3_CARTESIAN_LIMITS)
    assert fr3.max_linear_speed == FR3_CARTESIAN_LIMITS.linear
    with pytest.raises(ValueError, match="Franka limit"):
        TargetQueue(start, DT, CMD, max_linear_speed=2.0)
    with pytest.raises(ValueError, match="max_angular_speed"):
        TargetQueue(start, DT, CMD, max_angular_speed=-1.0)
    with pytest.raises(ValueError, match="control_period"):
        TargetQueue(start, 0.0, CMD)


def test_bad_target_raises_and_changes_nothing():
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD)
    queue.push(Pose(np.array([0.01, 0.0, 0.0]), IDENTITY))
    run(queue, 3)
    before_goal = queue.goal
    for bad in (
        Pose(np.array([np.nan, 0.0, 0.0]), IDENTITY),
        Pose(np.zeros(3), np.zeros(4)),
        Pose(np.zeros(2), IDENTITY),
    ):
        with pytest.raises(ValueError, match="target"):
            queue.push(bad)
    assert queue.goal is before_goal
    out = run(queue, 100)
    np.testing.assert_allclose(out[-1].position, [0.01, 0.0, 0.0], atol=1e-12)


magnitudes = st.floats(-300, 300).map(lambda k: 10.0**k)
"""Every finite decade: a plain norm overflows above ~1e154 (q/inf = a zero quaternion)."""


@given(quats, magnitudes)
def test_a_target_quaternion_of_any_finite_magnitude_is_reached_or_refused(q, magnitude):
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD)
    unit = q / np.linalg.norm(q)
    target = Pose(np.array([0.01, 0.0, 0.0]), magnitude * q)
    if magnitude * np.linalg.norm(q) < 0.5e-9:  # below MIN_NORM (1e-9) with margin
        with pytest.raises(ValueError, match=r"target\.quat has length"):
            queue.push(target)
        assert queue.goal is queue.current  # nothing queued
        return
    assume(magnitude * np.linalg.norm(q) > 2e-9)
    queue.push(target)
    assert quaternion.angle_between(queue.goal.quat, unit) < 1e-7
    run(queue, 4000)
    assert quaternion.angle_between(queue.current.quat, unit) < 1e-7
    np.testing.assert_allclose(np.linalg.norm(queue.current.quat), 1.0, atol=1e-12)
