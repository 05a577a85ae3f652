"""The paper's tracking figures (Figs. 6 and 7): commanded vs measured tool-tip poses of both
arms over move-and-hold trials, by `daiss-tracking-eval`'s protocol (the whole teleoperation
path in simulation: tracker noise and latency, mapping, queue, gate, IK, MuJoCo).

    python examples/paper_figures.py --out docs/figures [--n-trials 3] [--seed 0]

Writes ``fig6_translation.png`` (x, y, z in mm from the first command, per arm),
``fig7_rotation.png`` (the rotation from the first command as a rotation vector, degrees)
and ``tracking_traces.csv``, the plotted data (one row per tick and arm: time s, then
command and measured x y z mm and rx ry rz deg, each arm in its own base frame).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_daiss.evaluation.teleop_rig import COMMAND_RATE_HZ
from lerobot_daiss.evaluation.tracking_eval import run_trials
from lerobot_daiss.features import ARMS
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

KINDS = ("command", "measured")
AXES = ("x", "y", "z")


def traces(n_trials: int, seed: int) -> dict[str, dict[str, np.ndarray]]:
    """``{arm: {"time_s", "command_mm", "measured_mm", "command_deg", "measured_deg"}}``:
    positions (mm) and rotation vectors (deg) relative to the arm's first command, with a
    NaN row between trials (the unrecorded return home) so lines break there."""
    frames_per_trial: list = []
    tracker = SimulatedTrackerConfig(rate_hz=COMMAND_RATE_HZ, seed=seed)
    run_trials(n_trials, seed, tracker, traces=frames_per_trial)
    out = {}
    for arm in ARMS:
        first = frames_per_trial[0][0].command[arm]
        reference = Rotation.from_quat(first.quat, scalar_first=True).inv()
        columns = {"time_s": []} | {f"{k}_{u}": [] for k in KINDS for u in ("mm", "deg")}
        for frames in frames_per_trial:
            columns["time_s"].append(np.array([f.time_s for f in frames] + [np.nan]))
            for kind in KINDS:
                poses = [getattr(f, kind)[arm] for f in frames]
                p = 1e3 * (np.array([pose.position for pose in poses]) - first.position)
                q = np.array([pose.quat for pose in poses])
                r = np.degrees((Rotation.from_quat(q, scalar_first=True) * reference).as_rotvec())
                columns[f"{kind}_mm"].append(np.vstack([p, np.full(3, np.nan)]))
                columns[f"{kind}_deg"].append(np.vstack([r, np.full(3, np.nan)]))
        out[arm] = {key: np.concatenate(parts) for key, parts in columns.items()}
    return out


def plot(data: dict, unit: str, title: str, path: Path) -> None:
    """One column per arm, one row per axis: command dashed, measured solid."""
    fig, axes = plt.subplots(3, len(ARMS), figsize=(10, 6.5), sharex=True, squeeze=False)
    label = "mm" if unit == "mm" else "deg"
    for col, arm in enumerate(ARMS):
        t = data[arm]["time_s"]
        for row, axis in enumerate(AXES):
            ax = axes[row, col]
            ax.plot(t, data[arm][f"command_{unit}"][:, row], "--", color="0.4", label="command")
            ax.plot(t, data[arm][f"measured_{unit}"][:, row], color="C0", label="measured")
            name = axis if unit == "mm" else f"r{axis}"
            ax.set_ylabel(f"{name} ({label})")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(arm.replace("_", " "))
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_csv(data: dict, path: Path) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        header = ["arm", "time_s"]
        header += [f"{k}_{a}_mm" for k in KINDS for a in AXES]
        header += [f"{k}_r{a}_deg" for k in KINDS for a in AXES]
        writer.writerow(header)
        for arm in ARMS:
            d = data[arm]
            rows = np.column_stack(
                [
                    d["time_s"],
                    d["command_mm"],
                    d["measured_mm"],
                    d["command_deg"],
                    d["measured_deg"],
                ]
            )
            for row in rows[~np.isnan(rows[:, 0])]:
                writer.writerow([arm, *(f"{v:.5f}" for v in row)])


def main() -> None:
    matplotlib.use("Agg")  # files only, no display
    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("--out", type=Path, default=Path("docs/figures"))
    cli.add_argument("--n-trials", type=int, default=3)
    cli.add_argument("--seed", type=int, default=0)
    args = cli.parse_args()
    if args.n_trials < 1:
        cli.error("--n-trials must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    data = traces(args.n_trials, args.seed)
    n = f"{args.n_trials} move-and-hold trials, seed {args.seed}"
    plot(
        data,
        "mm",
        f"Translational tracking: command vs measured ({n})",
        args.out / "fig6_translation.png",
    )
    plot(
        data,
        "deg",
        f"Rotational tracking: command vs measured ({n})",
        args.out / "fig7_rotation.png",
    )
    write_csv(data, args.out / "tracking_traces.csv")
    print(f"wrote {args.out}/fig6_translation.png, fig7_rotation.png, tracking_traces.csv")


if __name__ == "__main__":
    main()
