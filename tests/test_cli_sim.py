"""LeRobot's own CLIs drive the DAISS devices end to end on the sim backends (slow).

lerobot-record (sim follower + sim leader) writes a local dataset; lerobot-replay replays
an episode of it; lerobot-teleoperate runs; Ctrl-C during a recording keeps what was saved.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_daiss import features

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

CONFIGS = Path(__file__).parents[1] / "configs"
BIN = Path(sys.executable).parent


def run_cli(name, *args, timeout=600):
    result = subprocess.run(
        [str(BIN / name), *args], capture_output=True, text=True, timeout=timeout
    )
    assert result.returncode == 0, f"{name} failed:\n{result.stderr[-4000:]}"
    return result.stderr


def episode_phases(root: Path) -> dict[int, list[int]]:
    import pandas as pd

    info = json.loads((root / "meta" / "info.json").read_text())
    phase = info["features"]["observation.state"]["names"].index("phase")
    frames = pd.concat(pd.read_parquet(f) for f in sorted(root.glob("data/**/*.parquet")))
    return {
        int(ep): np.stack(group["observation.state"].to_numpy())[:, phase].astype(int).tolist()
        for ep, group in frames.groupby("episode_index")
    }


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two sim episodes recorded by the real lerobot-record (calibrating on connect)."""
    work = tmp_path_factory.mktemp("record")
    root, calibration = work / "dataset", work / "calibration"
    log = run_cli(
        "lerobot-record",
        f"--config_path={CONFIGS / 'record_sim.yaml'}",
        f"--dataset.root={root}",
        "--dataset.num_episodes=2",
        "--dataset.episode_time_s=40",
        f"--robot.calibration_dir={calibration}",
    )
    return root, calibration, log


def test_record_writes_all_images_the_state_with_every_phase_and_the_action(recorded):
    root, calibration, log = recorded
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 2
    assert info["features"]["action"]["names"] == features.action_names()
    assert info["features"]["observation.state"]["names"] == features.state_names()
    for camera in features.IMAGE_KEYS:
        assert info["features"][features.image_feature_key(camera)]["dtype"] == "video"
    for episode, phases in episode_phases(root).items():
        assert phases[0] == 0 and phases == sorted(phases), f"episode {episode}"
        assert set(phases) == {0, 1, 2, 3}, f"episode {episode} missed a phase"
    assert "inside the lesion" in log
    assert (calibration / "daiss.json").is_file(), "the calibration was not saved"

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("daiss/sim_demos", root=root, video_backend="pyav")
    frame = dataset[len(dataset) - 1]
    assert frame["observation.images.ultrasound"].shape == (3, 128, 128)
    assert frame["observation.images.ultrasound"].max() > 0  # the probe is on the gel


def test_replay_reloads_the_calibration_and_reproduces_an_episode(recorded):
    root, calibration, _ = recorded
    log = run_cli(
        "lerobot-replay",
        "--robot.type=daiss_follower",
        "--robot.sim.seed=1",  # episode 1 was recorded on seed robot.sim.seed + 1
        f"--robot.calibration_dir={calibration}",
        "--dataset.repo_id=daiss/sim_demos",
        f"--dataset.root={root}",
        "--dataset.episode=1",
        "--dataset.fps=15",
        "--play_sounds=false",
    )
    assert "fr3_T_panda from" in log
    assert "(seed 1) ended" in log and "inside the lesion" in log


def test_teleoperate_runs(recorded):
    _, calibration, _ = recorded
    log = run_cli(
        "lerobot-teleoperate",
        f"--config_path={CONFIGS / 'teleoperate_sim.yaml'}",
        "--teleop_time_s=3",
        f"--robot.calibration_dir={calibration}",
    )
    assert "Traceback" not in log


def test_ctrl_c_during_a_recording_keeps_the_saved_episodes(recorded, tmp_path):
    _, calibration, _ = recorded
    root = tmp_path / "interrupted"
    log = tmp_path / "record.log"
    with log.open("w") as stderr:
        process = subprocess.Popen(
            [
                str(BIN / "lerobot-record"),
                f"--config_path={CONFIGS / 'record_sim.yaml'}",
                f"--dataset.root={root}",
                "--dataset.num_episodes=5",
                "--dataset.episode_time_s=3",
                f"--robot.calibration_dir={calibration}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            # A pytest-xdist worker ignores SIGINT, and a child inherits that: Python then
            # installs no KeyboardInterrupt handler and the recording runs to its end.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        # lerobot-record announces each episode once the previous one is saved.
        while "Recording episode 1" not in log.read_text():
            assert process.poll() is None, log.read_text()[-3000:]
            time.sleep(0.2)
        time.sleep(1.0)  # into the second episode
        process.send_signal(signal.SIGINT)
        process.wait(timeout=120)

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("daiss/sim_demos", root=root, video_backend="pyav")
    assert 1 <= dataset.num_episodes < 5
    assert dataset[len(dataset) - 1]["observation.state"].shape == (len(features.state_names()),)
