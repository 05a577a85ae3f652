"""DaissFollower and DaissLeader on the sim backends, through LeRobot's device API."""

import logging
import time

import numpy as np
import pytest
from lerobot.rollout.robot_wrapper import ThreadSafeRobot
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_daiss import features
from lerobot_daiss.envs.needle_insertion_env import NeedleInsertionEnv
from lerobot_daiss.phases import Phase
from lerobot_daiss.robots import follower_link
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, SimLeaderConfig
from lerobot_daiss.teleoperators.daiss_leader import DaissLeader

pytestmark = pytest.mark.timeout(300)


def sim_config(tmp_path, seed=0):
    return DaissFollowerConfig(calibration_dir=tmp_path, sim=SimFollowerConfig(seed=seed))


@pytest.fixture
def follower(tmp_path):
    robot = DaissFollower(sim_config(tmp_path, seed=3))
    robot.connect(calibrate=False)
    yield robot
    if robot.is_connected:
        robot.disconnect()


def test_features_are_the_env_and_dataset_names(follower):
    env = NeedleInsertionEnv()
    assert list(follower.action_features) == features.action_names()
    state_keys = [k for k, v in follower.observation_features.items() if v is float]
    assert state_keys == features.state_names()
    for cam in features.IMAGE_KEYS:
        assert follower.observation_features[cam] == env.observation_space["pixels"][cam].shape
    obs = follower.get_observation()
    assert set(obs) == set(follower.observation_features)
    for cam in features.IMAGE_KEYS:
        assert obs[cam].shape == follower.observation_features[cam] and obs[cam].dtype == np.uint8
    assert obs["phase"] == float(Phase.PROBE_POSITIONING)
    assert np.isfinite([obs[n] for n in features.state_names()]).all()


def measured_action(obs):
    return {n: obs[n] for n in features.action_names()}


def test_bad_actions_hold_the_arms_and_say_so(follower):
    obs = follower.get_observation()
    hold = measured_action(obs)
    bad = dict(hold, **{"probe.x": float("nan")})
    sent = follower.send_action(bad)
    assert follower.rejected_actions == 1
    np.testing.assert_allclose([sent[n] for n in hold], [hold[n] for n in hold], atol=1e-9)
    after = follower.get_observation()
    np.testing.assert_allclose(
        [after[n] for n in ("probe.x", "probe.y", "probe.z")],
        [hold[n] for n in ("probe.x", "probe.y", "probe.z")],
        atol=5e-4,
    )
    follower.send_action({k: v for k, v in hold.items() if k != "needle.qz"})
    assert follower.rejected_actions == 2  # a missing key is refused like a NaN: arms hold


def test_far_target_is_clamped_and_the_clamped_target_is_returned(follower):
    obs = follower.get_observation()
    action = dict(measured_action(obs), **{"probe.z": 5.0})
    sent = follower.send_action(action)
    assert sent["probe.z"] == pytest.approx(0.45)  # the workspace box's top (FR3 base)


def probe_position(robot) -> np.ndarray:
    return robot.backend.sim.measured_tool_poses()[0].position


def test_rollout_hold_keeps_the_targets_and_the_arms_settle_where_they_were_heading(
    follower, caplog
):
    wrapper = ThreadSafeRobot(follower)  # as lerobot-rollout drives the robot
    wrapper.configure_hold()
    obs = wrapper.get_observation()
    start = probe_position(follower)
    action = dict(measured_action(obs), **{"probe.x": obs["probe.x"] + 0.05})
    wrapper.send_action(action)  # 5 cm at ≤ 0.25 m/s: still on its way after one period
    heading = follower.backend.targets()
    assert np.linalg.norm(probe_position(follower) - heading[0].position) > 0.02
    sim_time = follower.backend.sim.time_s
    with caplog.at_level(logging.INFO, logger="lerobot_daiss.robots.daiss_follower"):
        for _ in range(15):
            wrapper.hold()
    assert follower.backend.sim.time_s == pytest.approx(sim_time + 1.0)  # 15 periods of 1/15 s
    held = follower.backend.targets()
    for before, after in zip(heading, held, strict=True):
        np.testing.assert_array_equal(after.position, before.position)
        np.testing.assert_array_equal(after.quat, before.quat)
    np.testing.assert_allclose(probe_position(follower), start + [0.05, 0, 0], atol=1e-3)
    holding = [r for r in caplog.records if "holding until the next action" in r.message]
    assert len(holding) == 1, "one log line per hold, not per call"

    action["probe.x"] = obs["probe.x"]  # the next valid action moves the arm again
    for _ in range(15):
        wrapper.send_action(action)
    np.testing.assert_allclose(probe_position(follower), start, atol=1e-3)


