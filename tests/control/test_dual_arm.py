import numpy as np
import pytest

from lerobot_daiss.control import (
    CollisionGate,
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


def settle(pipeline, n=200):
    for _ in range(n):
        result = pipeline.tick()
    return result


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


def test_colliding_interpolation_is_stopped_by_the_gate():
    pipeline = make_pipeline()
    # The needle is commanded onto the probe (FR3 x = 0.42): the gate stops it short.
    pipeline.submit(Pose(np.array([0.4, 0.0, 0.2]), DOWN), Pose(np.array([0.58, 0.0, 0.2]), DOWN))
    blocked = 0
    for _ in range(500):
        result = pipeline.tick()
        assert result.d_min >= pipeline.gate.threshold
        blocked += result.needle_blocked
    assert blocked > 0 and pipeline.gate.blocked_count == blocked
    # Held short of the probe, on its last safe target, until a new command comes.
    assert result.needle.position[0] == pipeline.needle_queue.goal.position[0]
    assert np.linalg.norm(result.needle.position - [0.58, 0.0, 0.2]) > 0.01


def test_a_blocked_arm_resumes_from_its_held_pose_and_cannot_jump_through():
    """While the gate holds the needle, its queue must not run ahead: commands that carry
    it across the probe and out the far side are executed as a continuous path from the
    held pose, so every executed pair keeps the clearance."""
    from lerobot_daiss.control import CommandPathConfig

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
            executed.append(pipeline.tick())
    limit = 2 * path.collision_radius + path.collision_clearance
    assert any(r.needle_blocked for r in executed)
    assert min(r.d_min for r in executed) >= limit - 1e-9
    steps = np.diff([r.needle.position for r in executed], axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= 0.25 / 60 + 1e-9
    assert executed[-1].needle.position[1] < 0.0  # held on its own side of the probe
