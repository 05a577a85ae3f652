"""``daiss-eval``: LeRobot's evaluation loop, its eval_info.json and the DAISS report."""

from __future__ import annotations

import csv
import json
import re
import subprocess
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from lerobot_cli import BIN, run_cli
from lerobot_daiss.envs.needle_insertion_env import FailureReason, phase_metric
from lerobot_daiss.evaluation.policy_eval import (
    CSV_COLUMNS,
    EPISODES_CSV,
    REPORT_JSON,
    CheckpointError,
    check_checkpoint,
    pop_rrd_dir,
    report_from_eval_info,
    write_report,
)
from lerobot_daiss.phases import Phase
from lerobot_daiss.viz import entities

SMALL_IMAGES = {
    "camera_height": 48,
    "camera_width": 64,
    "ultrasound_height": 64,
    "ultrasound_width": 64,
}
"""Image sizes (px) of the tiny checkpoint's dataset, for ``--env.sim.*``."""


def _metrics(**overrides) -> dict:
    """An episode's ``info["metrics"]`` as the env reports them (a phase-0 timeout)."""
    metrics = {
        "targeting_error_mm": 50.0,
        "phase_reached": 0.0,
        **{phase_metric(p): 0.0 for p in Phase},
        "phase2_time_s": -1.0,
        "probe_overshoot_mm": -1.0,
        "target_in_view_fraction": 0.0,
        "commands_blocked": 0.0,
        "commands_clamped": 0.0,
        "actions_rejected": 0.0,
        "collisions": 0.0,
        "success": 0.0,
        "failure_code": float(FailureReason.TIMEOUT),
    }
    return {**metrics, **overrides}


def _eval_info(tmp_path: Path, episodes: list[dict]) -> Path:
    """An eval_info.json laid out as LeRobot 0.7.1's eval_main writes it."""
    per_episode = [
        {
            "episode_ix": i,
            "sum_reward": 0.0,
            "max_reward": 0.0,
            "success": bool(e["success"]),
            "seed": 1000 + i,
            "metrics": e,
        }
        for i, e in enumerate(episodes)
    ]
    successes = [bool(e["success"]) for e in episodes]
    info = {
        "per_task": [
            {
                "task_group": "NeedleInsertion-v0",
                "task_id": 0,
                "metrics": {"successes": successes, "per_episode": per_episode},
            }
        ],
        "per_group": {},
        "overall": {"pc_success": 100.0 * sum(successes) / len(successes)},
    }
    path = tmp_path / "eval_info.json"
    path.write_text(json.dumps(info))
    return path


def test_report_aggregates_as_documented(tmp_path):
    scanning, aligned = (
        phase_metric(Phase.ANATOMICAL_SCANNING),
        phase_metric(Phase.NEEDLE_ALIGNMENT),
    )
    done = {"phase_reached": 3.0, "success": 1.0, "failure_code": 0.0, "target_in_view_fraction": 1}
    episodes = [
        _metrics(
            targeting_error_mm=1.0,
            phase2_time_s=10.0,
            probe_overshoot_mm=0.5,
            **{scanning: 10.0},
            **done,
        ),
        _metrics(
            targeting_error_mm=3.0,
            phase2_time_s=14.0,
            probe_overshoot_mm=1.5,
            **{scanning: 14.0},
            **done,
        ),
        _metrics(targeting_error_mm=20.0, phase_reached=1.0, **{scanning: 5.0}),
        _metrics(
            targeting_error_mm=8.0,
            phase_reached=2.0,
            phase2_time_s=6.0,
            probe_overshoot_mm=4.0,
            collisions=4.0,
            commands_blocked=7.0,
            failure_code=float(FailureReason.COLLISION),
            **{scanning: 6.0, aligned: 2.0},
        ),
    ]
    report = report_from_eval_info(_eval_info(tmp_path, episodes))
    a = report["aggregate"]
    assert a["n_episodes"] == 4 and a["n_success"] == 2 and a["success_rate"] == 0.5
    assert a["targeting_error_mm"]["successes"] == {"n": 2, "mean": 2.0, "std": 1.0, "median": 2.0}
    assert a["targeting_error_mm"]["all"]["mean"] == pytest.approx(8.0)
    assert a["targeting_error_mm"]["all"]["median"] == pytest.approx(5.5)
    assert a["phase2_time_s"]["n"] == 3 and a["phase2_time_s"]["mean"] == pytest.approx(10.0)
    assert a["probe_overshoot_mm"]["n"] == 3 and a["probe_overshoot_mm"]["mean"] == 2.0
    assert a["target_in_view_fraction"]["n"] == 2
    assert a["phase_duration_s_mean"]["anatomical_scanning"] == pytest.approx(35.0 / 4)
    assert a["failure_reasons"] == {
        "timeout in phase 1 (ANATOMICAL_SCANNING)": 1,
        "arm collision": 1,
    }
    assert a["collisions_total"] == 4 and a["episodes_with_collision"] == 1
    assert a["commands_blocked_total"] == 7
    assert [e["seed"] for e in report["episodes"]] == [1000, 1001, 1002, 1003]

    json_path, csv_path = write_report(report, tmp_path)
    assert json.loads(json_path.read_text()) == json.loads(json.dumps(report))
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == CSV_COLUMNS
    assert [r["failure_reason"] for r in rows][2:] == [
        "timeout in phase 1 (ANATOMICAL_SCANNING)",
        "arm collision",
    ]


