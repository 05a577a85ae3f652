"""``daiss-sim-demos``: simulated demonstrations, faster than real time.

The devices and the dataset writer of ``lerobot-record --config_path=configs/record_sim.yaml``:
the `DaissFollower` and the `DaissLeader` on their ``sim`` backends (the scripted clinician
holding the tools in front of the emulated tracker), LeRobot's default processors, and a
`LeRobotDataset` with the features lerobot-record builds from them; only the real-time
pacing is gone. Each frame is one policy period of simulated time (1/fps s) and runs as
soon as the previous one is written.

Dataset episode *i* is the procedure on seed ``robot.sim.seed + i`` (clinician
``teleop.sim.seed + i``), as under lerobot-record. It ends ``settle_s`` of simulated time
after the clinician is done, or after ``dataset.episode_time_s`` of simulated time. An
existing ``dataset.root`` is refused unless ``--resume=true``, which records
``dataset.num_episodes`` more episodes after the saved ones. ``dataset.reset_time_s`` is not
used: nothing needs resetting by hand between simulated episodes.

Prints one JSON line at the end: ``episodes``, ``frames``, ``wall_clock_s`` (connect to
the last video written), ``episodes_per_min`` and ``successes`` (episodes whose needle tip
ended inside the lesion: simulator ground truth).
"""

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.common.control_utils import sanity_check_dataset_robot_compatibility
from lerobot.configs import DatasetRecordConfig, parser
from lerobot.datasets import (
    LeRobotDataset,
    VideoEncodingManager,
    aggregate_pipeline_dataset_features,
    create_initial_features,
)
from lerobot.processor import make_default_processors, make_default_teleop_action_processor
from lerobot.utils.constants import ACTION, HF_LEROBOT_HOME, OBS_STR
from lerobot.utils.feature_utils import build_dataset_frame, combine_feature_dicts
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig
from lerobot_daiss.teleoperators.daiss_leader import DaissLeader

TASK = "Insert the needle into the lesion under ultrasound guidance"
"""The task of configs/record_sim.yaml."""


@dataclass
class SimDemosDatasetConfig(DatasetRecordConfig):
    """LeRobot's recording settings (``--dataset.*``) with configs/record_sim.yaml's values
    as defaults: local, unstamped, at the policy rate. ``episode_time_s`` is simulated time."""

    repo_id: str = "daiss/sim_demos"
    single_task: str = TASK
    fps: int = round(SimulationConfig.policy_rate_hz)
    episode_time_s: int | float = 40
    reset_time_s: int | float = 0
    push_to_hub: bool = False
    no_stamp: bool = True


@dataclass
class SimDemosConfig:
    dataset: SimDemosDatasetConfig = field(default_factory=SimDemosDatasetConfig)
    """What and where to record (``--dataset.*``)."""
    robot: DaissFollowerConfig = field(default_factory=DaissFollowerConfig)
    """The follower (``--robot.*``), on its ``sim`` backend."""
    teleop: DaissLeaderConfig = field(default_factory=DaissLeaderConfig)
    """The leader (``--teleop.*``), on its ``sim`` backend."""
    settle_s: float = 0.5
    """Simulated time (s) recorded after the clinician is done."""
    resume: bool = False
    """Add episodes to the dataset at ``dataset.root`` instead of refusing it."""

    def __post_init__(self):
        if self.robot.backend != "sim" or self.teleop.backend != "sim":
            raise ValueError(
                "daiss-sim-demos drives the simulation: --robot.backend and --teleop.backend "
                f"must be sim, got {self.robot.backend!r} and {self.teleop.backend!r}"
            )
        rate = self.robot.sim.simulation.policy_rate_hz
        if self.dataset.fps != rate:
            raise ValueError(
                f"--dataset.fps ({self.dataset.fps}) must be the simulation's policy rate "
                f"({rate:g} Hz): each frame is one policy period"
            )
        if not self.dataset.episode_time_s * self.dataset.fps >= 1:
            raise ValueError(
                f"--dataset.episode_time_s must last a frame, got {self.dataset.episode_time_s}"
            )
        if not self.settle_s >= 0:
            raise ValueError(f"settle_s must be ≥ 0 s, got {self.settle_s}")
        if self.dataset.num_episodes < 1:
            raise ValueError(f"--dataset.num_episodes must be ≥ 1, got {self.dataset.num_episodes}")


def dataset_root(dataset: DatasetRecordConfig) -> Path:
    """Where LeRobot writes the dataset: ``root``, or ``$HF_LEROBOT_HOME/<repo_id>``."""
    return Path(dataset.root) if dataset.root else HF_LEROBOT_HOME / dataset.repo_id


