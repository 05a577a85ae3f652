import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from lerobot_daiss.control import (
    FR3_CARTESIAN_LIMITS,
    PANDA_CARTESIAN_LIMITS,
    TargetQueue,
    WorkspaceLimits,
)
from lerobot_daiss.control.target_queue import FACE_DECELERATION, braking_speed
from lerobot_daiss.geometry import Pose, quaternion

DT = 1e-3
CMD = 1.0 / 60.0
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])

positions = arrays(float, 3, elements=st.floats(-0.5, 0.5))
quats = arrays(float, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


def run(queue, n):
    """The next ``n`` emitted poses (copied: `step` reuses its buffer)."""
    return [queue.step().copy() for _ in range(n)]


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
    before_current = queue.current
    for bad in (
        Pose(np.array([np.nan, 0.0, 0.0]), IDENTITY),
        Pose(np.zeros(3), np.zeros(4)),
        Pose(np.zeros(2), IDENTITY),
    ):
        with pytest.raises(ValueError, match="target"):
            queue.push(bad)
    for kept, now in ((before_goal, queue.goal), (before_current, queue.current)):
        np.testing.assert_array_equal(now.position, kept.position)
        np.testing.assert_array_equal(now.quat, kept.quat)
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
        assert queue.settled  # nothing queued
        np.testing.assert_array_equal(queue.goal.position, np.zeros(3))
        return
    assume(magnitude * np.linalg.norm(q) > 2e-9)
    queue.push(target)
    assert quaternion.angle_between(queue.goal.quat, unit) < 1e-7
    run(queue, 4000)
    assert quaternion.angle_between(queue.current.quat, unit) < 1e-7
    np.testing.assert_allclose(np.linalg.norm(queue.current.quat), 1.0, atol=1e-12)


# -- braking at the workspace faces ----------------------------------------------------------

SIM_DT = 1 / 60
BOX = WorkspaceLimits([0.3, -0.25, 0.02], [0.8, 0.3, 0.45])
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def test_a_target_on_a_face_is_reached_at_rest_decelerating_at_the_set_rate():
    """From 12 cm inside at the 0.25 m/s cap onto the top face: the speed drops by
    a·Δt per tick (not to zero in one tick) down to the last step, the remainder, which is
    below a·Δt², and the face is reached exactly."""
    a = FACE_DECELERATION
    queue = TargetQueue(Pose(np.array([0.5, 0.0, 0.33]), DOWN), SIM_DT, SIM_DT, 0.25, 1.0)
    queue.workspace = BOX
    z = [queue.current.position[2]]
    for _ in range(600):
        queue.push(Pose(np.array([0.5, 0.0, 0.45]), DOWN))  # 60 Hz commands, clamped
        z.append(queue.step().position[2])
    speeds = np.diff(z) / SIM_DT
    assert z[-1] == 0.45 and queue.settled
    assert speeds.max() == pytest.approx(0.25)  # full speed first
    assert np.all(speeds >= 0.0)  # never back, never past
    moving = np.flatnonzero(speeds > 0)
    slowing = -np.diff(speeds[: moving[-1]])  # until the last step (the remainder)
    assert slowing.max() <= a * SIM_DT * (1 + 1e-9) + 1e-12  # a, not a velocity step
    assert speeds[moving[-1]] * SIM_DT <= a * SIM_DT**2 + 1e-12
    for before, speed in zip(z[:-1], speeds, strict=True):
        assert speed <= braking_speed(0.45 - before, a, SIM_DT) + 1e-9


def test_braking_leaves_motion_along_a_face_alone():
    start = Pose(np.array([0.5, 0.0, 0.45]), DOWN)  # on the top face
    queue = TargetQueue(start, SIM_DT, SIM_DT, 0.25, 1.0, workspace=BOX)
    queue.push(Pose(np.array([0.5, 0.2, 0.45]), DOWN))
    y = [queue.step().position[1] for _ in range(10)]
    np.testing.assert_allclose(np.diff(y), 0.25 * SIM_DT, rtol=1e-9)


@given(positions, positions)
def test_with_a_box_the_output_stays_on_its_segment_and_settles(p0, p1):
    """Any start and goal in the box: the braking only slows the output on its segment,
    it still reaches the goal (faces included) and never heads for a face faster than the
    braking speed."""
    lower, upper = BOX.lower, BOX.upper
    start = lower + (p0 + 0.5) * (upper - lower)  # positions are in [-0.5, 0.5]
    goal = BOX.clamp(lower + (p1 + 0.5) * 1.2 * (upper - lower)).position  # faces too
    queue = TargetQueue(Pose(start, DOWN), 1e-3, CMD, 0.25, 1.0, workspace=BOX)
    queue.push(Pose(goal, DOWN))
    total = np.linalg.norm(goal - start)
    previous = start
    for _ in range(20_000):
        position = queue.step().position.copy()
        done, remaining = np.linalg.norm(position - start), np.linalg.norm(goal - position)
        assert done + remaining == pytest.approx(total, abs=1e-9)
        step = position - previous
        ahead = np.where(step > 0, upper - previous, previous - lower)
        for axis in range(3):
            if step[axis] != 0.0:
                limit = braking_speed(ahead[axis], FACE_DECELERATION, 1e-3) * 1e-3
                assert abs(step[axis]) <= max(limit, abs(goal[axis] - previous[axis])) + 1e-12
        previous = position
        if queue.settled:
            break
    assert queue.settled
    np.testing.assert_array_equal(queue.current.position, goal)


def test_a_goal_a_hair_beyond_the_face_is_still_reached():
    """Only rounding can put the output beyond a face it heads for; it must not stall."""
    queue = TargetQueue(Pose(np.array([0.5, 0.0, 0.44]), DOWN), 1e-3, CMD, workspace=BOX)
    queue.push(Pose(np.array([0.5, 0.0, 0.45 + 1e-15]), DOWN))
    for _ in range(5000):
        queue.step()
    assert queue.settled


def test_the_face_deceleration_must_be_positive():
    with pytest.raises(ValueError, match="face_deceleration"):
        TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD, face_deceleration=0.0)


