"""PhaseACT's inputs and action representation: relative actions through LeRobot's processor
steps, the motion history, and which cameras are inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_daiss.features import action_names, image_feature_key
from lerobot_daiss.policies.phase_act.processor_phase_act import OBS_RAW_POSITIONS

TEST = {"chunk_size": 8, "n_action_steps": 4, "use_vae": False, "dropout": 0.0}
POSITIONS = [i for i, n in enumerate(action_names()) if n.rsplit(".", 1)[1] in "xyz"]
QUATERNIONS = [i for i in range(14) if i not in POSITIONS]


def raw_episode(built, episode: int) -> dict[str, np.ndarray]:
    """``index``, ``action`` and ``observation.state`` of one episode, straight from the data."""
    table = built.dataset.hf_dataset
    rows = np.flatnonzero(np.asarray(table["episode_index"]) == episode)
    return {
        k: np.stack([np.asarray(table[int(r)][k]) for r in rows]).astype(
            np.int64 if k == "index" else np.float32
        )
        for k in ("index", ACTION, OBS_STATE)
    }


def test_relative_stats_are_of_action_minus_first_frame_state(build, dataset_root):
    built = build(dataset_root, **TEST)
    stats = built.config.relative_action_stats
    chunk = built.config.chunk_size
    # Recompute by hand: every chunk inside one episode, action minus the state at its start.
    rel = []
    for ep in range(built.meta.total_episodes):
        e = raw_episode(built, ep)
        for t in range(len(e["index"]) - chunk + 1):
            a = e[ACTION][t : t + chunk].copy()
            a[:, POSITIONS] -= e[OBS_STATE][t, POSITIONS]
            rel.append(a)
    rel = np.concatenate(rel)
    np.testing.assert_allclose(stats["mean"], rel.mean(0), atol=1e-5)
    np.testing.assert_allclose(stats["std"], rel.std(0), rtol=1e-3, atol=1e-6)
    # Orientations stay absolute: their statistics are those of the raw quaternions.
    np.testing.assert_allclose(
        np.asarray(stats["std"])[QUATERNIONS], rel[:, QUATERNIONS].std(0), rtol=1e-3
    )


def test_training_targets_are_relative_and_the_post_processor_restores_absolute(
    build, dataset_root
):
    built = build(dataset_root, **TEST)
    index = 30
    item = built.dataset[index]
    batch = built.pre(torch.utils.data.default_collate([item]))
    stats = built.config.relative_action_stats
    mean, std = torch.tensor(stats["mean"]), torch.tensor(stats["std"])
    expected = item[ACTION].clone()
    expected[:, POSITIONS] -= item[OBS_STATE][POSITIONS]
    torch.testing.assert_close(batch[ACTION][0] * (std + 1e-8) + mean, expected, atol=1e-5, rtol=0)
    # The post-processor turns each predicted (normalised, relative) step back into the
    # absolute target, anchored at the state the pre-processor saw.
    for step in (0, 5):
        absolute = built.post(batch[ACTION][:, step])
        torch.testing.assert_close(absolute[0], item[ACTION][step], atol=1e-5, rtol=0)


def test_inference_history_equals_the_training_history(build, dataset_root):
    built = build(dataset_root, **TEST, history_offsets=[2, 5])
    policy = built.policy
    policy.reset()
    e = raw_episode(built, 1)
    for index in e["index"][:12]:
        obs = built.observation(int(index))
        live = policy._live_history(obs)
        trained = policy._history(built.batch([int(index)]))
        torch.testing.assert_close(live, trained)
    # Known value: 5 frames in, the 2-frame entry is the displacement over 2 frames, mm/frame.
    pos = e[OBS_STATE][:, [0, 1, 2, 7, 8, 9]]
    torch.testing.assert_close(
        live[0, :6], torch.tensor((pos[11] - pos[9]) * 1000.0 / 2, dtype=torch.float32)
    )
    assert OBS_RAW_POSITIONS in obs


def test_history_stops_at_the_episode_start(build, dataset_root):
    built = build(dataset_root, **TEST, history_offsets=[5])
    first = int(raw_episode(built, 1)["index"][0])
    # Two frames into episode 1: five frames back lies in episode 0; the history uses the
    # episode's first frame instead, as a freshly reset policy does.
    hist = built.policy._history(built.batch([first + 2]))
    pos = raw_episode(built, 1)[OBS_STATE][:, [0, 1, 2, 7, 8, 9]]
    torch.testing.assert_close(
        hist[0], torch.tensor((pos[2] - pos[0]) * 1000.0 / 5, dtype=torch.float32)
    )


def test_only_the_named_cameras_are_inputs(build, dataset_root):
    overhead = image_feature_key("overhead")
    ultrasound = image_feature_key("ultrasound")
    plain = build(dataset_root, **TEST)
    assert set(plain.config.image_features) == {ultrasound}
    assert not hasattr(plain.policy.model, "camera_encoder")
    with_cam = build(dataset_root, **TEST, external_cameras=[overhead])
    assert set(with_cam.config.image_features) == {ultrasound, overhead}
    assert with_cam.policy.model.camera_keys == [overhead]
    with pytest.raises(ValueError, match="external_cameras"):
        build(dataset_root, **TEST, external_cameras=["observation.images.nope"])