def test_report_refuses_files_it_cannot_trust(tmp_path):
    with pytest.raises(ValueError, match="lacks the DAISS metrics"):
        report_from_eval_info(_eval_info(tmp_path, [{"success": 0.0}]))
    path = _eval_info(tmp_path, [_metrics()])
    info = json.loads(path.read_text())
    info["per_task"][0]["metrics"]["per_episode"][0]["success"] = True
    path.write_text(json.dumps(info))
    with pytest.raises(ValueError, match="episode 0: LeRobot's success is True"):
        report_from_eval_info(path)
    (tmp_path / "other.json").write_text("{}")
    with pytest.raises(ValueError, match=r"not a lerobot-eval eval_info\.json"):
        report_from_eval_info(tmp_path / "other.json")


def test_check_checkpoint_names_the_missing_path(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(CheckpointError, match=re.escape(f"checkpoint not found: {missing}")):
        check_checkpoint(str(missing))
    with pytest.raises(CheckpointError, match="checkpoint not found"):
        check_checkpoint("outputs/train/x/checkpoints/last/pretrained_model")
    with pytest.raises(CheckpointError, match=r"no config\.json"):
        check_checkpoint(str(tmp_path))
    (tmp_path / "config.json").write_text("{}")
    check_checkpoint(str(tmp_path))
    check_checkpoint("lerobot/diffusion_pusht")  # a Hub repo id: LeRobot's to resolve
    check_checkpoint(None)


def test_rrd_dir_is_daiss_evals_own_argument():
    lerobot_args = ["--policy.path=x", "--env.type=daiss", "--eval.n_episodes=2"]
    for given in (["--daiss.rrd_dir=out/rrd"], ["--daiss.rrd_dir", "out/rrd"]):
        assert pop_rrd_dir([*lerobot_args[:1], *given, *lerobot_args[1:]]) == (
            Path("out/rrd"),
            lerobot_args,
        )
    assert pop_rrd_dir(lerobot_args) == (None, lerobot_args)
    for empty in (["--daiss.rrd_dir"], ["--daiss.rrd_dir="]):
        with pytest.raises(ValueError, match=re.escape("--daiss.rrd_dir needs a directory")):
            pop_rrd_dir([*lerobot_args, *empty])


@pytest.mark.slow
def test_missing_checkpoint_fails_with_one_message(tmp_path):
    missing = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    proc = subprocess.run(
        [str(BIN / "daiss-eval"), f"--policy.path={missing}", "--env.type=daiss"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert (
        proc.stderr.strip()
        == f"daiss-eval: error: checkpoint not found: {missing} is not a directory"
    )


def test_a_checkpoint_for_other_images_is_refused_before_any_episode(tiny_checkpoint, tmp_path):
    """The tiny checkpoint was trained on 64 × 64 ultrasound images; the env's default is
    larger: daiss-eval names the mismatch and runs nothing."""
    out = tmp_path / "eval"
    proc = subprocess.run(
        [
            str(BIN / "daiss-eval"),
            f"--policy.path={tiny_checkpoint}",
            "--policy.device=cpu",
            "--env.type=daiss",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            f"--output_dir={out}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode != 0
    (line,) = [line for line in proc.stderr.splitlines() if line.startswith("daiss-eval: error")]
    assert "does not fit --env.type=daiss" in line
    assert "'observation.images.ultrasound' has shape (3, 128, 128)" in line
    assert "(3, 64, 64)" in line
    assert not (out / "eval_info.json").exists()


def _json_line(log: str) -> dict:
    """The one JSON line daiss-eval prints (``run_cli`` gives stdout, then stderr)."""
    (line,) = [line for line in log.splitlines() if line.startswith('{"n_episodes"')]
    return json.loads(line)


# -- LeRobot's own loop -----------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """An untrained, small PhaseACT saved as lerobot-train saves ``pretrained_model``."""
    from lerobot_daiss.testing.tiny_policy import untrained_phase_act

    base = tmp_path_factory.mktemp("daiss_eval")
    policy, pre, post = untrained_phase_act(base, chunk_size=5, n_action_steps=5)
    out = base / "pretrained_model"
    for part in (policy, pre, post):
        part.save_pretrained(out)
    return out


@pytest.mark.slow
def test_daiss_eval_end_to_end(tiny_checkpoint, tmp_path):
    out = tmp_path / "eval"
    log = run_cli(
        [
            str(BIN / "daiss-eval"),
            f"--policy.path={tiny_checkpoint}",
            "--policy.device=cpu",
            "--env.type=daiss",
            "--env.sim.episode_s=1",
            *(f"--env.sim.{name}={value}" for name, value in SMALL_IMAGES.items()),
            "--eval.n_episodes=2",
            "--eval.batch_size=1",
            "--seed=1000",
            f"--output_dir={out}",
            "--daiss.rrd_dir",
            str(out / "rrd"),
        ],
        300,
    )
    eval_info = json.loads((out / "eval_info.json").read_text())
    lerobot_episodes = eval_info["per_task"][0]["metrics"]["per_episode"]
    report = json.loads((out / REPORT_JSON).read_text())
    assert [e["success"] for e in report["episodes"]] == [e["success"] for e in lerobot_episodes]
    assert report["aggregate"]["success_rate"] == eval_info["overall"]["pc_success"] / 100
    for mine, theirs in zip(report["episodes"], lerobot_episodes, strict=True):
        assert mine["seed"] == theirs["seed"]
        assert mine["targeting_error_mm"] == theirs["metrics"]["targeting_error_mm"]
        assert mine["phase_probe_positioning_s"] == pytest.approx(1.0)  # the whole second
    with (out / EPISODES_CSV).open() as f:
        rows = list(csv.DictReader(f))
    assert [r["seed"] for r in rows] == ["1000", "1001"]
    assert {r["failure_reason"] for r in rows} == {"timeout in phase 0 (PROBE_POSITIONING)"}
    assert _json_line(log) == report["aggregate"]
    assert "daiss-eval: success 0.0% (0/2 episodes)" in log
    # One .rrd per episode, ending with the episode's failure reason (tests/viz reads more).
    for row in rows:
        chunks = RrdReader(out / "rrd" / f"episode_{row['episode_ix']}.rrd").stream().to_chunks()
        outcome = [
            chunk.to_record_batch().to_pydict()["TextLog:text"]
            for chunk in chunks
            if chunk.entity_path == f"/{entities.OUTCOME}"
        ]
        assert outcome == [[[row["failure_reason"]]]]

    # The report alone, on the same file, gives the same report.
    (out / REPORT_JSON).unlink()
    again = run_cli([str(BIN / "daiss-eval"), "--report", str(out / "eval_info.json")], 120)
    assert _json_line(again) == report["aggregate"]
    assert (out / REPORT_JSON).is_file()


@pytest.mark.slow
def test_rrd_dir_needs_the_envs_in_this_process(tiny_checkpoint, tmp_path):
    proc = subprocess.run(
        [
            str(BIN / "daiss-eval"),
            f"--policy.path={tiny_checkpoint}",
            "--env.type=daiss",
            *(f"--env.sim.{name}={value}" for name, value in SMALL_IMAGES.items()),
            "--eval.n_episodes=2",
            "--eval.batch_size=2",
            f"--output_dir={tmp_path / 'eval'}",
            f"--daiss.rrd_dir={tmp_path / 'rrd'}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines()[-1] == (
        "daiss-eval: error: --daiss.rrd_dir records the envs in this process: add "
        "--eval.use_async_envs=false (or --eval.batch_size=1)"
    )
    assert not (tmp_path / "rrd").exists()


@pytest.mark.slow
def test_a_scripted_success_through_lerobots_loop(tmp_path):
    """The scripted clinician as a policy in LeRobot's `eval_policy_all` (what eval_main
    runs): LeRobot's success, the env's metrics at the done step and the report agree."""
    import torch
    from lerobot.envs import close_envs, make_env
    from lerobot.policies import PreTrainedPolicy
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.processor import (
        PolicyProcessorPipeline,
        policy_action_to_transition,
        transition_to_policy_action,
    )
    from lerobot.scripts.lerobot_eval import eval_policy_all

    from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
    from lerobot_daiss.envs.configuration_daiss import DaissEnvConfig
    from lerobot_daiss.sim.config_simulation import SimulationConfig

    seed = 4  # a seed the clinician completes (tests/clinician)

    class ClinicianPolicy(PreTrainedPolicy):
        """Acts on the env's own last frame (the clinician needs the image features)."""

        config_class = ACTConfig
        name = "scripted_clinician"

        def __init__(self, vector_env):
            super().__init__(ACTConfig(device="cpu"))
            self.vector_env = vector_env
            self.expert = None

        def reset(self):
            self.expert = None

        def select_action(self, batch, **kwargs):
            env = self.vector_env._envs[0].unwrapped  # LeRobot builds it at the first reset
            if self.expert is None:
                self.expert = ScriptedClinician(seed, env.sim.fr3_T_panda)
                self.expert.reset(env.last_observation)
            return torch.from_numpy(self.expert.act(env.last_observation)).float()[None]

        def get_optim_params(self):
            return []

        def forward(self, batch):
            raise NotImplementedError

        def predict_action_chunk(self, batch, **kwargs):
            raise NotImplementedError

    envs = make_env(DaissEnvConfig(sim=SimulationConfig(**SMALL_IMAGES)), n_envs=1)
    identity = PolicyProcessorPipeline(steps=[])
    action_identity = PolicyProcessorPipeline(
        steps=[],
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )
    policy = ClinicianPolicy(envs["NeedleInsertion-v0"][0])
    try:
        info = eval_policy_all(
            envs, policy, identity, identity, identity, action_identity, 1, start_seed=seed
        )
    finally:
        close_envs(envs)
    path = tmp_path / "eval_info.json"
    path.write_text(json.dumps(info, indent=2))  # as eval_main writes it

    episode = info["per_task"][0]["metrics"]["per_episode"][0]
    metrics = episode["metrics"]
    assert episode["success"] and metrics["success"] == 1.0
    assert metrics["failure_code"] == FailureReason.SUCCESS
    assert metrics["phase_reached"] == Phase.NEEDLE_INSERTION
    assert metrics["phase2_time_s"] == pytest.approx(
        metrics[phase_metric(Phase.ANATOMICAL_SCANNING)], abs=1e-5
    )
    report = report_from_eval_info(path)
    a = report["aggregate"]
    assert a["success_rate"] == 1.0 and a["failure_reasons"] == {}
    assert a["targeting_error_mm"]["successes"]["n"] == 1
    assert a["targeting_error_mm"]["successes"]["mean"] == metrics["targeting_error_mm"]
    assert a["phase2_time_s"]["mean"] == metrics["phase2_time_s"]
    assert report["episodes"][0]["failure_reason"] == "success"
