"""PhaseACT learns: on a recorded demonstration its open-loop needle targets come within a
millimetre of the clinician's (slow: records one episode, trains for about a minute)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from lerobot.utils.constants import ACTION

from lerobot_cli import BIN, run_cli
from lerobot_daiss.features import action_names

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

NEEDLE = [action_names().index(f"needle.{a}") for a in "xyz"]
BOUND_MM = 1.0
"""Open-loop needle-target error (mm, over a predicted chunk; median over the frames) that
the trained policy must beat on its frames: half the smallest lesion radius of the simulated
phantoms (2 mm), so that an error this size would still leave the tip inside every lesion.
Untrained, the policy predicts about the mean offset, so its error is how far the needle
moves within a chunk. The median, not the mean: the few frames where the needle starts a
fast travel move weigh on the mean far beyond their number."""
STEPS = 1000
SMALL = {
    "chunk_size": 10,
    "n_action_steps": 5,
    "dim_model": 64,
    "n_heads": 4,
    "dim_feedforward": 128,
    "cnn_channels": [16, 32, 32, 48],
    "use_vae": False,
    "dropout": 0.0,
    "optimizer_lr": 1e-3,
}


@pytest.fixture(scope="module")
def recorded_root(tmp_path_factory):
    """One procedure recorded by ``daiss-sim-demos`` (the clinician, through the devices)."""
    root = tmp_path_factory.mktemp("learns") / "demo"
    run_cli(
        [
            str(BIN / "daiss-sim-demos"),
            f"--dataset.root={root}",
            "--dataset.repo_id=daiss/learns",
            "--dataset.num_episodes=1",
            "--robot.sim.seed=5",
        ],
        timeout=600,
    )
    return root


def needle_errors_mm(built, indices) -> np.ndarray:
    """Mean distance (mm) between the predicted needle targets of a whole chunk and the
    recorded ones, per frame (steps past the episode's end left out)."""
    policy = built.policy
    policy.eval()
    errors = []
    for index in indices:
        item = built.dataset[int(index)]
        obs = built.pre({k: v for k, v in item.items() if k.startswith("observation.")})
        with torch.no_grad():
            chunk = built.post(policy.predict_action_chunk(obs))[0]  # absolute targets
        valid = ~item["action_is_pad"]
        delta = chunk[valid][:, NEEDLE] - item[ACTION][valid][:, NEEDLE]
        errors.append(1000.0 * float(delta.norm(dim=-1).mean()))
    return np.asarray(errors)


def test_phase_act_fits_a_recorded_demonstration(build, recorded_root):
    from lerobot.datasets import LeRobotDataset

    built = build(recorded_root, repo_id="daiss/learns", **SMALL)
    policy = built.policy
    frames = np.arange(built.meta.total_frames)
    probe = frames[:: max(1, len(frames) // 60)]
    before = needle_errors_mm(built, probe)

    # Decode every frame once (the unused camera streams too), then train from memory.
    keys = ("index", ACTION, "action_is_pad", "observation.state", built.config.ultrasound_key)
    items = [{k: built.dataset[int(i)][k] for k in keys} for i in frames]
    generator = torch.Generator().manual_seed(0)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=SMALL["optimizer_lr"])
    losses = []
    policy.train()
    for _ in range(STEPS):
        pick = torch.randint(len(items), (16,), generator=generator)
        raw = torch.utils.data.default_collate([items[i] for i in pick])
        loss, _ = policy.forward(built.pre(raw))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    after = needle_errors_mm(built, probe)
    before_mm, after_mm = np.median(before), np.median(after)
    print(f"needle target error (median): {before_mm:.2f} mm before, {after_mm:.2f} mm after")

    assert isinstance(built.dataset, LeRobotDataset)
    assert np.mean(losses[-20:]) < 0.5 * np.mean(losses[:20])
    assert after_mm < BOUND_MM, (before_mm, after_mm, np.percentile(after, 90))
    assert after_mm < 0.5 * before_mm, (before_mm, after_mm)
