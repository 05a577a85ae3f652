"""Docking, hold and clutch of one leader tool (`ArmEngagement`)."""

import numpy as np

from lerobot_daiss.control import ReferenceMapping
from lerobot_daiss.geometry import Pose
from lerobot_daiss.teleoperators.engagement import ArmEngagement, EngagementState
from lerobot_daiss.teleoperators.ndi_tracker import NO_SAMPLE, ToolPose

IDENTITY_Q = np.array([1.0, 0.0, 0.0, 0.0])
FOLLOWER = Pose(np.array([0.5, 0.0, 0.3]), np.array([0.0, 1.0, 0.0, 0.0]))


def tool(position, t, frame=0):
    return ToolPose(np.asarray(position, float), IDENTITY_Q, True, frame, t)


def make_arm():
    return ArmEngagement(
        ReferenceMapping(), dock_still_s=0.5, dock_tolerance_m=0.002, stale_after_s=0.1
    )


def docked(arm, position=(0.0, 0.0, -1.0), until=0.6):
    for t in np.arange(0.0, until, 0.05):
        target = arm.update(tool(position, t), t, FOLLOWER)
    return target


def test_holds_the_follower_until_the_tool_rests_in_its_dock():
    arm = make_arm()
    t = 0.0
    # A tool moving 5 mm per cycle never docks: the follower holds.
    for i in range(20):
        target = arm.update(tool((0.005 * i, 0, -1), t), t, FOLLOWER)
        np.testing.assert_array_equal(target.position, FOLLOWER.position)
        t += 0.05
    assert arm.state is EngagementState.DOCKING
    docked(arm)
    assert arm.state is EngagementState.ENGAGED


def test_engaged_targets_follow_the_tool_displacement():
    arm = make_arm()
    docked(arm)
    target = arm.update(tool((0.01, -0.02, -0.97), 0.7), 0.7, FOLLOWER)
    np.testing.assert_allclose(target.position, FOLLOWER.position + [0.01, -0.02, 0.03])
    assert abs(abs(target.quat @ FOLLOWER.quat) - 1) < 1e-12


def test_missing_or_stale_tool_holds_and_reengagement_never_jumps():
    arm = make_arm()
    docked(arm)
    held = arm.update(tool((0.01, 0, -1), 0.7), 0.7, FOLLOWER)
    # NaN / not visible: hold.
    assert np.array_equal(arm.update(NO_SAMPLE, 0.75, FOLLOWER).position, held.position)
    assert arm.state is EngagementState.HOLDING
    # A sample that stopped updating (stale) also holds.
    stale = tool((0.05, 0, -1), 0.76)
    assert np.array_equal(arm.update(stale, 0.9, FOLLOWER).position, held.position)
    # The tool comes back 4 cm away: the clutch re-engages on the held target.
    back = arm.update(tool((0.05, 0.0, -1.0), 1.0), 1.0, FOLLOWER)
    np.testing.assert_allclose(back.position, held.position, atol=1e-12)
    moved = arm.update(tool((0.06, 0.0, -1.0), 1.05), 1.05, FOLLOWER)
    np.testing.assert_allclose(moved.position, held.position + [0.01, 0, 0], atol=1e-12)
    assert arm.holds == 2


def test_reset_goes_back_to_docking_on_the_new_follower_pose():
    arm = make_arm()
    docked(arm)
    arm.reset()
    new = Pose(np.array([0.4, 0.1, 0.2]), IDENTITY_Q)
    target = arm.update(tool((0.3, 0, -1), 0.0), 0.0, new)
    assert arm.state is EngagementState.DOCKING
    np.testing.assert_array_equal(target.position, new.position)
    assert np.isfinite(target.position).all()
