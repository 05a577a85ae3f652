"""The follower's sensor-fault holds: a camera lost mid-episode, a frozen ultrasound image.

Before `robots.sensor_faults`, a camera whose read raised mid-episode raised out of
`get_observation` (LeRobot's loop ended in a traceback and lerobot-record discarded the
episode), and a frozen ultrasound image let the needle follow every command."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from lerobot_daiss import features
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.robots.follower_backend import FollowerFrame
from lerobot_daiss.robots.sensor_faults import CameraState, SensorFaults, UltrasoundState

pytestmark = pytest.mark.timeout(300)
LOGGER = "lerobot_daiss.robots.daiss_follower"


def frame(episode_start=1, image_frozen=False, sensor_error=None) -> FollowerFrame:
    pose = Pose(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
    state = np.zeros(len(features.state_names()), np.float32)
    return FollowerFrame(
        {}, state, pose, pose, 0, 0.0, None, episode_start, image_frozen, sensor_error
    )


def test_a_lost_camera_holds_both_arms_until_the_next_episode_with_one_line(caplog):
    faults = SensorFaults(logging.getLogger(LOGGER), "follower")
    with caplog.at_level(logging.WARNING, LOGGER):
        faults.observe(frame())
        assert not faults.holds_both
        for _ in range(5):
            faults.observe(frame(sensor_error="TimeoutError: no frame"))
        assert faults.holds_both and faults.camera is CameraState.LOST
        faults.observe(frame())  # the camera is back: the hold stays for this episode
        assert faults.holds_both
        faults.observe(frame(episode_start=2))
        assert not faults.holds_both
        faults.observe(frame(episode_start=2, sensor_error="TimeoutError: no frame"))
        faults.clear()  # a new connection
        assert not faults.holds_both
    assert faults.camera_faults == 2
    lines = [r for r in caplog.records if "camera fault #" in r.getMessage()]
    assert len(lines) == 2 and lines[0].levelno == logging.ERROR
    assert "TimeoutError: no frame" in lines[0].getMessage()


def test_a_frozen_image_holds_the_needle_while_it_lasts_with_one_line_per_onset(caplog):
    faults = SensorFaults(logging.getLogger(LOGGER), "follower")
    with caplog.at_level(logging.INFO, LOGGER):
        for frozen in [False, True, True, True, False, True, False]:
            faults.observe(frame(image_frozen=frozen))
            assert faults.holds_needle == frozen and not faults.holds_both
    assert faults.ultrasound is UltrasoundState.LIVE and faults.frozen_images == 2
    onsets = [r.getMessage() for r in caplog.records if "ultrasound image frozen" in r.getMessage()]
    assert len(onsets) == 2 and "(#2)" in onsets[1]
    assert sum("live again after" in r.getMessage() for r in caplog.records) == 2


@pytest.fixture
def follower(tmp_path):
    robot = DaissFollower(
        DaissFollowerConfig(calibration_dir=tmp_path, sim=SimFollowerConfig(seed=4))
    )
    robot.connect(calibrate=False)
    yield robot
    if robot.is_connected:
        robot.disconnect()


def target_positions(robot) -> tuple[np.ndarray, np.ndarray]:
    probe, needle = robot.backend.targets()
    return probe.position.copy(), needle.position.copy()


def test_a_camera_lost_mid_episode_gives_complete_observations_and_refuses_commands(
    follower, caplog
):
    sim = follower.backend.sim
    render = sim.scene.render

    def overhead_gone(camera, *args, **kwargs):
        if camera == "overhead":
            raise TimeoutError("overhead: no frame within 200 ms")
        return render(camera, *args, **kwargs)

    obs = follower.get_observation()
    action = {n: obs[n] for n in features.action_names()}
    last_overhead = obs["overhead"].copy()
    sim.scene.render = overhead_gone
    with caplog.at_level(logging.WARNING, LOGGER):
        for _ in range(5):
            obs = follower.get_observation()  # before: TimeoutError out of get_observation
            assert set(obs) == set(follower.observation_features)
            np.testing.assert_array_equal(obs["overhead"], last_overhead)
            held = target_positions(follower)
            action["probe.z"] -= 0.005  # commands keep coming: none is executed
            follower.send_action(action)
            for before, after in zip(held, target_positions(follower), strict=True):
                np.testing.assert_array_equal(after, before)
    assert follower.sensor_faults.refused_commands == 5
    assert sum("camera fault #1" in r.getMessage() for r in caplog.records) == 1
    assert follower.backend.sim.time_s == pytest.approx(5 / 15)  # each refusal ran a period
    sim.scene.render = render
    follower.backend.start_episode(1)  # the next episode, the camera back: commands again
    obs = follower.get_observation()
    action = {n: obs[n] for n in features.action_names()}
    action["probe.z"] -= 0.005
    follower.send_action(action)
    assert target_positions(follower)[0][2] == pytest.approx(obs["probe.z"] - 0.005)


def test_a_frozen_ultrasound_image_holds_the_needle_and_the_probe_moves_on(follower, caplog):
    sim = follower.backend.sim
    tissue = np.random.default_rng(0).integers(60, 160, (128, 128), dtype=np.uint8)
    sim.render_ultrasound = lambda: tissue  # a capture card repeating one frame
    obs = follower.get_observation()
    action = {n: obs[n] for n in features.action_names()}
    needle_held = []
    with caplog.at_level(logging.WARNING, LOGGER):
        for _ in range(8):
            obs = follower.get_observation()
            action["needle.x"] += 0.002  # the needle is asked to advance 2 mm a frame
            action["probe.y"] += 0.001
            follower.send_action(action)
            needle_held.append(follower.sensor_faults.holds_needle)
    # frozen once three repeated frames came while the needle moved, held from then on
    assert needle_held == [False, False, True, True, True, True, True, True]
    probe, needle = target_positions(follower)
    assert probe[1] == pytest.approx(action["probe.y"])  # the probe follows
    assert needle[0] < action["needle.x"] - 0.01  # the needle kept its target
    assert sum("ultrasound image frozen (#1)" in r.getMessage() for r in caplog.records) == 1


def test_a_recording_keeps_the_episode_in_which_a_camera_was_lost(tmp_path):
    """daiss-sim-demos (lerobot-record's data flow and dataset writer): before, the error
    ended the run and the episode's frames were lost."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_daiss.recording.sim_demos import (
        SimDemoRecorder,
        SimDemosConfig,
        SimDemosDatasetConfig,
    )

    cfg = SimDemosConfig(
        dataset=SimDemosDatasetConfig(
            repo_id="daiss/camera_lost",
            root=str(tmp_path / "ds"),
            num_episodes=1,
            episode_time_s=2,
            video=False,
        ),
        robot=DaissFollowerConfig(calibration_dir=tmp_path, sim=SimFollowerConfig(seed=5)),
    )
    recorder = SimDemoRecorder(cfg)
    connect = recorder.robot.connect

    def connect_then_lose_the_needle_camera_at_frame_15(calibrate: bool = True):
        connect(calibrate=False)
        render, calls = recorder.robot.backend.sim.scene.render, [0]

        def render_until_lost(camera, *args, **kwargs):
            calls[0] += camera == "needle_wrist"
            if calls[0] > 15:
                raise RuntimeError("needle_wrist: USB device disconnected")
            return render(camera, *args, **kwargs)

        recorder.robot.backend.sim.scene.render = render_until_lost

    recorder.robot.connect = connect_then_lose_the_needle_camera_at_frame_15
    recorder.run()
    dataset = LeRobotDataset("daiss/camera_lost", root=tmp_path / "ds")
    assert dataset.num_episodes == 1 and dataset.num_frames == 30
    assert recorder.robot.sensor_faults.camera_faults == 1
