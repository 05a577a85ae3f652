"""daiss-sim-demos' settings: lerobot-record's flags, clear refusals before anything runs."""

import draccus
import pytest

from lerobot_daiss.recording.sim_demos import (
    TASK,
    SimDemosConfig,
    SimDemosDatasetConfig,
    record_sim_demos,
)
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, ReplayLeaderConfig


def test_the_flags_read_like_lerobot_record_with_record_sim_yaml_defaults():
    cfg = draccus.parse(
        SimDemosConfig,
        args=[
            "--dataset.root=/tmp/demos",
            "--dataset.repo_id=daiss/more_demos",
            "--dataset.num_episodes=3",
            "--robot.sim.seed=100",
            "--teleop.sim.tracker.position_noise_m=0.0005",
        ],
    )
    assert (cfg.dataset.root, cfg.dataset.repo_id, cfg.dataset.num_episodes) == (
        "/tmp/demos",
        "daiss/more_demos",
        3,
    )
    assert (cfg.dataset.fps, cfg.dataset.single_task, cfg.dataset.push_to_hub) == (15, TASK, False)
    assert cfg.robot.sim.seed == 100 and cfg.teleop.sim.tracker.position_noise_m == 0.0005
    assert (cfg.robot.backend, cfg.teleop.backend, cfg.resume) == ("sim", "sim", False)


def test_settings_the_simulation_cannot_record_are_refused():
    with pytest.raises(ValueError, match=r"--teleop.backend must be sim, got 'sim' and 'replay'"):
        SimDemosConfig(
            teleop=DaissLeaderConfig(backend="replay", replay=ReplayLeaderConfig(path="t.jsonl"))
        )
    with pytest.raises(ValueError, match=r"--dataset.fps \(30\) must be the simulation's policy"):
        SimDemosConfig(dataset=SimDemosDatasetConfig(fps=30))
    with pytest.raises(ValueError, match="settle_s"):
        SimDemosConfig(settle_s=-1)


def test_an_existing_dataset_is_refused_unless_resumed(tmp_path):
    root = tmp_path / "dataset"
    root.mkdir()
    cfg = SimDemosConfig(dataset=SimDemosDatasetConfig(root=root, num_episodes=2))
    with pytest.raises(FileExistsError, match="already exists: pass --resume=true to add 2"):
        record_sim_demos(cfg)
    cfg.resume = True
    with pytest.raises(FileNotFoundError, match="no dataset at"):
        record_sim_demos(cfg)
