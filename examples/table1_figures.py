"""The paper's Figs. 3 and 4: PhaseACT's needle insertion and probe scanning across the
scanning-phase weights of Table I, from closed-loop rollouts of each weight's trained policy.

    python examples/table1_figures.py --table1-out outputs/table1 --seeds 2000:2004 \\
        --out docs/figures

For each ``<table1-out>/w<w>/`` trained by ``examples/table1.py``, its last checkpoint drives
the simulated procedure on the held-out ``--seeds`` (`ClosedLoopPolicy`, one env in this
process), and every frame's phase, probe tip, needle tip and plan are kept in
``<table1-out>/w<w>/trajectories.json`` (written once per weight: a rerun only redraws;
delete the file after retraining that weight). Then:

* ``fig3_insertion.png``: the needle tip's progress along the planned insertion direction
  from the planned entry (mm; negative before the entry; the target lies at the planned
  depth, ``target_progress_mm`` in the CSV) against the time since NEEDLE_ALIGNMENT began
  (s), one colour per weight (red 0.1 … blue 10); a dot marks the switch to
  NEEDLE_INSERTION, the paper's phase-switch marker. A line without a dot never had its
  alignment accepted.
* ``fig4_scanning.png``: the probe tip along the elevation axis (mm, from where it first
  touched the gel) against the time since that contact (s), over ANATOMICAL_SCANNING and
  2 s past it; a dot marks the tracker accepting the target plane.

``table1_trajectories.csv`` beside the figures holds the plotted frames (weight, seed,
time s, phase, probe elevation mm, needle progress mm, target progress mm).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from lerobot_daiss import features
from lerobot_daiss.clinician.scripted_clinician import ELEVATION
from lerobot_daiss.phases import Phase

PROBE_POS = features.state_indices(features.pose_names("probe")[:3])
NEEDLE_POS = features.state_indices(features.pose_names("needle")[:3])
(PHASE,) = features.state_indices([features.PHASE_NAME])
ENTRY = features.state_indices(features.PLAN_NAMES[:3])
TARGET = features.state_indices(features.PLAN_NAMES[3:])
SCAN_TAIL_S = 2.0


def rollout(policy, env, seed: int) -> dict:
    """One episode: per frame the phase, probe and needle tips and plan (FR3 base, m)."""
    obs, _ = env.reset(seed=seed)
    fr3_T_panda = env.unwrapped.sim.fr3_T_panda
    policy.reset()
    frames, done = [], False
    while not done:
        state = np.asarray(obs["agent_pos"], float)
        needle = fr3_T_panda[:3, :3] @ state[NEEDLE_POS] + fr3_T_panda[:3, 3]
        frames.append([state[PHASE], *state[PROBE_POS], *needle, *state[ENTRY], *state[TARGET]])
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    return {
        "seed": seed,
        "fps": env.unwrapped.metadata["render_fps"],
        "success": bool(info.get("is_success", False)),
        "frames": np.round(frames, 6).tolist(),
    }


def trajectories(trial: Path, seeds: range) -> list[dict]:
    """The trial's rollouts, from its ``trajectories.json`` or run now and kept there."""
    cache = trial / "trajectories.json"
    if cache.is_file():
        kept = json.loads(cache.read_text())
        if [e["seed"] for e in kept] == list(seeds):
            return kept
    import gymnasium as gym

    from lerobot_daiss.envs import ENV_ID
    from lerobot_daiss.policies.closed_loop import ClosedLoopPolicy

    checkpoint = trial / "train" / "checkpoints" / "last" / "pretrained_model"
    if not checkpoint.is_dir():
        raise SystemExit(f"table1_figures: no trained checkpoint at {checkpoint}")
    policy = ClosedLoopPolicy.load(str(checkpoint))
    env = gym.make(ENV_ID, disable_env_checker=True)
    episodes = [rollout(policy, env, seed) for seed in seeds]
    env.close()
    cache.write_text(json.dumps(episodes))
    return episodes


def profiles(episode: dict) -> dict:
    """The seed, fps, and per frame: time (s), phase, probe elevation from first contact
    (mm), needle and target progress along the planned direction from the entry (mm), on
    the final plan of the episode."""
    f = np.asarray(episode["frames"])
    phase, probe, needle = f[:, 0], f[:, 1:4], f[:, 4:7]
    entry, target = f[-1, 7:10], f[-1, 10:13]
    direction = (target - entry) / np.linalg.norm(target - entry)
    contact = np.flatnonzero(phase >= Phase.ANATOMICAL_SCANNING)
    first = contact[0] if contact.size else 0
    return {
        "seed": episode["seed"],
        "fps": episode["fps"],
        "time_s": np.arange(len(f)) / episode["fps"],
        "phase": phase,
        "probe_elevation_mm": 1e3 * (probe - probe[first]) @ ELEVATION,
        "needle_progress_mm": 1e3 * (needle - entry) @ direction,
        "target_progress_mm": np.full(len(f), 1e3 * np.linalg.norm(target - entry)),
    }


