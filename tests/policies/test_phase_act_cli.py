"""PhaseACT through LeRobot's real CLIs: lerobot-train (1 process, DDP on 2) and lerobot-eval.

``lerobot-train`` finds ``phase_act`` only through LeRobot's plugin discovery (the installed
``lerobot_robot_daiss`` distribution imports ``lerobot_daiss.policies.phase_act``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.policies import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE

from conftest import ULTRASOUND_SHAPE
from lerobot_cli import BIN, run_cli
from lerobot_daiss.features import IMAGE_KEYS, image_feature_key, state_names
from lerobot_daiss.policies.phase_act import PhaseACTPolicy
from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID

pytestmark = pytest.mark.slow

TRAIN_CONFIG = Path(__file__).parents[2] / "configs" / "train_phase_act.yaml"


def _train_args(root: Path, out: Path, steps: int) -> list[str]:
    return [
        "--policy.type=phase_act",
        f"--dataset.repo_id={DEFAULT_REPO_ID}",
        f"--dataset.root={root}",
        f"--steps={steps}",
        "--batch_size=4",
        f"--output_dir={out}",
        "--policy.push_to_hub=false",
        "--policy.device=cpu",
        f"--save_freq={steps}",
        "--log_freq=1",
        "--num_workers=0",
        "--trackio.enable=false",
        "--policy.phase_loss_weights=[1,2,1,2]",
    ]


class _EvalEnvConfig(EnvConfig):
    """Env features as a DAISS env declares them (not registered: `make_policy` reads them)."""

    def __init__(self, dataset):
        features = {
            ACTION: PolicyFeature(FeatureType.ACTION, (14,)),
            OBS_STATE: PolicyFeature(FeatureType.STATE, (len(state_names()),)),
        }
        for camera in IMAGE_KEYS:
            key = image_feature_key(camera)
            features[key] = PolicyFeature(FeatureType.VISUAL, dataset.meta.features[key]["shape"])
        super().__init__(features=features, features_map={k: k for k in features})

    @property
    def gym_kwargs(self) -> dict:
        return {}


def _load_like_lerobot_eval(checkpoint: Path, dataset):
    """The loading steps of ``lerobot-eval --policy.path=...`` (no dataset, env features)."""
    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    cfg.pretrained_path = checkpoint
    policy = make_policy(cfg=cfg, env_cfg=_EvalEnvConfig(dataset))
    pre, post = make_pre_post_processors(
        policy_cfg=cfg,
        pretrained_path=str(checkpoint),
        preprocessor_overrides={
            "device_processor": {"device": "cpu"},
            "rename_observations_processor": {"rename_map": {}},
        },
    )
    return policy, pre, post


def test_lerobot_train_then_load(dataset_root, tmp_path):
    from lerobot.datasets import LeRobotDataset

    out = tmp_path / "train"
    cmd = [
        str(BIN / "lerobot-train"),
        f"--config_path={TRAIN_CONFIG}",
        *_train_args(dataset_root, out, steps=5),
    ]
    log = run_cli(cmd, 300)
    for key in ("probe_loss", "needle_loss", "loss_anatomical_scanning", "phase_head_acc"):
        assert key in log
    checkpoint = out / "checkpoints" / "last" / "pretrained_model"

    dataset = LeRobotDataset(DEFAULT_REPO_ID, root=dataset_root)
    obs = {k: v for k, v in dataset[30].items() if k.startswith("observation.")}
    direct = PhaseACTPolicy.from_pretrained(checkpoint)
    policy, pre, post = _load_like_lerobot_eval(checkpoint, dataset)
    assert isinstance(policy, PhaseACTPolicy)
    chunk = policy.predict_action_chunk(pre(obs))
    assert torch.equal(chunk, direct.predict_action_chunk(pre(obs)))
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 14) and torch.isfinite(action).all()

    # The real lerobot-eval on the simulated procedure (a short episode).
    log = run_cli(
        [
            str(BIN / "lerobot-eval"),
            f"--policy.path={checkpoint}",
            "--policy.device=cpu",
            "--env.type=daiss",
            "--env.sim.episode_s=0.667",
            # the size it was trained on (PhaseACT refuses another: input_check)
            f"--env.sim.ultrasound_height={ULTRASOUND_SHAPE[0]}",
            f"--env.sim.ultrasound_width={ULTRASOUND_SHAPE[1]}",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        300,
    )
    assert "End of eval" in log


def test_a_killed_training_resumes_to_its_final_step(dataset_root, tmp_path):
    """``lerobot-train`` killed (SIGKILL) after its first checkpoint, then ``--resume=true``
    from that checkpoint's train_config.json: the run ends at the step first asked for."""
    out, steps = tmp_path / "train", 40
    args = _train_args(dataset_root, out, steps=steps)
    args[args.index(f"--save_freq={steps}")] = "--save_freq=2"
    cmd = [str(BIN / "lerobot-train"), f"--config_path={TRAIN_CONFIG}", *args]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    config = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    with subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) as run:
        deadline = time.monotonic() + 300
        while not config.is_file() and run.poll() is None:  # `last` written after the step's
            assert time.monotonic() < deadline, "no first checkpoint"
            time.sleep(0.05)
        run.kill()
        stderr = run.communicate()[1].decode(errors="replace")
    assert run.returncode == -signal.SIGKILL, stderr[-3000:]
    saved = sorted(p.name for p in (out / "checkpoints").iterdir() if p.name != "last")
    assert saved and int(saved[-1]) < steps  # killed mid-way, not at the end

    log = run_cli([str(BIN / "lerobot-train"), f"--config_path={config}", "--resume=true"], 600)
    assert "Resum" in log or "resum" in log
    final = out / "checkpoints" / f"{steps:06d}" / "training_state" / "training_step.json"
    assert json.loads(final.read_text())["step"] == steps
    assert (out / "checkpoints" / "last").resolve().name == f"{steps:06d}"


def test_lerobot_train_ddp_two_cpu_processes(dataset_root, tmp_path):
    """DDP over gloo on CPU. ``accelerate launch --cpu`` starts ONE process unless run under
    mpirun; ``--multi_gpu`` starts 2 via torchrun, and lerobot-train's Accelerator(cpu=True)
    (``--policy.device=cpu``) then runs them as a MULTI_CPU data-parallel group."""
    out = tmp_path / "ddp"
    cmd = [
        str(BIN / "accelerate"),
        "launch",
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        str(BIN / "lerobot-train"),
        *_train_args(dataset_root, out, steps=20),
    ]
    log = run_cli(cmd, 300)
    assert "Effective batch size: 4 x 2 dp workers" in log
    assert "step:20 " in log
    # the checkpoint records the data-parallel group that produced it
    state = json.loads(
        (out / "checkpoints" / "last" / "training_state" / "training_step.json").read_text()
    )
    assert state["step"] == 20 and state["dp_world_size"] == 2
    policy = PhaseACTPolicy.from_pretrained(out / "checkpoints" / "last" / "pretrained_model")
    assert all(torch.isfinite(p).all() for p in policy.parameters())