def test_a_slow_frame_does_not_end_the_episode(tmp_path):
    robot = DaissFollower(sim_config(tmp_path, seed=7))
    robot.connect(calibrate=False)
    first = robot.get_observation()
    for _ in range(3):
        robot.send_action(measured_action(robot.get_observation()))
    time.sleep(0.6)  # longer than the 0.5 s pause that used to start the next seed
    later = robot.get_observation()
    snapshot = follower_link.latest(robot.id)
    assert (snapshot.episode, snapshot.episode_start, robot.backend.seed) == (0, 1, 7)
    assert later["plan.target.x"] == first["plan.target.x"]  # the same phantom's prior
    assert robot.backend.sim.time_s == pytest.approx(3 / 15)  # the 3 frames run, no reset
    robot.disconnect()
    assert follower_link.latest(robot.id) is None
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()
    with pytest.raises(DeviceNotConnectedError):
        robot.hold()


def announce(episode: int) -> None:
    """What lerobot-record logs before recording dataset episode ``episode``."""
    logging.info(f"Recording episode {episode}")


def test_lerobot_announcements_start_the_episode_of_that_index(tmp_path, caplog):
    caplog.set_level(logging.INFO)  # LeRobot's init_logging enables the root logger
    filters = list(logging.getLogger().filters)
    robot = DaissFollower(sim_config(tmp_path, seed=7))
    robot.connect(calibrate=False)
    first = robot.get_observation()
    announce(0)  # the episode connect started, still fresh: nothing to do
    robot.send_action(measured_action(robot.get_observation()))
    assert follower_link.latest(robot.id).episode_start == 1
    for _ in range(2):
        robot.send_action(measured_action(robot.get_observation()))
    announce(1)
    second = robot.get_observation()
    snapshot = follower_link.latest(robot.id)
    assert (snapshot.episode, snapshot.episode_start, robot.backend.seed) == (1, 2, 8)
    assert second["plan.target.x"] != first["plan.target.x"]  # a new phantom, a new prior
    ended = [r.getMessage() for r in caplog.records if "ended after" in r.getMessage()]
    assert len(ended) == 1 and ended[0].startswith("sim episode 0 (seed 7) ended after 3 frames")

    announce(5)  # a resumed dataset holding 5 episodes
    robot.get_observation()
    assert (robot.backend.episode, robot.backend.seed) == (5, 12)
    robot.send_action(measured_action(robot.get_observation()))
    announce(5)  # re-recorded: the same seed from its start
    robot.get_observation()
    snapshot = follower_link.latest(robot.id)
    assert (snapshot.episode, snapshot.episode_start, robot.backend.seed) == (5, 4, 12)
    assert robot.backend.sim.time_s == 0.0
    robot.disconnect()
    assert logging.getLogger().filters == filters, "the follower stops listening"


def test_the_sim_leader_starts_over_when_the_follower_restarts_its_episode(follower):
    leader = DaissLeader(DaissLeaderConfig(sim=SimLeaderConfig(seed=3)))
    leader.connect()
    for _ in range(20):
        follower.get_observation()
        follower.send_action(leader.get_action())
    assert leader.engaged and not leader.procedure_done
    clinician = leader._source.clinician
    follower.backend.start_episode(0)  # the current episode, after frames: a restart
    follower.get_observation()
    leader.get_action()
    assert not leader.engaged, "the tools dock again"
    assert leader._source.clinician is not clinician
    leader.disconnect()


