"""The evaluations' rig runs the leader's own docking, hold and clutch."""

import numpy as np
import pytest

from lerobot_daiss.evaluation.teleop_rig import (
    LEADER_HOME,
    WORLD_R_TRACKER,
    TeleopRig,
    minimum_jerk,
)
from lerobot_daiss.geometry import Pose
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

QUIET = SimulatedTrackerConfig(position_noise_m=0.0, orientation_noise_rad=0.0)


def _moved(home: Pose, offset_m) -> Pose:
    return Pose(home.position + np.asarray(offset_m), home.quat)


@pytest.fixture
def rig():
    return TeleopRig(seed=0, tracker_config=QUIET)


def test_arms_hold_until_the_tools_have_rested_in_the_dock(rig):
    start = rig.step(LEADER_HOME)
    dock_still_s = DaissLeaderConfig().dock_still_s
    while rig.time_s < dock_still_s:
        frame = rig.step(LEADER_HOME)
        assert not rig.engaged
        for arm in ("probe", "needle"):
            np.testing.assert_array_equal(frame.command[arm].position, start.command[arm].position)
    rig.dock(LEADER_HOME)
    assert rig.time_s < dock_still_s + 0.1  # docked within a few frames of the rest
    engaged = rig.step(LEADER_HOME)
    for arm in ("probe", "needle"):  # engaging moves nothing
        np.testing.assert_allclose(
            engaged.command[arm].position, start.command[arm].position, atol=1e-12
        )


def test_tools_never_seen_do_not_dock():
    rig = TeleopRig(seed=0, tracker_config=QUIET)
    with pytest.raises(RuntimeError, match="dock"):
        rig.dock({"probe": None, "needle": None}, max_wait_s=0.3)


def test_a_hidden_tool_holds_its_arm_and_reengages_without_a_jump(rig):
    """Each tick reads the tracker frame of the tick before (15 ms latency at 60 Hz)."""
    rig.dock(LEADER_HOME)
    start = rig.step(LEADER_HOME).command["probe"].position
    step = np.array([0.0, 0.0, 0.001])  # the probe tool's motion per tick, tracker frame
    leader = dict(LEADER_HOME)
    for k in range(1, 11):  # 1 cm in view
        leader["probe"] = _moved(LEADER_HOME["probe"], k * step)
        rig.step(leader)
    leader["probe"] = None  # out of view from tick 11 on, while it moves another 1 cm
    held = rig.step(leader).command["probe"].position  # tick 10's frame, the last seen
    np.testing.assert_allclose(held - start, WORLD_R_TRACKER @ (10 * step), atol=1e-9)
    for _ in range(12, 21):
        np.testing.assert_array_equal(rig.step(leader).command["probe"].position, held)
    for k in range(21, 31):  # seen again from tick 21 on, 1 cm further
        leader["probe"] = _moved(LEADER_HOME["probe"], k * step)
        resumed = rig.step(leader).command["probe"].position
    # re-engaged on tick 21's frame at the held target, then followed it to tick 29's
    np.testing.assert_allclose(resumed - held, WORLD_R_TRACKER @ (8 * step), atol=1e-9)
    assert rig.arms["needle"].holds == 0  # the needle tool stayed in view


def test_minimum_jerk_profile():
    s = minimum_jerk(np.linspace(-0.5, 1.5, 9))
    np.testing.assert_allclose(s[[0, 1, 2, -3, -2, -1]], [0, 0, 0, 1, 1, 1])
    assert minimum_jerk(0.5) == pytest.approx(0.5)
    assert np.all(np.diff(s) >= 0)
