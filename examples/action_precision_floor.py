"""What a normalised action error means in millimetres, for absolute and relative actions.

    python examples/action_precision_floor.py --root DATA [--chunk-size 20] [--l1 0.05]

LeRobot normalises each action dimension by its standard deviation over the dataset, so a
policy that reaches a normalised L1 error ``e`` is off by about ``e · std`` metres on that
axis. With absolute targets the std comes from the travel moves (tens of mm); with targets
relative to the measured tool tip of the chunk's first frame (PhaseACT's default, LeRobot's
``compute_relative_action_stats``) it comes from how far a tool moves within one chunk.
Prints one JSON line: the per-axis std (mm) of both representations and the error in mm that
the normalised L1 ``--l1`` means on each axis and in 3-D (root sum of squares).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from lerobot.datasets import LeRobotDatasetMetadata

from lerobot_daiss.policies.phase_act.configuration_phase_act import PhaseACTConfig
from lerobot_daiss.policies.phase_act.frame_tables import relative_action_stats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", required=True, help="local LeRobot dataset directory")
    parser.add_argument("--repo-id", default="daiss/sim_demos")
    parser.add_argument("--chunk-size", type=int, default=PhaseACTConfig.chunk_size)
    parser.add_argument("--l1", type=float, default=0.05, help="normalised L1 error per dim")
    args = parser.parse_args()

    meta = LeRobotDatasetMetadata(args.repo_id, root=args.root)
    names = meta.features["action"]["names"]
    exclude = PhaseACTConfig().relative_exclude_joints
    relative = np.asarray(relative_action_stats(meta, args.chunk_size, exclude)["std"])
    absolute = np.asarray(meta.stats["action"]["std"], dtype=float)
    report = {"l1": args.l1, "chunk_size": args.chunk_size, "frames": meta.total_frames}
    for tool in ("probe", "needle"):
        idx = [names.index(f"{tool}.{axis}") for axis in "xyz"]
        for label, std in (("absolute", absolute), ("relative", relative)):
            mm = 1000.0 * std[idx]
            report[f"{tool}_{label}_std_mm"] = np.round(mm, 2).tolist()
            report[f"{tool}_{label}_floor_mm"] = np.round(args.l1 * mm, 3).tolist()
            report[f"{tool}_{label}_floor_3d_mm"] = round(float(args.l1 * np.linalg.norm(mm)), 3)
    print(json.dumps(report))


if __name__ == "__main__":
    main()
