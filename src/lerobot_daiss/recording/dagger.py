"""``daiss-dagger``: one DAgger round in simulation, the scripted clinician correcting a policy.

    daiss-dagger --policy.path=CKPT --dataset.root=OUT --dataset.like=DEMOS \\
        --seeds=3000:3030 [--beta=0.5]

For each seed, the policy and the scripted clinician watch the same simulated procedure
(`NeedleInsertionEnv`). At every frame the clinician's action is recorded as the label;
the action executed is the clinician's with probability ``beta``, else the policy's (the
mixture of DAgger, Ross et al. 2011). The clinician keeps its own commanded trajectory, so
where the policy has fallen behind or strayed, its label points back to where the procedure
should be: the correction behaviour cloning never shows. The frames are written with
LeRobot's dataset writer, with the features of the demonstration dataset ``--dataset.like``
(so the two merge with ``lerobot-edit-dataset --operation.type=merge``). Seeds must differ
from the evaluation seeds. Prints one JSON line: episodes, frames, the fraction of frames
executed by the policy, wall-clock.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

TASK = "Insert the needle into the lesion under ultrasound guidance"


def _seeds(text: str) -> range:
    start, _, stop = text.partition(":")
    if not stop or int(stop) <= int(start):
        raise argparse.ArgumentTypeError(f"--seeds must be START:STOP, STOP > START; got {text}")
    return range(int(start), int(stop))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--dataset.root", dest="root", required=True)
    parser.add_argument("--dataset.repo_id", dest="repo_id", default="daiss/sim_dagger")
    parser.add_argument("--dataset.like", dest="like", required=True)
    parser.add_argument("--dataset.like_repo_id", dest="like_repo_id", default="daiss/sim_demos")
    parser.add_argument("--seeds", type=_seeds, required=True)
    parser.add_argument("--beta", type=float, default=0.5)
    args = parser.parse_args(argv)
    if not 0.0 <= args.beta <= 1.0:
        parser.error(f"--beta must be in [0, 1], got {args.beta}")
    if Path(args.root).exists():
        parser.error(f"--dataset.root {args.root} exists; choose a new directory")

    import gymnasium as gym
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
    from lerobot_daiss.envs import ENV_ID
    from lerobot_daiss.policies.closed_loop import ClosedLoopPolicy

    policy = ClosedLoopPolicy.load(args.policy_path)
    like = LeRobotDatasetMetadata(args.like_repo_id, root=args.like)
    features = {k: v for k, v in like.features.items() if k not in _DEFAULT_KEYS}
    dataset = LeRobotDataset.create(
        repo_id=args.repo_id,
        fps=like.fps,
        features=features,
        root=args.root,
        robot_type=like.robot_type,
        use_videos=bool(like.video_keys),
    )
    image_keys = {k for k in features if k.startswith("observation.images.")}
    env = gym.make(ENV_ID, disable_env_checker=True)
    rng = np.random.default_rng(args.seeds.start)
    start, frames, by_policy = time.monotonic(), 0, 0
    for seed in tqdm(args.seeds, desc="DAgger episodes"):
        obs, _ = env.reset(seed=seed)
        sim = env.unwrapped
        expert = ScriptedClinician(seed, sim.sim.fr3_T_panda)
        expert.reset(sim.last_observation)
        policy.reset()
        done = False
        while not done and not expert.done:
            label = expert.act(sim.last_observation).astype(np.float32)
            action = policy.act(obs)
            frame = {"action": label, "observation.state": obs["agent_pos"], "task": TASK}
            for key in image_keys:
                frame[key] = obs["pixels"][key.removeprefix("observation.images.")]
            dataset.add_frame(frame)
            use_policy = rng.uniform() >= args.beta
            by_policy += use_policy
            obs, _, terminated, truncated, _ = env.step(action if use_policy else label)
            done = terminated or truncated
            frames += 1
        dataset.save_episode()
    dataset.finalize()
    env.close()
    print(
        json.dumps(
            {
                "episodes": len(args.seeds),
                "frames": frames,
                "policy_fraction": by_policy / max(frames, 1),
                "wall_clock_s": round(time.monotonic() - start, 1),
            }
        )
    )


_DEFAULT_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


if __name__ == "__main__":
    main()
