"""The leader's holds on a lost tool: one log line per onset (`hold_log`), and a corrupted
sample (a NaN pose flagged visible) holds like a lost one.

Before, a hold was silent, and a visible NaN sample was mapped: a NaN target (the follower
then refused the whole action, both arms) and a clutch re-engaged on a NaN reference."""

from __future__ import annotations

import logging

import numpy as np

from lerobot_daiss.control import ReferenceMapping
from lerobot_daiss.geometry import Pose
from lerobot_daiss.teleoperators.engagement import ArmEngagement, EngagementState
from lerobot_daiss.teleoperators.hold_log import HoldLog
from lerobot_daiss.teleoperators.ndi_tracker import NAN_POSITION, NO_SAMPLE, ToolPose

LOGGER = logging.getLogger("lerobot_daiss.teleoperators.daiss_leader")
IDENTITY_Q = np.array([1.0, 0.0, 0.0, 0.0])
FOLLOWER = Pose(np.array([0.5, 0.0, 0.3]), np.array([0.0, 1.0, 0.0, 0.0]))


def tool(position, t):
    return ToolPose(np.asarray(position, float), IDENTITY_Q, True, 0, t)


def engaged_arm() -> ArmEngagement:
    arm = ArmEngagement(ReferenceMapping(), 0.5, 0.002, 0.1)
    for t in np.arange(0.0, 0.6, 0.05):
        arm.update(tool((0.0, 0.0, -1.0), t), t, FOLLOWER)
    assert arm.state is EngagementState.ENGAGED
    return arm


def test_a_nan_pose_flagged_visible_holds_the_arm_and_the_clutch_stays_finite():
    arm = engaged_arm()
    held = arm.update(tool((0.01, 0.0, -1.0), 0.7), 0.7, FOLLOWER)
    corrupt = ToolPose(NAN_POSITION, IDENTITY_Q, True, 1, 0.75)
    target = arm.update(corrupt, 0.75, FOLLOWER)
    assert arm.state is EngagementState.HOLDING
    np.testing.assert_array_equal(target.position, held.position)
    assert arm.hold_onsets == 1 and "NaN" in arm.hold_reason
    back = arm.update(tool((0.02, 0.0, -1.0), 0.8), 0.8, FOLLOWER)
    np.testing.assert_allclose(back.position, held.position, atol=1e-12)  # clutch, finite
    zero_quaternion = ToolPose(np.zeros(3), np.zeros(4), True, 2, 0.85)
    arm.update(zero_quaternion, 0.85, FOLLOWER)
    assert arm.state is EngagementState.HOLDING and arm.hold_onsets == 2


def test_hold_reasons_name_a_lost_and_a_stale_tool():
    arm = engaged_arm()
    arm.update(NO_SAMPLE, 0.7, FOLLOWER)
    assert arm.hold_reason == "missing"
    arm.update(tool((0.0, 0.0, -1.0), 0.8), 0.8, FOLLOWER)
    arm.update(tool((0.0, 0.0, -1.0), 0.8), 1.0, FOLLOWER)  # no new sample for 0.2 s
    assert arm.hold_reason == "stale (newest sample 200 ms old)" and arm.hold_onsets == 2


def test_one_line_per_onset_and_a_flickering_tool_is_rate_limited(caplog):
    log = HoldLog(LOGGER, "leader", interval_s=1.0)
    with caplog.at_level(logging.WARNING, LOGGER.name):
        log.note(0.0, {"probe": "missing", "needle": "missing"})
        for t in (0.2, 0.4, 0.6):  # the probe flickers: three more onsets within 1 s
            log.note(t, {"probe": "missing"})
        log.note(0.7, {})
        log.note(1.5, {"needle": "stale (newest sample 150 ms old)"})
    lines = [r.getMessage() for r in caplog.records]
    assert log.onsets == 6 and log.lines == len(lines) == 2
    assert "probe tool missing; needle tool missing" in lines[0]
    assert "the probe and needle arms hold their last targets (holds so far: 2)" in lines[0]
    assert "the needle arm holds its last target (holds so far: 6, 3 not logged" in lines[1]
