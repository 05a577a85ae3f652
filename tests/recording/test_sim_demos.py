"""Simulated demonstrations, recorded by lerobot-record and by daiss-sim-demos (slow).

Both runs get one slow frame in their first episode (`slow_frame.py`: the follower's
observation waits 0.8 s, as under CPU contention); every recorded episode must still be one
procedure on one seed (seed = ``robot.sim.seed`` + episode index).
"""

from __future__ import annotations

import json
import logging
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from lerobot_cli import BIN, run_cli
from lerobot_daiss import features

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

CONFIGS = Path(__file__).parents[2] / "configs"
SLOW_FRAME = Path(__file__).with_name("slow_frame.py")
SEED = 11
SLOW_CALL, SLOW_S = 40, 0.8
"""The 40th observation (in the first episode) waits 0.8 s: longer than the 0.5 s pause that
used to start a new episode."""
MAX_STEP_M = 0.02
"""Largest tool-tip move between two frames of one procedure (the clinician moves ≤ 5 mm
per 15 Hz frame); a new seed's start pose is ≥ 5 cm away once the probe has left it."""


def with_slow_frame(entry: str, *args: str) -> list[str]:
    return [sys.executable, str(SLOW_FRAME), str(SLOW_CALL), str(SLOW_S), entry, *args]


def episode_frames(root: Path) -> dict[int, pd.DataFrame]:
    frames = pd.concat(pd.read_parquet(f) for f in sorted(root.glob("data/**/*.parquet")))
    return {
        int(ep): group.sort_values("frame_index") for ep, group in frames.groupby("episode_index")
    }


def start_states(seeds) -> dict[int, np.ndarray]:
    """``observation.state`` of the first frame of a fresh episode on each seed."""
    from lerobot_daiss.sim.simulation import DaissSimulation

    sim = DaissSimulation()
    return {seed: (sim.reset(seed), sim.observe().state)[1] for seed in seeds}


def assert_one_seed_per_episode(root: Path, log: str, first_seed: int) -> None:
    """Each episode starts on its seed's start pose, moves without jumps, its phases never go
    back, and the follower's end-of-episode line reports it with its own frame count."""
    names = features.state_names()
    poses = [names.index(n) for n in features.action_names()]
    joints = [names.index(n) for arm in features.ARMS for n in features.joint_names(arm)]
    phase = names.index(features.PHASE_NAME)
    episodes = episode_frames(root)
    starts = start_states(first_seed + ep for ep in episodes)
    for ep, frames in episodes.items():
        state = np.stack(frames["observation.state"].to_numpy())
        seed = first_seed + ep
        np.testing.assert_allclose(
            state[0, poses + joints], starts[seed][poses + joints], atol=1e-5,
            err_msg=f"episode {ep} does not start on seed {seed}",
        )  # fmt: skip
        tips = state[:, poses].reshape(len(state), 2, 7)[:, :, :3]
        steps = np.linalg.norm(np.diff(tips, axis=0), axis=2).max(axis=1)
        assert steps.max() < MAX_STEP_M, (
            f"episode {ep}: a tool tip jumps {1e3 * steps.max():.0f} mm at frame "
            f"{int(steps.argmax()) + 1} of {len(state)} (another seed's start pose)"
        )
        phases = state[:, phase].astype(int).tolist()
        assert phases[0] == 0 and phases == sorted(phases), f"episode {ep}: phases {phases}"
        ended = re.findall(rf"sim episode {ep} \(seed {seed}\) ended after (\d+) frames", log)
        assert ended == [str(len(state))], f"episode {ep}: end-of-episode lines {ended}"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """lerobot-record: two 4 s episodes from configs/record_sim.yaml, one slow frame."""
    work = tmp_path_factory.mktemp("lerobot_record")
    root = work / "dataset"
    log = run_cli(
        with_slow_frame(
            "lerobot.scripts.lerobot_record:main",
            f"--config_path={CONFIGS / 'record_sim.yaml'}",
            f"--dataset.root={root}",
            "--dataset.num_episodes=2",
            "--dataset.episode_time_s=4",
            f"--robot.sim.seed={SEED}",
            f"--teleop.sim.seed={SEED}",
            f"--robot.calibration_dir={work / 'calibration'}",
        ),
        timeout=600,
    )
    return root, log


