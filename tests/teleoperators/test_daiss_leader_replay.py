"""DaissLeader with backend=replay: a tracker log written by one session drives another."""

import time

import numpy as np
import pytest

from lerobot_daiss import features
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.teleoperators.config_daiss_leader import (
    DaissLeaderConfig,
    ReplayLeaderConfig,
    SimLeaderConfig,
)
from lerobot_daiss.teleoperators.daiss_leader import DaissLeader

pytestmark = pytest.mark.timeout(120)
FRAMES = 90


def follower(tmp_path, seed=4):
    robot = DaissFollower(
        DaissFollowerConfig(
            calibration_dir=tmp_path,
            sim=SimFollowerConfig(seed=seed),
        )
    )
    robot.connect(calibrate=False)
    return robot


def replay_config(path) -> DaissLeaderConfig:
    return DaissLeaderConfig(backend="replay", replay=ReplayLeaderConfig(path=str(path)))


def vector(action):
    return np.array([action[n] for n in features.action_names()])


def test_a_replayed_log_drives_the_follower_to_the_same_targets(tmp_path):
    log = tmp_path / "tracker.jsonl"
    robot = follower(tmp_path)
    live = DaissLeader(DaissLeaderConfig(sim=SimLeaderConfig(seed=4), log_path=str(log)))
    live.connect()
    for _ in range(FRAMES):
        robot.get_observation()
        recorded = vector(live.get_action())
        robot.send_action(dict(zip(features.action_names(), recorded, strict=True)))
    live.disconnect()
    robot.disconnect()
    assert live.engaged

    robot = follower(tmp_path)
    replay = DaissLeader(replay_config(log))
    replay.connect()
    start = time.monotonic()
    while not replay._source.finished and time.monotonic() - start < 30:
        robot.get_observation()
        replayed = vector(replay.get_action())
        robot.send_action(dict(zip(features.action_names(), replayed, strict=True)))
        time.sleep(1 / 30)
    assert replay._source.finished and replay.engaged
    # Same tool poses, same zero-reference → the same targets (up to the one jittered
    # sample each session docked on).
    np.testing.assert_allclose(replayed[:3], recorded[:3], atol=1e-3)
    np.testing.assert_allclose(replayed[7:10], recorded[7:10], atol=1e-3)
    replay.disconnect()
    robot.disconnect()


def test_replay_of_a_missing_log_is_named(tmp_path):
    leader = DaissLeader(replay_config(tmp_path / "no"))
    with pytest.raises(FileNotFoundError, match="tracker log not found"):
        leader.connect()
