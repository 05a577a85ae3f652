"""PhaseACT unit tests on a synthetic DAISS dataset (LeRobot's factories, real processors)."""

from __future__ import annotations

import logging
import socket

import draccus
import pytest
import torch
import torchvision
from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.policies import get_policy_class, make_pre_post_processors
from lerobot.processor import bind_relative_anchor
from lerobot.utils.constants import ACTION, OBS_STATE
from torchvision.ops.misc import FrozenBatchNorm2d

from lerobot_daiss.features import PHASE_NAME, image_feature_key, state_names
from lerobot_daiss.phases import N_PHASES, Phase
from lerobot_daiss.policies.phase_act import (
    PhaseACTConfig,
    PhaseACTPolicy,
    PhaseFromStateStep,
)
from lerobot_daiss.policies.phase_act.modeling_phase_act import ImageEncoder
from lerobot_daiss.policies.phase_act.processor_phase_act import OBS_PHASE

# Short chunks so that most chunks of a 24-frame episode cross a phase boundary.
TEST = {"chunk_size": 8, "n_action_steps": 4}
PHASE_INDEX = state_names().index(PHASE_NAME)
DETERMINISTIC = {**TEST, "use_vae": False, "dropout": 0.0}


def frame_phases(dataset) -> tuple[torch.Tensor, torch.Tensor]:
    """Ground truth straight from the data: (phase, episode) of every frame, by ``index``."""
    table = dataset.hf_dataset.select_columns(["index", "episode_index", OBS_STATE])
    column = dataset.meta.features[OBS_STATE]["names"].index(PHASE_NAME)
    index = torch.as_tensor(table["index"])
    phase = torch.full((int(index.max()) + 1,), -1)
    episode = torch.full_like(phase, -1)
    phase[index] = torch.as_tensor([row[column] for row in table[OBS_STATE]]).round().long()
    episode[index] = torch.as_tensor(table["episode_index"])
    return phase, episode


def expected_step_phases(dataset, indices, n_steps) -> tuple[torch.Tensor, torch.Tensor]:
    """(phase of each chunk step's own frame, step is inside the episode), each (B, S)."""
    phase, episode = frame_phases(dataset)
    frames = torch.tensor(indices)[:, None] + torch.arange(n_steps)
    inside = episode[frames.clamp(max=len(phase) - 1)] == episode[torch.tensor(indices)][:, None]
    inside &= frames < len(phase)
    return phase[frames.clamp(max=len(phase) - 1)], inside


def head_outputs(policy):
    """Capture the probe/needle head outputs of the next forward, with retained grads."""
    captured = {}

    def hook(_module, _args, out):
        for key in ("probe", "needle"):
            out[key].retain_grad()
        captured.update(out)

    return captured, policy.model.register_forward_hook(hook)


# Frames whose chunks cross phase boundaries, and some near an episode end (padding).
INDICES = [0, 3, 6, 9, 12, 15, 18, 21, 26, 33, 40, 47]


def test_registered_and_found_by_lerobot_factories():
    assert PreTrainedConfig.get_choice_class("phase_act") is PhaseACTConfig
    assert get_policy_class("phase_act") is PhaseACTPolicy
    pre, _ = make_pre_post_processors(PhaseACTConfig(device="cpu"))
    phase_steps = [s for s in pre.steps if isinstance(s, PhaseFromStateStep)]
    assert [s.phase_index for s in phase_steps] == [state_names().index(PHASE_NAME)]