def first_frame(phase: np.ndarray, at_least: Phase) -> int | None:
    hit = np.flatnonzero(phase >= at_least)
    return int(hit[0]) if hit.size else None


def _line(ax, t, y, colour, weight: float, labelled: set, marker: int | None) -> None:
    """One episode's line, labelled with its weight the first time on ``ax``, and a dot at
    frame ``marker`` (the phase switch) if it had one."""
    ax.plot(t, y, color=colour, lw=1, label=None if ax in labelled else f"w = {weight:g}")
    labelled.add(ax)
    if marker is not None:
        ax.plot(t[marker], y[marker], "o", color=colour)


def draw(runs: dict[float, list[dict]], out: Path) -> None:
    """Figs. 3 and 4 from each weight's episode `profiles`."""
    matplotlib.use("Agg")
    colours = plt.get_cmap("turbo")(np.linspace(0.92, 0.08, len(runs)))  # red … blue
    fig3, ax3 = plt.subplots(figsize=(7, 4))
    fig4, ax4 = plt.subplots(figsize=(7, 4))
    for colour, (weight, episodes) in zip(colours, sorted(runs.items()), strict=True):
        labelled: set = set()
        for p in episodes:
            align = first_frame(p["phase"], Phase.NEEDLE_ALIGNMENT)
            insert = first_frame(p["phase"], Phase.NEEDLE_INSERTION)
            scan = first_frame(p["phase"], Phase.ANATOMICAL_SCANNING)
            if align is not None:
                t = p["time_s"][align:] - p["time_s"][align]
                marker = None if insert is None else insert - align
                _line(ax3, t, p["needle_progress_mm"][align:], colour, weight, labelled, marker)
            if scan is not None:
                end = len(p["time_s"]) if align is None else align
                end = min(len(p["time_s"]), end + int(SCAN_TAIL_S * p["fps"]))
                t = p["time_s"][scan:end] - p["time_s"][scan]
                marker = None if align is None else align - scan
                _line(ax4, t, p["probe_elevation_mm"][scan:end], colour, weight, labelled, marker)
    ax3.axhline(0.0, color="grey", lw=0.5)
    ax3.set(
        xlabel="time since NEEDLE_ALIGNMENT began (s)",
        ylabel="needle tip along the plan from the entry (mm)",
        title="Fig. 3: Phase IV insertion across weights (dot: phase switch)",
    )
    ax4.set(
        xlabel="time since first contact (s)",
        ylabel="probe along elevation (mm)",
        title="Fig. 4: Phase II scanning across weights (dot: target plane)",
    )
    for fig, ax, name in ((fig3, ax3, "fig3_insertion.png"), (fig4, ax4, "fig4_scanning.png")):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)


def write_csv(runs: dict[float, list[dict]], path: Path) -> None:
    """The plotted frames of each weight's episode `profiles`, one row each."""
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "weight",
                "seed",
                "time_s",
                "phase",
                "probe_elevation_mm",
                "needle_progress_mm",
                "target_progress_mm",
            ]
        )
        for weight, episodes in sorted(runs.items()):
            for p in episodes:
                for i in range(len(p["time_s"])):
                    writer.writerow(
                        [
                            weight,
                            p["seed"],
                            round(p["time_s"][i], 4),
                            int(p["phase"][i]),
                            round(p["probe_elevation_mm"][i], 3),
                            round(p["needle_progress_mm"][i], 3),
                            round(p["target_progress_mm"][i], 3),
                        ]
                    )


def main() -> None:
    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("--table1-out", type=Path, default=Path("outputs/table1"))
    cli.add_argument("--seeds", default="2000:2004", help="START:STOP, held-out seeds")
    cli.add_argument("--out", type=Path, default=Path("docs/figures"))
    cli.add_argument("--weights", type=float, nargs="+", help="only these (default: every w*/)")
    args = cli.parse_args()
    start, _, stop = args.seeds.partition(":")
    seeds = range(int(start), int(stop))
    trials = sorted(args.table1_out.glob("w*/train"))
    if args.weights:
        trials = [t for t in trials if float(t.parent.name[1:]) in args.weights]
    if not trials:
        raise SystemExit(
            f"table1_figures: no w*/train under {args.table1_out}; run examples/table1.py"
        )
    from tqdm import tqdm

    runs = {
        float(t.parent.name[1:]): [profiles(e) for e in trajectories(t.parent, seeds)]
        for t in tqdm(trials, desc="rollouts", unit="weight")
    }
    args.out.mkdir(parents=True, exist_ok=True)
    draw(runs, args.out)
    write_csv(runs, args.out / "table1_trajectories.csv")
    print(
        f"table1_figures: {len(runs)} weights × {len(seeds)} seeds → "
        f"{args.out / 'fig3_insertion.png'}, {args.out / 'fig4_scanning.png'}"
    )


if __name__ == "__main__":
    main()
