"""examples/table1.py: the Table I sweep trains and evaluates each weight once, resumes what
a killed run left, and writes its table as it goes."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

SCRIPT = Path(__file__).parents[2] / "examples" / "table1.py"


@pytest.fixture(scope="module")
def table1():
    spec = importlib.util.spec_from_file_location("table1", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["table1"] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules["table1"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("table1") / "ds"
    return make_synthetic_dataset(
        root, n_episodes=2, episode_len=16, image_shape=(48, 64), ultrasound_shape=(64, 64)
    )


def test_each_trial_trains_fresh_resumes_or_is_skipped(table1, dataset, tmp_path):
    args = table1.parse_args(
        [f"--dataset.repo_id={DEFAULT_REPO_ID}", f"--dataset.root={dataset}", "--steps=6"]
    )
    trial = table1.Trial(0.5, tmp_path, steps=6)
    fresh = trial.train_command(args)
    assert "--policy.phase_loss_weights=[1,0.5,1,2]" in fresh and "--steps=6" in fresh
    trial.resume_config.parent.mkdir(parents=True)
    trial.resume_config.write_text("{}")  # a run killed after a checkpoint
    assert trial.train_command(args)[1:] == [
        f"--config_path={trial.resume_config}",
        "--resume=true",
        "--steps=6",
    ]
    trial.final_checkpoint.mkdir(parents=True)
    assert trial.train_command(args) is None
    assert trial.eval_command(args)[2] == f"--policy.path={trial.final_checkpoint}"
    trial.report.parent.mkdir(parents=True)
    trial.report.write_text("{}")
    assert trial.eval_command(args) is None


def test_a_bad_config_value_is_refused_by_name(table1, dataset, tmp_path):
    with pytest.raises(SystemExit):
        table1.parse_args(["--dataset.repo_id=x", f"--dataset.root={tmp_path}"])
    with pytest.raises(SystemExit):
        table1.parse_args(["--dataset.repo_id=x", f"--dataset.root={dataset}", "--jobs=0"])


@pytest.mark.slow
def test_two_weights_end_to_end_then_only_the_missing_evaluation_again(dataset, tmp_path):
    out = tmp_path / "sweep"
    command = [
        sys.executable,
        str(SCRIPT),
        f"--dataset.repo_id={DEFAULT_REPO_ID}",
        f"--dataset.root={dataset}",
        *("--weights", "0.1", "10"),
        "--steps=2",
        "--save-freq=2",
        "--eval-episodes=1",
        "--jobs=2",
        f"--out={out}",
        *("--train-arg=--batch_size=2", "--train-arg=--num_workers=0"),
        *("--train-arg=--policy.dim_model=32", "--train-arg=--policy.n_heads=2"),
        *("--train-arg=--policy.chunk_size=5", "--train-arg=--policy.n_action_steps=5"),
        *("--eval-arg=--env.sim.episode_s=0.5", "--eval-arg=--policy.device=cpu"),
        "--eval-arg=--env.sim.ultrasound_height=64",
        "--eval-arg=--env.sim.ultrasound_width=64",
    ]
    first = subprocess.run(command, capture_output=True, text=True, timeout=1500)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "ran 2 trainings and 2 evaluations" in first.stdout
    table = json.loads((out / "table1.json").read_text())
    assert [r["weight"] for r in table["rows"]] == [0.1, 10.0]
    assert table["rows"][1]["paper_phase2_time_s"] == {"mean": 25.18, "std": 4.52}
    assert all(r["n_episodes"] == 1 for r in table["rows"])
    assert "| 0.1 |" in (out / "table1.md").read_text()

    (out / "w10" / "eval" / "daiss_eval.json").unlink()  # as if killed in that evaluation
    again = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "ran 0 trainings and 1 evaluations" in again.stdout