def test_phase_weight_scales_exactly_its_own_steps(build, dataset_root):
    built = build(dataset_root, **DETERMINISTIC)
    policy = built.policy
    policy.train()
    batch = built.batch(INDICES)
    step_phase, inside = expected_step_phases(built.dataset, INDICES, TEST["chunk_size"])
    assert torch.equal(inside, ~batch["action_is_pad"])
    changed = int(Phase.ANATOMICAL_SCANNING)
    assert (step_phase[inside] == changed).any() and (step_phase[inside] != changed).any()

    def run(weights):
        policy.phase_loss_weights.copy_(torch.tensor(weights))
        policy.zero_grad()
        captured, handle = head_outputs(policy)
        loss, logs = policy.forward(batch)
        loss.backward()
        handle.remove()
        grad = torch.cat([captured["probe"].grad, captured["needle"].grad], dim=-1)
        return loss.detach(), logs, grad

    loss_a, logs_a, grad_a = run([1.0, 2.0, 1.0, 2.0])
    loss_b, logs_b, grad_b = run([1.0, 7.0, 1.0, 2.0])

    key = f"loss_{Phase(changed).name.lower()}"
    assert loss_b != loss_a
    torch.testing.assert_close(loss_b - loss_a, torch.tensor(logs_a[key] * (7.0 / 2.0 - 1.0)))
    torch.testing.assert_close(torch.tensor(logs_b[key]), torch.tensor(logs_a[key] * 3.5))
    differs = (grad_b != grad_a).any(-1)
    assert torch.equal(differs, inside & (step_phase == changed))
    torch.testing.assert_close(grad_b[differs], 3.5 * grad_a[differs])
    # Padded steps get no gradient at all.
    assert not grad_a[~inside].any()
    # The logged per-phase and per-head terms both add up to the action loss.
    phase_sum = sum(logs_a[f"loss_{p.name.lower()}"] for p in Phase)
    assert phase_sum == pytest.approx(logs_a["probe_loss"] + logs_a["needle_loss"], rel=1e-5)
    assert phase_sum == pytest.approx(loss_a.item(), rel=1e-5)


def test_step_weight_follows_future_frames_not_current(build, dataset_root):
    built = build(dataset_root, **DETERMINISTIC)
    built.policy.train()
    step_phase, inside = expected_step_phases(built.dataset, INDICES, TEST["chunk_size"])
    # Pick a frame whose own phase differs from a later step of its chunk.
    row = next(
        i for i in range(len(INDICES)) if (step_phase[i][inside[i]] != step_phase[i, 0]).any()
    )
    batch = built.batch([INDICES[row]])
    weights = torch.zeros(N_PHASES)
    weights[step_phase[row, 0]] = 1.0  # only the current frame's phase counts
    built.policy.phase_loss_weights.copy_(weights)
    loss_current_only, _ = built.policy.forward(batch)
    weights = 1.0 - weights  # only the other phases count
    built.policy.phase_loss_weights.copy_(weights)
    loss_others, _ = built.policy.forward(batch)
    assert loss_others > 0 and loss_current_only > 0