def run_procedure(robot, leader):
    """At most one simulated episode's length of frames."""
    phases = []
    for _ in range(robot.config.sim.simulation.episode_steps):
        obs = robot.get_observation()
        phases.append(int(obs["phase"]))
        robot.send_action(leader.get_action())
        if leader._source.clinician.done:
            break
    return phases


def test_sim_leader_drives_a_whole_procedure_through_the_tracker_path(follower):
    leader = DaissLeader(DaissLeaderConfig(sim=SimLeaderConfig(seed=3)))
    leader.connect()
    with pytest.raises(RuntimeError, match="needs a connected daiss_follower"):
        follower_link.withdraw(follower.id)
        leader.get_action()
    phases = run_procedure(follower, leader)
    assert leader._source.clinician.done, f"procedure not finished in {len(phases)} frames"
    assert phases[0] == Phase.PROBE_POSITIONING
    assert sorted(set(phases)) == [int(p) for p in Phase], "every phase, forward only"
    assert phases == sorted(phases)
    assert follower.backend.sim.tip_in_target()
    reading = leader.last_reading
    assert reading.tools["probe"].frame_number > 3 * len(phases)  # 60 Hz tracker, 15 Hz loop
    leader.disconnect()


def test_tracker_dropouts_hold_the_arm_without_jumps(follower, tmp_path):
    config = DaissLeaderConfig(
        sim=SimLeaderConfig(seed=1), log_path=str(tmp_path / "tracker.jsonl")
    )
    config.sim.tracker.dropout_probability = 0.05
    leader = DaissLeader(config)
    leader.connect()
    last = None
    worst_step = 0.0
    for _ in range(150):
        obs = follower.get_observation()
        action = leader.get_action()
        target = np.array([action[n] for n in ("probe.x", "probe.y", "probe.z")])
        if last is not None:
            worst_step = max(worst_step, float(np.linalg.norm(target - last)))
        last = target
        follower.send_action(action)
    assert leader.arms["probe"].holds + leader.arms["needle"].holds > 0
    # The clinician moves ≤ ~0.25 m/s: a step of one 15 Hz frame stays under 2 cm even
    # across dropouts (a jump to a re-engaged offset would not).
    assert worst_step < 0.02
    leader.disconnect()
    lines = (tmp_path / "tracker.jsonl").read_text().splitlines()
    assert len(lines) > 100 and '"p": null' in "".join(lines)
    del obs


@pytest.mark.parametrize(
    "content",
    [
        "{not json",
        '{"format_version": 1, "fr3_T_panda": [[1, 0], [0, 1]]}',
    ],
)
def test_a_corrupted_calibration_file_is_named_at_construction(tmp_path, content):
    (tmp_path / "daiss.json").write_text(content)
    with pytest.raises(ValueError, match=r"daiss\.json"):
        DaissFollower(DaissFollowerConfig(calibration_dir=tmp_path))


def test_sim_calibration_is_saved_and_reloaded_on_connect(tmp_path):
    robot = DaissFollower(sim_config(tmp_path, seed=5))
    assert not robot.is_calibrated
    robot.connect()  # no file yet: calibrates on the wrist cameras
    truth = robot.backend.sim.scene.fr3_T_panda()
    measured = robot.base_to_base.fr3_T_panda
    assert np.linalg.norm(measured[:3, 3] - truth[:3, 3]) <= 1e-3
    assert robot.backend.sim.fr3_T_panda is not truth
    np.testing.assert_array_equal(robot.backend.sim.fr3_T_panda, measured)  # used by the gate
    robot.disconnect()
    again = DaissFollower(sim_config(tmp_path, seed=5))
    assert again.is_calibrated
    np.testing.assert_array_equal(again.base_to_base.fr3_T_panda, measured)
    again.connect()
    np.testing.assert_array_equal(again.backend.sim.fr3_T_panda, measured)
    again.disconnect()