class SimDemoRecorder:
    """The follower, the leader, LeRobot's processors and the dataset of one run."""

    def __init__(self, cfg: SimDemosConfig):
        self.cfg = cfg
        self.robot = DaissFollower(cfg.robot)
        self.teleop = DaissLeader(cfg.teleop)
        teleop_processor, self.robot_action_processor, self.observation_processor = (
            make_default_processors()
        )
        self.teleop_action_processor = make_default_teleop_action_processor(
            self.teleop, self.robot, teleop_processor
        )
        # As lerobot-record builds them: the action from the robot's action features through
        # the teleop pipeline, the observation through the robot's observation pipeline.
        self.features = combine_feature_dicts(
            aggregate_pipeline_dataset_features(
                pipeline=self.teleop_action_processor,
                initial_features=create_initial_features(action=self.robot.action_features),
                use_videos=cfg.dataset.video,
            ),
            aggregate_pipeline_dataset_features(
                pipeline=self.observation_processor,
                initial_features=create_initial_features(
                    observation=self.robot.observation_features
                ),
                use_videos=cfg.dataset.video,
            ),
        )
        self.dataset: LeRobotDataset | None = None

    def open_dataset(self) -> LeRobotDataset:
        """Create the dataset, or resume it (checked against this robot and fps), with
        lerobot-record's writer settings."""
        d = self.cfg.dataset
        cameras = len(self.robot.cameras)
        writer = {
            "batch_encoding_size": d.video_encoding_batch_size,
            "rgb_encoder": d.rgb_encoder,
            "depth_encoder": d.depth_encoder,
            "encoder_threads": d.encoder_threads,
            "streaming_encoding": d.streaming_encoding,
            "encoder_queue_maxsize": d.encoder_queue_maxsize,
        }
        if self.cfg.resume:
            dataset = LeRobotDataset.resume(
                d.repo_id,
                root=d.root,
                image_writer_processes=d.num_image_writer_processes,
                image_writer_threads=d.num_image_writer_threads_per_camera * cameras,
                **writer,
            )
            sanity_check_dataset_robot_compatibility(dataset, self.robot, d.fps, self.features)
            return dataset
        return LeRobotDataset.create(
            d.repo_id,
            d.fps,
            root=d.root,
            robot_type=self.robot.robot_type,
            features=self.features,
            use_videos=d.video,
            image_writer_processes=d.num_image_writer_processes,
            image_writer_threads=d.num_image_writer_threads_per_camera * cameras,
            **writer,
        )

    def record_frame(self) -> None:
        """One frame, lerobot-record's data flow: observe → teleop → send → write."""
        obs = self.robot.get_observation()
        observation = build_dataset_frame(
            self.dataset.features, self.observation_processor(obs), prefix=OBS_STR
        )
        action = self.teleop_action_processor((self.teleop.get_action(), obs))
        sent = self.robot.send_action(self.robot_action_processor((action, obs)))
        if self.robot.record_sent_action:
            action = sent
        self.dataset.add_frame(
            {
                **observation,
                **build_dataset_frame(self.dataset.features, action, prefix=ACTION),
                "task": self.cfg.dataset.single_task,
            }
        )

    def record_episode(self) -> tuple[int, bool]:
        """Record the next dataset episode on its seed; returns its frames and whether the
        needle tip ended inside the lesion."""
        d = self.cfg.dataset
        backend = self.robot.backend
        backend.start_episode(self.dataset.num_episodes)
        max_frames = round(d.episode_time_s * d.fps)
        settle_frames = round(self.cfg.settle_s * d.fps)
        done_at: int | None = None
        desc = f"episode {backend.episode} (seed {backend.seed})"
        with tqdm(total=max_frames, desc=desc, unit="frame") as progress:
            for frame in range(1, max_frames + 1):
                self.record_frame()
                progress.update()
                if done_at is None and self.teleop.procedure_done:
                    done_at = frame
                if done_at is not None and frame - done_at >= settle_frames:
                    break
            outcome = backend.outcome()
            progress.set_postfix_str(
                f"{'done' if done_at else 'time up'}, tip "
                f"{'inside' if outcome.tip_in_target else 'outside'} the lesion"
            )
        self.dataset.save_episode()
        return frame, outcome.tip_in_target

    def run(self) -> dict:
        """Connect, record ``dataset.num_episodes`` episodes, finalize; the JSON summary."""
        frames = successes = 0
        start = time.perf_counter()
        try:
            self.teleop.connect()
            self.robot.connect()
            self.dataset = self.open_dataset()
            with VideoEncodingManager(self.dataset):
                for _ in range(self.cfg.dataset.num_episodes):
                    n, success = self.record_episode()
                    frames += n
                    successes += success
        finally:
            if self.dataset is not None:
                self.dataset.finalize()
            if self.robot.is_connected:
                self.robot.disconnect()
            if self.teleop.is_connected:
                self.teleop.disconnect()
        wall_clock_s = time.perf_counter() - start
        d = self.cfg.dataset
        if d.push_to_hub:
            self.dataset.push_to_hub(tags=d.tags, private=d.private)
        episodes = d.num_episodes
        return {
            "episodes": episodes,
            "frames": frames,
            "wall_clock_s": round(wall_clock_s, 1),
            "episodes_per_min": round(60 * episodes / wall_clock_s, 2),
            "successes": successes,
        }


def record_sim_demos(cfg: SimDemosConfig) -> dict:
    """Record the demonstrations ``cfg`` asks for; returns the summary `main` prints."""
    if not cfg.resume:
        cfg.dataset.stamp_repo_id()
    root = dataset_root(cfg.dataset)
    if not cfg.resume and root.exists():
        raise FileExistsError(
            f"{root} already exists: pass --resume=true to add {cfg.dataset.num_episodes} "
            "episodes to it, or choose a new --dataset.root"
        )
    if cfg.resume and not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"--resume=true but there is no dataset at {root}")
    return SimDemoRecorder(cfg).run()


# No `from __future__ import annotations` here: parser.wrap reads this annotation as a class.
@parser.wrap()
def sim_demos(cfg: SimDemosConfig) -> dict:
    init_logging()
    summary = record_sim_demos(cfg)
    print(json.dumps(summary), flush=True)
    return summary


def main() -> None:
    sim_demos()