def test_probe_and_needle_heads_are_decoupled(build, dataset_root):
    built = build(dataset_root, **DETERMINISTIC)
    policy = built.policy
    policy.train()
    batch = built.batch(INDICES[:6])

    captured, handle = head_outputs(policy)
    policy.forward(batch)
    handle.remove()
    probe_params = list(policy.model.probe_head.parameters())
    needle_params = list(policy.model.needle_head.parameters())
    assert all(
        g is None
        for g in torch.autograd.grad(
            captured["probe"].sum(), needle_params, retain_graph=True, allow_unused=True
        )
    )
    assert all(
        g is None
        for g in torch.autograd.grad(captured["needle"].sum(), probe_params, allow_unused=True)
    )

    # Through the real loss: moving only the needle targets leaves the probe head's gradient.
    def head_grads(b):
        policy.zero_grad()
        policy.forward(b)[0].backward()
        return [p.grad.clone() for p in probe_params], [p.grad.clone() for p in needle_params]

    probe_a, needle_a = head_grads(batch)
    moved = dict(batch)
    moved[ACTION] = batch[ACTION].clone()
    moved[ACTION][..., policy.model.needle_idx] += 0.5
    probe_b, needle_b = head_grads(moved)
    assert all(torch.equal(a, b) for a, b in zip(probe_a, probe_b, strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(needle_a, needle_b, strict=True))


def test_phase_embedding_changes_the_output(build, dataset_root):
    built = build(dataset_root, **TEST)
    policy = built.policy
    obs = built.observation(INDICES[4])
    chunks = []
    for phase in Phase:
        o = dict(obs)
        o[OBS_PHASE] = torch.tensor([int(phase)])
        chunks.append(policy.predict_action_chunk(o))
    for a in range(N_PHASES):
        for b in range(a + 1, N_PHASES):
            assert not torch.allclose(chunks[a], chunks[b])
    # With identical embedding rows the phase no longer matters: it acts through them only.
    with torch.no_grad():
        policy.model.phase_embed.weight[:] = policy.model.phase_embed.weight[0]
    o = dict(obs)
    o[OBS_PHASE] = torch.tensor([3])
    same = policy.predict_action_chunk(o)
    o[OBS_PHASE] = torch.tensor([0])
    torch.testing.assert_close(same, policy.predict_action_chunk(o))


def test_shuffled_feature_names(build, shuffled_root):
    # LeRobot's relative-action step is positional: a shuffled layout trains absolute actions.
    built = build(shuffled_root, **DETERMINISTIC, use_relative_actions=False)
    policy, names = built.policy, built.meta.features
    assert built.config.action_names == names[ACTION]["names"]
    assert built.config.state_names == names[OBS_STATE]["names"]
    assert built.config.action_names[:7] != [n for n in built.config.action_names if "probe" in n]

    # The processor reads the raw phase by name.
    index = 30
    raw = built.dataset[index][OBS_STATE]
    obs = built.observation(index)
    assert obs[OBS_PHASE].item() == round(raw[built.config.state_names.index(PHASE_NAME)].item())
    plan = [built.config.state_names[i] for i in policy.model.plan_idx]
    assert sorted(plan) == sorted(n for n in built.config.state_names if n.startswith("plan."))
    assert PHASE_NAME not in [built.config.state_names[i] for i in policy.model.proprio_idx]

    # Head outputs land on their own names, wherever those sit.
    with torch.no_grad():
        for head, value in ((policy.model.probe_head, 1.0), (policy.model.needle_head, -1.0)):
            head[-1].weight.zero_()
            head[-1].bias.fill_(value)
    actions = policy.predict_action_chunk(obs)[0, 0]
    for name, value in zip(built.config.action_names, actions.tolist(), strict=True):
        assert value == (1.0 if name.startswith("probe.") else -1.0), name

    # Training runs: the per-frame phase lookup agrees with the live phase read by name.
    policy.train()
    loss, _ = policy.forward(built.batch([0, 10, 20, 30]))
    assert torch.isfinite(loss)


def test_relative_actions_refuse_a_state_that_does_not_start_with_the_actions(build, shuffled_root):
    with pytest.raises(ValueError, match="begin with the action names"):
        build(shuffled_root, **DETERMINISTIC)


def test_phase_loss_weights_validation():
    for bad in ([1.0, 2.0, 1.0], [1.0] * 5, [1.0, -1.0, 1.0, 1.0], [0.0] * 4):
        with pytest.raises(ValueError, match="phase_loss_weights"):
            PhaseACTConfig(device="cpu", phase_loss_weights=bad)
    # On the command line draccus wraps the config's error; the cause names the problem.
    with pytest.raises(draccus.utils.ParsingError) as error:
        draccus.parse(PhaseACTConfig, args=["--device=cpu", "--phase_loss_weights=[1,2,1]"])
    assert "one weight per phase" in str(error.value.__cause__)
    cfg = draccus.parse(PhaseACTConfig, args=["--device=cpu", "--phase_loss_weights=[1,2,1,2]"])
    assert cfg.phase_loss_weights == [1.0, 2.0, 1.0, 2.0]


CAMERAS = [image_feature_key(c) for c in ("probe_wrist", "needle_wrist", "overhead")]


def test_nan_in_batch_is_reported(build, dataset_root):
    built = build(dataset_root, **TEST, external_cameras=CAMERAS)
    policy = built.policy
    batch = built.batch(INDICES[:4])
    for key in (image_feature_key("ultrasound"), image_feature_key("overhead"), OBS_STATE, ACTION):
        bad = dict(batch)
        bad[key] = batch[key].clone()
        bad[key].view(-1)[5] = float("nan")
        with pytest.raises(ValueError, match=rf"NaN or inf in \['{key}'\]"):
            policy.forward(bad)
    obs = built.observation(3)
    obs[image_feature_key("probe_wrist")] = obs[image_feature_key("probe_wrist")].clone()
    obs[image_feature_key("probe_wrist")][0, 0, 0, 0] = float("inf")
    with pytest.raises(ValueError, match="NaN or inf"):
        policy.select_action(obs)


def _config(names: list[str]) -> PhaseACTConfig:
    """A config built without a dataset (as for an env), with the given state names."""
    return PhaseACTConfig(
        device="cpu",
        state_names=names,
        input_features={
            OBS_STATE: PolicyFeature(FeatureType.STATE, (len(names),)),
            image_feature_key("ultrasound"): PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
        },
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (14,))},
    )


def test_missing_phase_or_plan_is_an_error_at_construction():
    with pytest.raises(ValueError, match="'phase'"):
        PhaseACTPolicy(_config([n for n in state_names() if n != PHASE_NAME]))
    with pytest.raises(ValueError, match="plan"):
        PhaseACTPolicy(_config([n for n in state_names() if not n.startswith("plan.")]))