def test_a_held_queue_restarts_from_rest():
    """After `resume_from` (the gate held the arm) the output's speed ramps up from 0 by
    ``resume_acceleration · Δt`` per step to the cap, instead of a full-speed first step
    (which the gate charges in full against the clearance)."""
    a, v_max = 0.6, 0.25
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD, v_max, 1.0, resume_acceleration=a)
    queue.push(Pose(np.array([1.0, 0.0, 0.0]), IDENTITY))
    free = [queue.step().position[0] for _ in range(3)]
    assert np.diff([0.0, *free]) == pytest.approx(v_max * DT)  # no ramp before a hold
    queue.resume_from(Pose(np.array([free[-1], 0.0, 0.0]), IDENTITY))
    path = [free[-1]] + [queue.step().position[0] for _ in range(round(1.0 / DT))]
    speeds = np.diff(path) / DT
    ramp = int(v_max / (a * DT))  # steps below full speed
    np.testing.assert_allclose(speeds[:ramp], a * DT * np.arange(1, ramp + 1), rtol=1e-9)
    np.testing.assert_allclose(speeds[ramp:], v_max, rtol=1e-9)


def test_a_held_queue_turns_from_rest_too():
    """The angular cap ramps in proportion to the linear one, also for a pure rotation."""
    queue = TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD, 0.25, 1.0, resume_acceleration=0.6)
    turned = quaternion.from_rotation(Rotation.from_rotvec([0.0, 0.0, 0.5]))
    queue.push(Pose(np.zeros(3), turned))
    queue.resume_from(Pose(np.zeros(3), IDENTITY))
    first = quaternion.angle_between(queue.step().quat, IDENTITY)
    assert first == pytest.approx(0.6 * DT / 0.25 * 1.0 * DT, rel=1e-4)  # angle_between: ~1e-5


def test_resume_acceleration_must_be_positive():
    with pytest.raises(ValueError, match="resume_acceleration"):
        TargetQueue(Pose(np.zeros(3), IDENTITY), DT, CMD, resume_acceleration=0.0)