def test_lerobot_record_keeps_each_episode_on_one_seed_through_a_slow_frame(recorded):
    root, log = recorded
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 2
    assert_one_seed_per_episode(root, log, SEED)


def sim_demos_args(root: Path, work: Path, episodes: int, *extra: str) -> list[str]:
    return [
        f"--dataset.root={root}",
        f"--dataset.num_episodes={episodes}",
        "--dataset.episode_time_s=4",
        f"--robot.sim.seed={SEED}",
        f"--teleop.sim.seed={SEED}",
        f"--robot.calibration_dir={work / 'calibration'}",
        *extra,
    ]


def summary_line(log: str) -> dict:
    return json.loads(next(line for line in log.splitlines() if line.startswith('{"episodes"')))


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """daiss-sim-demos: the same two 4 s episodes, the same slow frame."""
    work = tmp_path_factory.mktemp("sim_demos")
    root = work / "dataset"
    entry = "lerobot_daiss.recording.sim_demos:main"
    log = run_cli(with_slow_frame(entry, *sim_demos_args(root, work, 2)), timeout=600)
    return root, work, log


def test_daiss_sim_demos_keeps_each_episode_on_one_seed_through_a_slow_frame(generated):
    root, _, log = generated
    assert_one_seed_per_episode(root, log, SEED)
    info = json.loads((root / "meta" / "info.json").read_text())
    summary = summary_line(log)
    assert summary["episodes"] == info["total_episodes"] == 2
    assert summary["frames"] == info["total_frames"] == 2 * 4 * 15  # time up: 4 s each
    assert summary["successes"] == 0  # 4 s is not a procedure
    assert summary["episodes_per_min"] > 0


def test_daiss_sim_demos_writes_the_dataset_schema_lerobot_record_writes(recorded, generated):
    ours, theirs = (
        json.loads((r / "meta" / "info.json").read_text()) for r in (generated[0], recorded[0])
    )
    for key in ("codebase_version", "fps", "robot_type", "chunks_size", "data_path", "video_path"):
        assert ours[key] == theirs[key], key
    assert list(ours["features"]) == list(theirs["features"])
    for name, feature in theirs["features"].items():
        assert ours["features"][name] == feature, name  # dtype, shape, names, video info


def test_daiss_sim_demos_refuses_an_existing_dataset_and_resumes_it(generated, tmp_path):
    source, work, first_log = generated
    root = tmp_path / "dataset"
    shutil.copytree(source, root)
    refused = subprocess.run(
        [str(BIN / "daiss-sim-demos"), *sim_demos_args(root, work, 1)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert refused.returncode != 0
    assert f"{root} already exists: pass --resume=true" in refused.stderr
    log = run_cli(
        [str(BIN / "daiss-sim-demos"), *sim_demos_args(root, work, 1, "--resume=true")], 600
    )
    assert summary_line(log)["episodes"] == 1
    assert json.loads((root / "meta" / "info.json").read_text())["total_episodes"] == 3
    assert_one_seed_per_episode(root, first_log + log, SEED)  # episode 2 on seed SEED + 2


def test_daiss_sim_demos_ends_an_episode_when_the_clinician_is_done(tmp_path, caplog):
    from lerobot_daiss.recording.sim_demos import (
        SimDemosConfig,
        SimDemosDatasetConfig,
        record_sim_demos,
    )

    caplog.set_level(logging.INFO)
    root = tmp_path / "dataset"
    cfg = SimDemosConfig(
        dataset=SimDemosDatasetConfig(root=root, num_episodes=1, episode_time_s=45),
    )
    cfg.robot.calibration_dir = tmp_path / "calibration"
    summary = record_sim_demos(cfg)
    assert summary["episodes"] == 1 and summary["successes"] == 1
    assert summary["frames"] < 45 * 15, "the episode ran to the time limit"
    assert_one_seed_per_episode(root, caplog.text, 0)
    state = np.stack(episode_frames(root)[0]["observation.state"].to_numpy())
    assert state[-1, features.state_names().index(features.PHASE_NAME)] == 3  # insertion