def test_batch_that_skipped_the_preprocessor_is_an_error():
    policy = PhaseACTPolicy(_config(state_names()))
    batch = {
        OBS_STATE: torch.zeros(1, len(state_names())),
        image_feature_key("ultrasound"): torch.zeros(1, 3, 48, 64),
    }
    with pytest.raises(KeyError, match="pre-processor"):
        policy.predict_action_chunk(batch)


def test_mask_loss_needs_per_frame_phases(build, dataset_root):
    built = build(dataset_root, **TEST)
    batch = built.batch(INDICES[:3])
    policy = PhaseACTPolicy(built.config)  # no dataset_meta: no tables
    with pytest.raises(RuntimeError, match="set_frame_tables"):
        policy.forward(batch)
    tables = built.policy._tables
    policy.set_frame_tables(tables._replace(phase=torch.zeros(1000, dtype=torch.long)))
    late = built.batch([20])
    assert late[OBS_PHASE].item() != 0
    with pytest.raises(ValueError, match="another dataset"):
        policy.forward(late)


def test_save_load_round_trip_is_bit_identical(build, dataset_root, tmp_path):
    built = build(dataset_root, **TEST, use_phase_head=True)
    obs = built.observation(17)
    built.policy.eval()
    before = built.policy.predict_action_chunk(obs)
    built.policy.save_pretrained(tmp_path)
    built.pre.save_pretrained(tmp_path)
    built.post.save_pretrained(tmp_path)

    loaded = PhaseACTPolicy.from_pretrained(tmp_path)
    pre, post = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    raw = {k: v for k, v in built.dataset[17].items() if k.startswith("observation.")}
    after = loaded.predict_action_chunk(pre(raw))
    assert torch.equal(before, after)
    assert loaded.config.action_names == built.config.action_names
    assert torch.equal(post(after), built.post(before))


def test_select_action_queue_replans_on_phase_change(build, dataset_root):
    """Absolute actions: the next phase's chunk starts at once."""
    built = build(dataset_root, **TEST, use_relative_actions=False)
    policy = built.policy
    policy.reset()
    obs = built.observation(1)
    first = policy.select_action(obs)
    assert first.shape == (1, 14)
    assert len(policy._action_queue) == TEST["n_action_steps"] - 1
    policy.select_action(obs)
    assert len(policy._action_queue) == TEST["n_action_steps"] - 2
    moved = dict(obs)
    moved[OBS_PHASE] = (obs[OBS_PHASE] + 1) % N_PHASES
    policy.select_action(moved)
    assert len(policy._action_queue) == TEST["n_action_steps"] - 1


def test_relative_chunk_plays_out_across_a_phase_change(build, dataset_root):
    """Relative actions: LeRobot's step keeps the chunk's anchor until the queue runs dry, so
    a phase change must not start a new chunk on the old anchor; the served absolute actions
    are those of the chunk as if the phase had not changed."""
    built = build(dataset_root, **TEST)
    bind_relative_anchor(built.policy, built.pre)
    raw = {k: v for k, v in built.dataset[1].items() if k.startswith("observation.")}
    moved = dict(raw)
    moved["observation.state"] = raw["observation.state"].clone()
    moved["observation.state"][:3] += 0.01  # the probe 10 mm on, in the next phase
    moved["observation.state"][PHASE_INDEX] = (raw["observation.state"][PHASE_INDEX] + 1) % 4

    def served(second):
        built.policy.reset()
        built.pre.reset()
        return [built.post(built.policy.select_action(built.pre(obs))) for obs in (raw, second)]

    steady, switched = served(raw), served(moved)
    torch.testing.assert_close(switched[1], steady[1])


