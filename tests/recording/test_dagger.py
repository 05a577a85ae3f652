"""``daiss-dagger``: the clinician's actions are the labels, whoever drives (slow)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

SEED = 4
"""A seed the scripted clinician completes (tests/clinician)."""


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny untrained PhaseACT saved like a LeRobot checkpoint, and its dataset."""
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies import make_policy, make_pre_post_processors

    from lerobot_daiss.policies.phase_act import PhaseACTConfig
    from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

    tmp = tmp_path_factory.mktemp("dagger")
    root = make_synthetic_dataset(tmp / "ds", n_episodes=2, episode_len=40, use_videos=True)
    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=root)
    config = PhaseACTConfig(device="cpu", chunk_size=8, n_action_steps=4, dim_model=32)
    policy = make_policy(config, ds_meta=meta)
    pre, post = make_pre_post_processors(config, dataset_stats=meta.stats)
    path = tmp / "ckpt"
    for part in (policy, pre, post):
        part.save_pretrained(path)
    return path, root


def run_dagger(checkpoint, out, beta: float) -> tuple[dict, pd.DataFrame]:
    from lerobot_daiss.recording.dagger import main
    from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID

    path, like = checkpoint
    main(
        [
            f"--policy.path={path}",
            f"--dataset.root={out}",
            f"--dataset.like={like}",
            f"--dataset.like_repo_id={DEFAULT_REPO_ID}",
            f"--seeds={SEED}:{SEED + 1}",
            f"--beta={beta}",
        ]
    )
    info = json.loads((out / "meta" / "info.json").read_text())
    frames = pd.concat(pd.read_parquet(f) for f in sorted(out.glob("data/**/*.parquet")))
    return info, frames.sort_values("index")


def expert_actions(seed: int) -> np.ndarray:
    """The clinician driving alone, through the same env."""
    import gymnasium as gym

    import lerobot_daiss.envs  # noqa: F401
    from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
    from lerobot_daiss.envs import ENV_ID

    env = gym.make(ENV_ID, disable_env_checker=True)
    env.reset(seed=seed)
    sim = env.unwrapped
    expert = ScriptedClinician(seed, sim.sim.fr3_T_panda)
    expert.reset(sim.last_observation)
    actions, done = [], False
    while not done and not expert.done:
        actions.append(expert.act(sim.last_observation).astype(np.float32))
        _, _, terminated, truncated, _ = env.step(actions[-1])
        done = terminated or truncated
    return np.stack(actions)


def test_with_beta_one_the_labels_are_the_clinicians_own_procedure(checkpoint, tmp_path):
    info, frames = run_dagger(checkpoint, tmp_path / "beta1", beta=1.0)
    like = json.loads((checkpoint[1] / "meta" / "info.json").read_text())
    assert info["features"] == like["features"]  # merges with the demonstrations
    recorded = np.stack(frames["action"].to_numpy())
    np.testing.assert_array_equal(recorded, expert_actions(SEED))


def test_with_the_policy_driving_the_labels_still_come_from_the_clinician(checkpoint, tmp_path):
    _, frames = run_dagger(checkpoint, tmp_path / "beta0", beta=0.0)
    recorded = np.stack(frames["action"].to_numpy())
    expert = expert_actions(SEED)
    # The untrained policy moves the arms elsewhere, so the clinician's labels part from its
    # own procedure, and stay unit-quaternion poses the arms could be sent.
    n = min(len(recorded), len(expert))
    assert np.abs(recorded[:n] - expert[:n]).max() > 1e-3
    for q in (recorded[:, 3:7], recorded[:, 10:14]):
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)
