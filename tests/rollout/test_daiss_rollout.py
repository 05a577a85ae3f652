"""`lerobot-rollout` drives the DAISS follower with a trained PhaseACT checkpoint.

LeRobot's own base/episodic strategies keep only ``.pos``/``.vel`` features of a non-sim
robot; the ``daiss_*`` strategies restore the DAISS contract (`config_daiss_rollout`).
"""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from lerobot_cli import BIN, run_cli
from lerobot_daiss import features
from lerobot_daiss.rollout.config_daiss_rollout import daiss_dataset_features
from lerobot_daiss.rollout.daiss_rollout import restore_daiss_features
from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

CONFIGS = Path(__file__).parents[2] / "configs"


def _context(observation_features: dict, action_features: dict) -> SimpleNamespace:
    """The parts of a `RolloutContext` the strategies touch, as LeRobot filters them."""
    robot = SimpleNamespace(
        robot_type="daiss_follower",
        observation_features=observation_features,
        action_features=action_features,
    )
    joints = [n for n in features.state_names() if n.endswith(".pos")]
    filtered = {"observation.state": {"dtype": "float32", "shape": (14,), "names": joints}}
    return SimpleNamespace(
        hardware=SimpleNamespace(robot_wrapper=robot),
        data=SimpleNamespace(dataset_features=filtered, ordered_action_keys=[]),
    )


def test_restores_the_daiss_state_and_actions_in_place():
    ctx = _context(
        {**dict.fromkeys(features.state_names(), float), "ultrasound": (128, 128, 3)},
        dict.fromkeys(features.action_names(), float),
    )
    dataset_features, action_keys = ctx.data.dataset_features, ctx.data.ordered_action_keys
    restore_daiss_features(ctx)
    # the same objects the inference engine holds, now with the whole contract
    assert ctx.data.dataset_features is dataset_features
    assert ctx.data.ordered_action_keys is action_keys
    assert dataset_features["observation.state"]["names"] == features.state_names()
    assert dataset_features["observation.state"]["shape"] == (35,)
    assert action_keys == features.action_names()
    assert dataset_features == {**dataset_features, **daiss_dataset_features()}


def test_refuses_a_robot_without_the_daiss_features():
    ctx = _context({"shoulder.pos": float}, {"shoulder.pos": float})
    with pytest.raises(ValueError, match="daiss_follower"):
        restore_daiss_features(ctx)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A PhaseACT trained for a few steps on data with the sim follower's image sizes."""
    root = tmp_path_factory.mktemp("rollout")
    make_synthetic_dataset(root / "ds", n_episodes=2, episode_len=24)
    run_cli(
        [
            str(BIN / "lerobot-train"),
            f"--config_path={CONFIGS / 'train_phase_act.yaml'}",
            f"--dataset.repo_id={DEFAULT_REPO_ID}",
            f"--dataset.root={root / 'ds'}",
            "--steps=3",
            "--batch_size=2",
            "--num_workers=0",
            "--save_freq=3",
            f"--output_dir={root / 'train'}",
        ],
        600,
    )
    return root / "train" / "checkpoints" / "last" / "pretrained_model"


def _rollout_args(checkpoint: Path) -> list[str]:
    return [
        str(BIN / "lerobot-rollout"),
        f"--policy.path={checkpoint}",
        "--policy.device=cpu",
        "--robot.type=daiss_follower",
        "--robot.backend=sim",
        "--fps=15",
        "--play_sounds=false",
    ]


@pytest.mark.slow
def test_base_strategy_runs_a_whole_sim_episode(checkpoint):
    log = run_cli([*_rollout_args(checkpoint), "--strategy.type=daiss_base", "--duration=45"], 600)
    assert "Duration limit reached (45s)" in log
    assert "send_action:" not in log and "is missing" not in log  # every action reached the arms
    # the follower logs the episode's ground truth at disconnect; each action is 1/15 s of
    # sim time, so 45 s of rollout at ≥ 7 Hz (a loaded 2-core machine) is ≥ 20 s of it
    ended = [line for line in log.splitlines() if "sim episode 0 (seed 0) ended after" in line]
    assert ended, log[-3000:]
    simulated = re.search(r"\(([\d.]+) s simulated\)", ended[0])
    assert simulated and float(simulated.group(1)) >= 20.0, ended[0]
    assert "Could not return to initial position" not in log


@pytest.mark.slow
def test_episodic_strategy_records_each_procedure(checkpoint, tmp_path):
    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "rollouts"
    run_cli(
        [
            *_rollout_args(checkpoint),
            "--strategy.type=daiss_episodic",
            "--dataset.repo_id=daiss/rollout_phase_act",
            f"--dataset.root={root}",
            "--dataset.fps=15",
            "--dataset.num_episodes=2",
            "--dataset.episode_time_s=4",
            "--dataset.reset_time_s=1",
            "--dataset.single_task=Insert the needle into the lesion",
            "--dataset.push_to_hub=false",
        ],
        600,
    )
    dataset = LeRobotDataset("daiss/rollout_phase_act", root=root)
    assert dataset.num_episodes == 2
    assert dataset.meta.features["observation.state"]["names"] == features.state_names()
    assert dataset.meta.features["action"]["names"] == features.action_names()
    for camera in features.IMAGE_KEYS:
        assert features.image_feature_key(camera) in dataset.meta.features
    # each episode is one procedure on its own phantom: a new seed, so a new plan prior
    import numpy as np

    plan = [features.state_names().index(n) for n in features.PLAN_NAMES]
    episodes = np.asarray(dataset.hf_dataset["episode_index"])
    states = np.stack([np.asarray(s) for s in dataset.hf_dataset["observation.state"]])
    first = [states[np.flatnonzero(episodes == e)[0], plan] for e in (0, 1)]
    assert not np.allclose(first[0], first[1])
    assert all(1 <= np.sum(episodes == e) <= 4 * 15 + 2 for e in (0, 1))
