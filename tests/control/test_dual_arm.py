import numpy as np
import pytest

from lerobot_daiss.control import (
    CollisionGate,
    CommandPathConfig,
    DualArmCommandPipeline,
    TargetQueue,
    WorkspaceLimits,
)
from lerobot_daiss.geometry import Pose, make_transform, quaternion

DOWN = np.array([0.0, 1.0, 0.0, 0.0])
TOOL = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.15]])
FR3_T_PANDA = make_transform(quaternion.to_matrix([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])


def make_pipeline():
    probe0 = Pose(np.array([0.4, 0.0, 0.2]), DOWN)
    needle0 = Pose(np.array([0.4, 0.0, 0.2]), DOWN)  # FR3 (0.6, 0, 0.2)
    box = WorkspaceLimits([0.2, -0.3, 0.05], [0.7, 0.3, 0.5])
    return DualArmCommandPipeline(
        TargetQueue(probe0, 1e-3, 1 / 60),
        TargetQueue(needle0, 1e-3, 1 / 60),
        box,
        box,
        CollisionGate(TOOL, TOOL, 0.03, 0.01, FR3_T_PANDA),
    )


def needle0():
    """The needle's start pose in `make_pipeline` (Panda base frame)."""
    return Pose(np.array([0.4, 0.0, 0.2]), DOWN)


def settle(pipeline, n=200):
    """Tick ``n`` times; a copy of the last result (`tick` reuses its result)."""
    for _ in range(n):
        result = pipeline.tick()
    return result.copy()


def test_commands_are_clamped_queued_and_executed():
    pipeline = make_pipeline()
    submitted = pipeline.submit(
        Pose(np.array([0.3, 0.0, 5.0]), DOWN), Pose(np.array([0.35, 0.0, 0.2]), DOWN)
    )
    assert submitted.probe_clamped and not submitted.needle_clamped
    np.testing.assert_allclose(submitted.probe.position, [0.3, 0.0, 0.5])
    result = settle(pipeline, 1000)
    np.testing.assert_allclose(result.probe.position, [0.3, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(result.needle.position, [0.35, 0.0, 0.2], atol=1e-12)
    assert pipeline.clamped_commands == 1


def test_bad_command_raises_and_the_arms_hold_their_last_targets():
    pipeline = make_pipeline()
    pipeline.submit(Pose(np.array([0.35, 0.0, 0.2]), DOWN), Pose(np.array([0.4, 0.0, 0.25]), DOWN))
    held = settle(pipeline)
    with pytest.raises(ValueError, match="needle command"):
        pipeline.submit(
            Pose(np.array([0.3, 0.1, 0.2]), DOWN), Pose(np.array([np.nan, 0.0, 0.2]), DOWN)
        )
    result = settle(pipeline)  # the probe part of the bad pair was not queued either
    np.testing.assert_array_equal(result.probe.position, held.probe.position)
    np.testing.assert_array_equal(result.needle.position, held.needle.position)


def test_colliding_interpolation_is_stopped_by_the_gate_and_the_goal_stays_pending():
    pipeline = make_pipeline()
    # The needle is commanded onto the probe (FR3 x = 0.42): the gate stops it short.
    goal = Pose(np.array([0.58, 0.0, 0.2]), DOWN)
    pipeline.submit(Pose(np.array([0.4, 0.0, 0.2]), DOWN), goal)
    blocked, first_blocked, held_at = 0, None, None
    for tick in range(500):
        result = pipeline.tick()
        assert result.d_min >= pipeline.gate.threshold
        assert not result.probe_blocked  # the probe is parked
        if result.needle_blocked and first_blocked is None:
            first_blocked, held_at = tick, result.needle.position.copy()
        blocked += result.needle_blocked
    # Held short of the probe, on its last safe target, for as long as the probe stays:
    # once blocked, the needle retries its goal every tick, restarting from rest, so it
    # may creep on by the few short first steps that still keep the clearance (measured:
    # 0.1 mm in 18 steps, blocked on the other 235 of 253 ticks).
    assert np.linalg.norm(result.needle.position - goal.position) > 0.01
    assert result.needle_blocked and result.needle_pending and not result.probe_pending
    assert first_blocked is not None and 500 - first_blocked > 200
    assert blocked >= 0.9 * (500 - first_blocked)
    assert np.linalg.norm(result.needle.position - held_at) < 0.5e-3
    assert pipeline.gate.blocked_count == blocked
    assert pipeline.gate.needle_blocked_count == blocked and pipeline.gate.probe_blocked_count == 0
    np.testing.assert_array_equal(pipeline.needle_queue.goal.position, goal.position)  # kept


def test_a_blocked_arm_resumes_from_its_held_pose_and_cannot_jump_through():
    """While the gate holds the needle, its queue must not run ahead: commands that carry
    it across the probe and out the far side are executed as a continuous path from the
    held pose, so every executed pair keeps the clearance."""
    path = CommandPathConfig(
        max_linear_speed=0.25, max_angular_speed=1.0, workspace_world=((-2, -2, -2), (2, 2, 2))
    )
    down = np.array([0.0, 1.0, 0.0, 0.0])  # tool z pointing down
    probe = Pose(np.array([0.5, 0.0, 0.2]), down)
    needle_start = Pose(np.array([0.5, -0.2, 0.2]), down)
    pipeline = path.build(probe, needle_start, np.eye(4), control_rate_hz=60, command_rate_hz=15)
    executed = []
    for y in np.linspace(-0.2, 0.2, 30):  # sweep the needle through the probe and beyond
        pipeline.submit(probe, Pose(np.array([0.5, y, 0.2]), down))
        for _ in range(4):
            executed.append(pipeline.tick().copy())
    limit = 2 * path.collision_radius + path.collision_clearance
    assert any(r.needle_blocked for r in executed)
    assert min(r.d_min for r in executed) >= limit - 1e-9
    steps = np.diff([r.needle.position for r in executed], axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= 0.25 / 60 + 1e-9
    assert executed[-1].needle.position[1] < 0.0  # held on its own side of the probe


@pytest.mark.parametrize("magnitude", [1e160, 1e200, 1e300])
def test_a_huge_quaternion_command_is_executed_as_its_rotation(magnitude):
    """A quaternion of finite but huge magnitude (q·q overflows to inf above ~1e154) is the
    same rotation as its unit quaternion: queued and executed as that rotation, never as
    the zero quaternion that q / inf would give."""
    pipeline = make_pipeline()
    tilted = quaternion.as_unit_quaternion([0.1, 1.0, 0.05, 0.0])
    submitted = pipeline.submit(Pose(np.array([0.35, 0.0, 0.2]), magnitude * tilted), needle0())
    assert quaternion.angle_between(submitted.probe.quat, tilted) < 1e-9
    result = settle(pipeline, 1000)
    assert quaternion.angle_between(result.probe.quat, tilted) < 1e-9


def test_a_vanishing_quaternion_command_is_refused_and_nothing_moves():
    pipeline = make_pipeline()
    held = settle(pipeline)
    with pytest.raises(ValueError, match=r"probe command\.quat has length 1e-200"):
        pipeline.submit(Pose(np.array([0.35, 0.0, 0.2]), [1e-200, 0.0, 0.0, 0.0]), needle0())
    result = settle(pipeline)
    np.testing.assert_array_equal(result.probe.position, held.probe.position)


# -- what happens to a blocked goal ---------------------------------------------------------
#
# Both arms vertical (tool z down), the Panda base on the FR3's (fr3_T_panda = I), so every
# pose below is in the one common frame. Cylinders r = 2 cm, clearance c = 1 cm: the centre
# segments must stay 2r + c = 5 cm apart. Caps 0.25 m/s at 60 Hz: ≤ 4.2 mm per tick.

GATE_PATH = CommandPathConfig(
    max_linear_speed=0.25, max_angular_speed=1.0, workspace_world=((-2, -2, -2), (2, 2, 2))
)


def vertical(x, y):
    return Pose(np.array([x, y, 0.2]), DOWN)


def run_to_rest(pipeline, max_ticks=600):
    """Tick until both queues have settled (at most ``max_ticks``); every tick result."""
    results = []
    for _ in range(max_ticks):
        results.append(pipeline.tick().copy())
        if pipeline.probe_queue.settled and pipeline.needle_queue.settled:
            break
    return results


def check_clearance_and_speed(pipeline, results):
    """Every executed pair ≥ 2r + c apart (clearance ≥ c), recomputed from the poses, and
    no executed step faster than the cap (a held arm resumes from where it is held)."""
    r, c = GATE_PATH.collision_radius, GATE_PATH.collision_clearance
    for result in results:
        assert pipeline.gate.distance(result.probe, result.needle) - 2 * r >= c - 1e-12
    for arm in ("probe", "needle"):
        path = np.array([getattr(result, arm).position for result in results])
        assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() <= 0.25 / 60 + 1e-12


def test_crossing_paths_one_arm_waits_then_both_reach_their_goals():
    """The probe crosses the needle's path 2 cm from its start while the needle heads 8 cm
    to the crossing and on: their centres would pass 4.2 cm apart (< 5 cm). The gate holds
    the needle (the probe has priority) until the probe has passed, then the needle resumes
    towards the goal it was given, with no new command."""
    probe_start, probe_goal = vertical(0.5, -0.02), vertical(0.5, 0.25)
    needle_start, needle_goal = vertical(0.42, 0.0), vertical(0.7, 0.0)
    pipeline = GATE_PATH.build(probe_start, needle_start, np.eye(4), 60, 15)
    pipeline.submit(probe_goal, needle_goal)
    results = run_to_rest(pipeline)

    held = [i for i, result in enumerate(results) if result.needle_blocked]
    assert held, "the paths were meant to conflict"
    assert not any(result.probe_blocked for result in results)
    assert all(results[i].needle_pending for i in held)  # held, its goal kept
    assert pipeline.gate.needle_blocked_count == len(held) == pipeline.gate.blocked_count
    check_clearance_and_speed(pipeline, results)
    for arm, goal in (("probe", probe_goal), ("needle", needle_goal)):
        np.testing.assert_array_equal(getattr(results[-1], arm).position, goal.position)
    assert not results[-1].probe_pending and not results[-1].needle_pending


def test_one_command_blocked_by_a_parked_arm_completes_once_the_blocker_has_moved():
    """One command pair: the needle, 6 cm from the parked probe, to the probe's spot; the
    probe 25 cm away from it. The needle catches up with the receding probe (their centres
    would pass 4.2 cm apart) and is held; the probe's own motion clears the way and the
    needle then reaches its goal without another command. (Before, its queue restarted from
    the held pose and the goal was lost: it stayed about 5 cm short for good.)"""
    probe_parked, probe_away = vertical(0.5, 0.0), vertical(0.5, -0.25)
    needle_start, needle_goal = vertical(0.56, 0.0), vertical(0.5, 0.0)
    pipeline = GATE_PATH.build(probe_parked, needle_start, np.eye(4), 60, 15)
    pipeline.submit(probe_away, needle_goal)
    results = run_to_rest(pipeline)

    held = [i for i, result in enumerate(results) if result.needle_blocked]
    assert held and all(results[i].needle_pending for i in held)
    assert pipeline.gate.needle_blocked_count == len(held)
    check_clearance_and_speed(pipeline, results)
    np.testing.assert_array_equal(results[-1].needle.position, needle_goal.position)
    np.testing.assert_array_equal(results[-1].probe.position, probe_away.position)


def test_arms_sent_through_each_other_both_wait_until_a_new_command_frees_them():
    """Head-on: each goal lies beyond the other arm. The gate plans no detour: both are
    held 5 cm apart, saying so every tick, their goals pending; the next command (the probe
    sent aside) frees both, and the needle then reaches the goal it was first given."""
    probe_start, needle_start = vertical(0.4, 0.0), vertical(0.6, 0.0)
    pipeline = GATE_PATH.build(probe_start, needle_start, np.eye(4), 60, 15)
    needle_goal = vertical(0.35, 0.0)
    pipeline.submit(vertical(0.65, 0.0), needle_goal)
    results = [pipeline.tick().copy() for _ in range(120)]
    last = results[-1]
    assert last.probe_blocked and last.needle_blocked
    assert last.probe_pending and last.needle_pending
    assert pipeline.gate.distance(last.probe, last.needle) >= pipeline.gate.threshold
    aside = vertical(last.probe.position[0], -0.2)
    pipeline.submit(aside, needle_goal)
    results += run_to_rest(pipeline)
    check_clearance_and_speed(pipeline, results)
    np.testing.assert_array_equal(results[-1].needle.position, needle_goal.position)
    np.testing.assert_array_equal(results[-1].probe.position, aside.position)


def test_the_pose_the_gate_holds_is_never_written_over():
    """The pipeline reuses its pose buffers (no allocation per tick). The gate keeps the
    pose it last executed by reference and returns it while it holds the arm: tick after
    tick, the held needle pose must stay exactly the one executed before the hold."""
    probe_parked, needle_start = vertical(0.5, 0.0), vertical(0.62, 0.0)
    pipeline = GATE_PATH.build(probe_parked, needle_start, np.eye(4), 60, 15)
    pipeline.submit(probe_parked, vertical(0.5, 0.0))  # the needle onto the probe
    executed, held = None, 0
    for _ in range(100):
        result = pipeline.tick()
        if result.needle_blocked:
            held += 1
            np.testing.assert_array_equal(result.needle.position, executed.position)
            np.testing.assert_array_equal(result.needle.quat, executed.quat)
            np.testing.assert_array_equal(pipeline.gate.held[1].position, executed.position)
        else:
            executed = result.needle.copy()
    assert held > 50


def test_the_face_deceleration_is_a_command_path_setting():
    """``face_deceleration`` reaches both queues; a stop at a face takes ``v / a``: at
    0.25 m/s and 0.5 m/s² the output spends at least 0.5 s (30 ticks at 60 Hz) below full
    speed before the face, at 5 m/s² only 0.05 s."""
    box = ((0.3, -0.25, 0.02), (0.8, 0.3, 0.45))
    down = np.array([0.0, 1.0, 0.0, 0.0])
    slow_ticks = {}
    for deceleration in (0.5, 5.0):
        path = CommandPathConfig(face_deceleration=deceleration, workspace_world=box)
        probe = Pose(np.array([0.5, 0.0, 0.2]), down)
        pipeline = path.build(probe, needle0(), np.eye(4), control_rate_hz=60, command_rate_hz=15)
        assert pipeline.probe_queue.face_deceleration == deceleration
        assert pipeline.needle_queue.face_deceleration == deceleration
        pipeline.submit(Pose(np.array([0.9, 0.0, 0.2]), down), needle0())  # clamped at x = 0.8
        x = [pipeline.tick().probe.position[0] for _ in range(200)]
        speeds = np.diff(x) * 60
        assert x[-1] == pytest.approx(0.8, abs=1e-9)
        slow_ticks[deceleration] = int(np.sum((speeds > 1e-6) & (speeds < 0.25 - 1e-6)))
    assert slow_ticks[0.5] >= 30 > slow_ticks[5.0]
    with pytest.raises(ValueError, match="face_deceleration"):
        CommandPathConfig(face_deceleration=0.0)


def test_an_arm_held_beside_the_other_moves_off_at_once_when_sent_away():
    """The needle creeps up to the parked probe at 1 cm/s, each step charged its (short)
    length, until the gate holds it; then it is sent 10 cm straight away. The arms follow
    their targets one tick late (measured = last tick's executed pair), so every check
    charges each step's whole length as the arm allowance. Before the approach margin and
    the restart from rest, the approach ended within one full-speed step (4.2 mm) of the
    clearance and the first step away, at full speed, was charged 4.2 mm: the needle stayed
    held for good. Now the approach stops ``approach_margin`` short, the first step away is
    0.17 mm, and the needle leaves within a tick."""
    probe, needle_start = vertical(0.5, 0.0), vertical(0.58, 0.0)
    pipeline = GATE_PATH.build(probe, needle_start, np.eye(4), 60, 60)
    measured = (probe, needle_start)

    def tick():
        nonlocal measured
        result = pipeline.tick(*measured).copy()
        measured = (result.probe, result.needle)
        return result

    x, results = 0.58, []
    while x > 0.5 and not (results and results[-1].needle_blocked):
        x -= 0.01 / 60  # 1 cm/s towards the probe
        pipeline.submit(probe, vertical(x, 0.0))
        results.append(tick())
    assert results[-1].needle_blocked, "the approach was meant to be held"
    held_x = results[-1].needle.position[0]
    centre_gap = held_x - 0.5 - GATE_PATH.collision_radius * 2 - GATE_PATH.collision_clearance
    # Held with the approach margin (3 mm) in hand, give or take the last 0.17 mm step.
    assert GATE_PATH.approach_margin - 0.5e-3 <= centre_gap <= GATE_PATH.approach_margin + 0.5e-3

    away = vertical(held_x + 0.1, 0.0)
    pipeline.submit(probe, away)
    leaving = [tick() for _ in range(120)]
    assert not any(result.needle_blocked for result in leaving[1:])
    np.testing.assert_allclose(leaving[-1].needle.position, away.position, atol=1e-9)
    check_clearance_and_speed(pipeline, results + leaving)
