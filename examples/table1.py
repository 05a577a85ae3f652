"""The paper's Table I: Phase II time against the scanning-phase weight of PhaseACT's loss.

For each weight ``w`` PhaseACT is trained with ``--policy.phase_loss_weights=[1, w, 1, 2]``
(scanning is phase id 1, the paper's Phase II; the other phases keep the defaults), all with
the same steps, batch and seed, then evaluated with ``daiss-eval`` on the same held-out
seeds. Resumable at every level: a finished training or evaluation is skipped, a killed
training resumes from its last checkpoint (``--resume=true``), and ``table1.json`` /
``table1.md`` are rewritten after every finished trial::

    python examples/table1.py --dataset.repo_id=daiss/s5_demos_us \\
        --dataset.root=data/s5_demos_us --steps=4000 --eval-episodes=20 --jobs=2

``--jobs`` trainings (then evaluations) run at once, one thread each: 2 on a 2-core
machine. On a bigger machine raise ``--jobs``; with GPUs pass
``--train-arg=--policy.device=cuda`` (or launch trainings with ``accelerate launch``, as
LeRobot documents) and ``--eval-arg=--eval.batch_size=4`` for vectorised envs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
PAPER = {
    0.1: (8.64, 1.15),
    0.5: (12.44, 0.61),
    1.0: (11.79, 0.70),
    2.0: (15.18, 3.30),
    10.0: (25.18, 4.52),
}
"""The paper's Table I: Phase II time (s), mean and std, per scanning weight."""


@dataclass
class Trial:
    """One weight's training and evaluation directories (under ``--out``)."""

    weight: float
    out: Path
    steps: int

    @property
    def train_dir(self) -> Path:
        return self.out / f"w{self.weight:g}" / "train"

    @property
    def eval_dir(self) -> Path:
        return self.out / f"w{self.weight:g}" / "eval"

    @property
    def final_checkpoint(self) -> Path:
        return self.train_dir / "checkpoints" / f"{self.steps:06d}" / "pretrained_model"

    @property
    def resume_config(self) -> Path:
        return self.train_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"

    @property
    def report(self) -> Path:
        return self.eval_dir / "daiss_eval.json"

    def train_command(self, args: argparse.Namespace) -> list[str] | None:
        """The lerobot-train command still to run (None: trained). A run killed before its
        first checkpoint left nothing to resume: it starts over."""
        if self.final_checkpoint.is_dir():
            return None
        if self.resume_config.is_file():
            return [
                str(BIN / "lerobot-train"),
                f"--config_path={self.resume_config}",
                "--resume=true",
                f"--steps={self.steps}",
            ]
        shutil.rmtree(self.train_dir, ignore_errors=True)
        return [
            str(BIN / "lerobot-train"),
            f"--config_path={ROOT / 'configs' / 'train_phase_act.yaml'}",
            f"--dataset.repo_id={args.repo_id}",
            f"--dataset.root={args.root}",
            f"--policy.phase_loss_weights=[1,{self.weight:g},1,2]",
            f"--steps={self.steps}",
            f"--save_freq={args.save_freq}",
            f"--output_dir={self.train_dir}",
            *args.train_arg,
        ]

    def eval_command(self, args: argparse.Namespace) -> list[str] | None:
        """The daiss-eval command still to run (None: evaluated)."""
        if self.report.is_file():
            return None
        shutil.rmtree(self.eval_dir, ignore_errors=True)
        return [
            str(BIN / "daiss-eval"),
            f"--config_path={ROOT / 'configs' / 'eval_sim.yaml'}",
            f"--policy.path={self.final_checkpoint}",
            f"--eval.n_episodes={args.eval_episodes}",
            f"--seed={args.start_seed}",
            f"--output_dir={self.eval_dir}",
            *args.eval_arg,
        ]


