"""End-to-end ``lerobot-train`` samples/s: PhaseACT against LeRobot's ACT on one dataset.

    python benchmarks/train_throughput.py [--root DATA] [--repo-id daiss/sim_demos]
        [--phase-act-root DATA_US] [--act-steps 60] [--phase-act-steps 400]

Without ``--root`` both train on a synthetic DAISS dataset with the simulator's image sizes
and video encoding (`lerobot_daiss.testing.synthetic_dataset`).

Runs the real CLI twice, back to back, one thread each (``OMP_NUM_THREADS=1``), with the
project's configs (`configs/train_act.yaml`: ACT at its defaults on every camera, batch 8;
`configs/train_phase_act.yaml`: PhaseACT at its defaults, batch 16), and reads LeRobot's own
``smp/s`` from the training log, skipping the first logged interval (start-up, decoder
caches). ``--phase-act-root`` may name the same demonstrations without the cameras PhaseACT
does not read (README, "Policy"); by default both train on ``--root``. Prints ONE JSON line:
each policy's samples/s and their ratio (the figure is the ratio: both runs share the
machine's load of the moment).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLES_PER_S = re.compile(r"smp/s:([\d.]+)")


def train(config: str, root: str, repo_id: str, steps: int, log_freq: int, out: Path) -> list:
    """Run lerobot-train; the smp/s of every logged interval."""
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        f"--config_path={REPO / 'configs' / config}",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--steps={steps}",
        f"--log_freq={log_freq}",
        f"--save_freq={steps}",
        "--save_checkpoint=false",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    log = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise RuntimeError(f"{config} failed:\n{log[-3000:]}")
    return [float(v) for v in SAMPLES_PER_S.findall(log)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=None)
    parser.add_argument("--repo-id", default="daiss/sim_demos")
    parser.add_argument("--phase-act-root", default=None)
    parser.add_argument("--phase-act-repo-id", default=None)
    parser.add_argument("--act-steps", type=int, default=60)
    parser.add_argument("--phase-act-steps", type=int, default=400)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.root is None:
            from lerobot_daiss.testing.synthetic_dataset import make_synthetic_dataset

            args.root = str(Path(tmp) / "synthetic")
            args.repo_id = "daiss/synthetic"
            make_synthetic_dataset(
                args.root, repo_id=args.repo_id, n_episodes=6, episode_len=80, use_videos=True
            )
        act = train("train_act.yaml", args.root, args.repo_id, args.act_steps, 10, Path(tmp) / "a")
        phase_act = train(
            "train_phase_act.yaml",
            args.phase_act_root or args.root,
            args.phase_act_repo_id or args.repo_id,
            args.phase_act_steps,
            50,
            Path(tmp) / "p",
        )
    act_rate, phase_act_rate = statistics.median(act[1:]), statistics.median(phase_act[1:])
    print(
        json.dumps(
            {
                "act_samples_per_s": act_rate,
                "phase_act_samples_per_s": phase_act_rate,
                "ratio": phase_act_rate / act_rate,
                "act_intervals": act,
                "phase_act_intervals": phase_act,
                "load_average": os.getloadavg()[0],
            }
        )
    )


if __name__ == "__main__":
    main()
