"""Fixtures for the PhaseACT tests: small synthetic DAISS datasets and a policy factory."""

from __future__ import annotations

import random

import pytest
import torch

from lerobot_daiss.features import action_names, state_names
from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

IMAGE_SHAPE = (48, 64)
ULTRASOUND_SHAPE = (64, 64)  # differs from the cameras, as in the daiss env


@pytest.fixture(scope="session")
def dataset_root(tmp_path_factory):
    """Three 24-frame episodes with the DAISS features in their contract order."""
    root = tmp_path_factory.mktemp("phase_act") / "ds"
    return make_synthetic_dataset(
        root,
        n_episodes=3,
        episode_len=24,
        image_shape=IMAGE_SHAPE,
        ultrasound_shape=ULTRASOUND_SHAPE,
    )


@pytest.fixture(scope="session")
def shuffled_root(tmp_path_factory):
    """The same kind of dataset with the action and state names (and data) shuffled."""
    rng = random.Random(3)
    actions, states = action_names(), state_names()
    rng.shuffle(actions)
    rng.shuffle(states)
    root = tmp_path_factory.mktemp("phase_act_shuffled") / "ds"
    return make_synthetic_dataset(
        root,
        n_episodes=2,
        episode_len=24,
        image_shape=IMAGE_SHAPE,
        ultrasound_shape=ULTRASOUND_SHAPE,
        action_order=actions,
        state_order=states,
    )


class Built:
    """A policy made by LeRobot's factories on a dataset, with its processors."""

    def __init__(self, root, repo_id: str = DEFAULT_REPO_ID, **overrides):
        from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
        from lerobot.datasets.factory import resolve_delta_timestamps
        from lerobot.policies import make_policy, make_pre_post_processors

        from lerobot_daiss.policies.phase_act import PhaseACTConfig

        torch.manual_seed(0)
        self.config = PhaseACTConfig(device="cpu", **overrides)
        self.meta = LeRobotDatasetMetadata(repo_id, root=root)
        self.dataset = LeRobotDataset(
            repo_id,
            root=root,
            delta_timestamps=resolve_delta_timestamps(self.config, self.meta),
        )
        self.policy = make_policy(self.config, ds_meta=self.meta)
        self.pre, self.post = make_pre_post_processors(self.config, dataset_stats=self.meta.stats)

    def batch(self, indices) -> dict:
        """Pre-processed training batch of the given dataset frames."""
        items = [self.dataset[i] for i in indices]
        return self.pre(torch.utils.data.default_collate(items))

    def observation(self, index: int) -> dict:
        """Pre-processed observation (batch of one) of a dataset frame."""
        item = self.dataset[index]
        return self.pre({k: v for k, v in item.items() if k.startswith("observation.")})


@pytest.fixture
def build():
    """``build(root, repo_id=..., **config_overrides) -> Built``."""
    return Built
