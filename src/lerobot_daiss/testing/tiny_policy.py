"""An untrained, tiny PhaseACT on a synthetic DAISS dataset: a real policy, with its pre- and
post-processors, cheap enough for tests of the evaluation and rollout machinery."""

from __future__ import annotations

from pathlib import Path


def untrained_phase_act(directory: Path, chunk_size: int, n_action_steps: int):
    """``(policy, preprocessor, postprocessor)`` of a small PhaseACT (relative actions, no
    VAE, seed 0) built on a 2-episode synthetic dataset written to ``directory / "ds"``."""
    import torch
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies import make_policy, make_pre_post_processors

    from lerobot_daiss.policies.phase_act import PhaseACTConfig
    from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

    root = make_synthetic_dataset(
        Path(directory) / "ds",
        n_episodes=2,
        episode_len=16,
        image_shape=(48, 64),
        ultrasound_shape=(64, 64),
    )
    torch.manual_seed(0)
    config = PhaseACTConfig(
        device="cpu",
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        cnn_channels=[8, 8, 8, 8],
        chunk_size=chunk_size,
        n_action_steps=n_action_steps,
        use_vae=False,
        push_to_hub=False,
    )
    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=root)
    policy = make_policy(config, ds_meta=meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=meta.stats)
    return policy, preprocessor, postprocessor