def run_all(jobs, n_parallel: int, stage: str, on_done=lambda trial: None) -> None:
    """Run ``(trial, command, log)`` jobs, ``n_parallel`` at once (one thread each), with a
    progress bar, calling ``on_done(trial)`` as each succeeds; a failed job stops the sweep
    with its log's tail."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    env.setdefault("MUJOCO_GL", "egl")
    pending, running = list(jobs), []
    with tqdm(total=len(jobs), desc=stage, unit="trial") as bar:
        while pending or running:
            while pending and len(running) < n_parallel:
                trial, command, log = pending.pop(0)
                log.parent.mkdir(parents=True, exist_ok=True)
                with log.open("a") as f:
                    process = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT, env=env)
                running.append((trial, process, log))
            time.sleep(2.0)
            for item in list(running):
                trial, process, log = item
                if process.poll() is None:
                    continue
                running.remove(item)
                if process.returncode != 0:
                    for _, other, _ in running:
                        other.terminate()
                    tail = log.read_text(errors="replace")[-3000:]
                    sys.exit(f"table1: {stage} of w={trial.weight:g} failed (log {log}):\n{tail}")
                on_done(trial)
                bar.update(1)
                bar.set_postfix_str(f"w={trial.weight:g} done")


def row(trial: Trial) -> dict:
    """Table I's row of one evaluated trial (s, mm), beside the paper's."""
    aggregate = json.loads(trial.report.read_text())["aggregate"]
    phase2, overshoot = aggregate["phase2_time_s"], aggregate["probe_overshoot_mm"]
    paper = PAPER.get(trial.weight)
    return {
        "weight": trial.weight,
        "phase2_time_s_mean": phase2["mean"],
        "phase2_time_s_std": phase2["std"],
        "phase2_n": phase2["n"],
        "success_rate": aggregate["success_rate"],
        "n_episodes": aggregate["n_episodes"],
        "probe_overshoot_mm_mean": overshoot["mean"],
        "probe_overshoot_mm_std": overshoot["std"],
        "paper_phase2_time_s": None if paper is None else {"mean": paper[0], "std": paper[1]},
        "report": str(trial.report),
    }


def _mean_std(mean: float | None, std: float | None, digits: int = 2) -> str:
    return "n/a" if mean is None else f"{mean:.{digits}f} ± {std:.{digits}f}"


def write_table(rows: list[dict], out: Path, seconds: float) -> None:
    """``table1.json`` and a Markdown table, ours beside the paper's."""
    (out / "table1.json").write_text(json.dumps({"rows": rows, "wall_clock_s": seconds}, indent=2))
    lines = [
        "| w (scanning) | Phase II time, ours (s) | reached | success "
        "| probe overshoot (mm) | Phase II time, paper (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = r["paper_phase2_time_s"]
        lines.append(
            f"| {r['weight']:g} | {_mean_std(r['phase2_time_s_mean'], r['phase2_time_s_std'])} "
            f"| {r['phase2_n']}/{r['n_episodes']} | {100 * r['success_rate']:.0f} % "
            f"| {_mean_std(r['probe_overshoot_mm_mean'], r['probe_overshoot_mm_std'], 1)} "
            f"| {'—' if paper is None else _mean_std(paper['mean'], paper['std'])} |"
        )
    (out / "table1.md").write_text("\n".join(lines) + "\n")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cli.add_argument("--dataset.repo_id", dest="repo_id", required=True)
    cli.add_argument("--dataset.root", dest="root", type=Path, required=True)
    cli.add_argument("--weights", type=float, nargs="+", default=sorted(PAPER))
    cli.add_argument("--steps", type=int, default=4000, help="training steps, every weight")
    cli.add_argument("--save-freq", type=int, default=500, help="checkpoint period (steps)")
    cli.add_argument("--eval-episodes", type=int, default=20)
    cli.add_argument("--start-seed", type=int, default=2000, help="first held-out seed")
    cli.add_argument("--jobs", type=int, default=2, help="trainings / evaluations at once")
    cli.add_argument("--out", type=Path, default=Path("outputs/table1"))
    cli.add_argument("--train-arg", action="append", default=[], help="extra lerobot-train arg")
    cli.add_argument("--eval-arg", action="append", default=[], help="extra daiss-eval arg")
    args = cli.parse_args(argv)
    if args.steps < 1 or args.save_freq < 1 or args.eval_episodes < 1 or args.jobs < 1:
        cli.error("--steps, --save-freq, --eval-episodes and --jobs must be at least 1")
    if not (args.root / "meta" / "info.json").is_file():
        cli.error(f"no LeRobot dataset at --dataset.root={args.root}")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    start = time.monotonic()
    trials = [Trial(w, args.out, args.steps) for w in args.weights]

    def jobs(command, log: str) -> list:
        return [(t, c, t.out / f"w{t.weight:g}" / log) for t in trials if (c := command(t, args))]

    def write(_=None) -> None:  # after every finished evaluation: results as they come
        rows = [row(t) for t in trials if t.report.is_file()]
        write_table(rows, args.out, time.monotonic() - start)

    trainings = jobs(Trial.train_command, "train.log")
    run_all(trainings, args.jobs, "training")
    evaluations = jobs(Trial.eval_command, "eval.log")
    run_all(evaluations, args.jobs, "evaluation", on_done=write)
    write()
    minutes = (time.monotonic() - start) / 60
    print((args.out / "table1.md").read_text(), end="")
    print(
        f"table1: ran {len(trainings)} trainings and {len(evaluations)} evaluations in "
        f"{minutes:.1f} min; {args.out / 'table1.json'}"
    )


if __name__ == "__main__":
    main()