def test_temporal_ensembling_averages_overlapping_chunks(build, dataset_root, monkeypatch):
    coeff = 0.3
    built = build(
        dataset_root,
        chunk_size=8,
        n_action_steps=1,
        temporal_ensemble_coeff=coeff,
        use_relative_actions=False,
    )
    policy, obs = built.policy, built.observation(2)
    # Chunk number j (0, 1, 2, ...) predicts the value 10·j + s at its step s.
    calls = []

    def chunk(batch, **kwargs):
        calls.append(len(calls))
        return (10.0 * calls[-1] + torch.arange(8.0))[None, :, None].expand(1, 8, 14)

    monkeypatch.setattr(policy, "predict_action_chunk", chunk)
    policy.reset()
    actions = [policy.select_action(obs)[0, 0].item() for _ in range(3)]
    # At call t, chunk j (made at call j) offers its step t - j; ACT weighs the oldest
    # prediction by exp(0), the next by exp(-coeff), ...
    for t, got in enumerate(actions):
        values = torch.tensor([10.0 * j + (t - j) for j in range(t + 1)])
        weights = torch.exp(-coeff * torch.arange(t + 1.0))
        assert got == pytest.approx(float((weights * values).sum() / weights.sum()), rel=1e-6)
    assert actions[2] != pytest.approx(20.0)  # not just the newest chunk


def test_temporal_ensembling_refuses_relative_actions():
    with pytest.raises(ValueError, match="use_relative_actions=false"):
        PhaseACTConfig(device="cpu", n_action_steps=1, temporal_ensemble_coeff=0.01)


def test_phase_head_reports_disagreement(build, dataset_root, caplog):
    built = build(dataset_root, **TEST, use_phase_head=True)
    policy = built.policy
    policy.train()
    _, logs = policy.forward(built.batch(INDICES[:4]))
    assert {"phase_head_loss", "phase_head_acc"} <= set(logs)
    with torch.no_grad():
        policy.model.phase_head.weight.zero_()
        policy.model.phase_head.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 5.0]))
    obs = built.observation(0)
    assert obs[OBS_PHASE].item() == 0
    with caplog.at_level(logging.WARNING):
        policy.predict_action_chunk(obs)
    assert policy.predicted_phase.tolist() == [3]
    assert policy.phase_disagreement.tolist() == [True]
    assert "NEEDLE_INSERTION" in caplog.text and "PROBE_POSITIONING" in caplog.text


def test_backbone_only_from_a_local_file(build, dataset_root, tmp_path, monkeypatch):
    def no_network(*args, **kwargs):
        raise AssertionError("PhaseACT tried to open a network connection")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    reference = ImageEncoder(PhaseACTConfig(device="cpu"), 3, stem_kernel=3)
    path = tmp_path / "camera_backbone.pt"
    torch.save(reference.body.state_dict(), path)
    built = build(
        dataset_root, **TEST, pretrained_backbone_path=str(path), external_cameras=CAMERAS
    )
    for a, b in zip(
        reference.body.parameters(), built.policy.model.camera_encoder.parameters(), strict=True
    ):
        assert torch.equal(a, b)
    # The ultrasound trunk takes the same file with its first conv summed to one channel.
    us = ImageEncoder(PhaseACTConfig(device="cpu"), 1, stem_kernel=3, pretrained_path=str(path))
    torch.testing.assert_close(us.body[0].weight, reference.body[0].weight.sum(1, keepdim=True))
    # A checkpoint loads without the backbone file (its weights are in the checkpoint).
    built.policy.save_pretrained(tmp_path / "ckpt")
    path.unlink()
    PhaseACTPolicy.from_pretrained(tmp_path / "ckpt")
    # A torchvision ResNet trunk: random init with trainable BatchNorm, or a local
    # torchvision-format file (its fc weights are ignored) with frozen BatchNorm.
    small = {
        **TEST,
        "vision_backbone": "resnet18",
        "dim_model": 64,
        "n_heads": 4,
        "external_cameras": CAMERAS,
    }
    scratch = build(dataset_root, **small).policy.model.camera_encoder
    assert isinstance(scratch.body.bn1, torch.nn.BatchNorm2d) and scratch.out_channels == 512
    resnet = torchvision.models.resnet18(weights=None)
    torch.save(resnet.state_dict(), path)
    loaded = build(dataset_root, **small, pretrained_backbone_path=str(path)).policy
    assert isinstance(loaded.model.camera_encoder.body.bn1, FrozenBatchNorm2d)
    assert torch.equal(
        loaded.model.camera_encoder.body.layer4[1].conv2.weight, resnet.layer4[1].conv2.weight
    )


def test_per_sample_loss_for_sample_weighting(build, dataset_root):
    built = build(dataset_root, **TEST)
    built.policy.train()
    per_sample, logs = built.policy.forward(built.batch(INDICES[:5]), reduction="none")
    assert per_sample.shape == (5,) and torch.isfinite(per_sample).all()
    assert "kld_loss" in logs
