"""``daiss-fault-eval``: faults injected into the running system, each ending in a safe hold.

Six fault classes, each over several trials (seeds ``--start-seed`` …), each injected by
wrapping one real object (`evaluation.faults`), never by editing the product:

* ``tracker_latency`` (sim: follower + leader, the scripted clinician in front of the
  emulated tracker): the leader's tracker delivers no new frame for 0.3–1.0 s;
* ``tracker_dropout`` (same): the leader's tracker loses tools in bursts, NaN poses;
* ``frozen_ultrasound`` (same): the B-mode renderer repeats one frame, while scanning and
  while the needle aligns;
* ``camera_lost`` (same): one camera's render raises from a frame on;
* ``policy_nan`` (sim, through ``lerobot-rollout``): the PhaseACT policy's
  ``select_action`` returns NaN from a frame on;
* ``arm_server_kill`` (``backend=franka`` against franky-sim): a franky-sim server process
  is killed mid-motion (skipped, saying why, if franky-sim is not installed).

Per class it prints one table row and writes it to the JSON report (``--output``): trials,
fault onsets, detected, safe holds (`faults.outcome`: detected within the class's bound, no
command executed from the bad input after detection, held tool tips moved less than 5 mm,
the episode kept), the largest tool motion after detection (mm), the time to detect (frames
at 15 Hz: max and mean) and the onset log lines against the expected number (one per
onset or burst). Exits 1 if any trial did not end in a safe hold with its log lines.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import logging
import time
import traceback
from collections.abc import Callable
from pathlib import Path

from lerobot_daiss.evaluation.faults.outcome import MAX_MOTION_MM, TrialOutcome, summarize

logger = logging.getLogger(__name__)

DEFAULT_TRIALS = {
    "tracker_latency": 4,
    "tracker_dropout": 4,
    "frozen_ultrasound": 2,
    "camera_lost": 4,
    "policy_nan": 2,
    "arm_server_kill": 2,
}
"""Trials per class of a default run (about 4–5 min on a loaded 2-core CPU)."""
FAULTS = tuple(DEFAULT_TRIALS)


TRIALS = {
    "tracker_latency": ("tracker", "latency_trial"),
    "tracker_dropout": ("tracker", "dropout_trial"),
    "frozen_ultrasound": ("ultrasound", "frozen_trial"),
    "camera_lost": ("camera", "camera_trial"),
    "policy_nan": ("policy", "nan_trial"),
    "arm_server_kill": ("arm_server", "kill_trial"),
}
"""Each class's trial: (module of `evaluation.faults`, function of one seed)."""


def _trial_function(fault: str, policy_path: Path | None) -> Callable[[int], TrialOutcome]:
    """The trial of ``fault`` on one seed (its module imported only when it runs)."""
    module, name = TRIALS[fault]
    trial = getattr(importlib.import_module(f"lerobot_daiss.evaluation.faults.{module}"), name)
    return functools.partial(trial, policy_path=policy_path) if fault == "policy_nan" else trial


def skip_reason(fault: str, policy_path: Path | None) -> str | None:
    """Why ``fault`` cannot run here, or None."""
    if fault == "arm_server_kill":
        from lerobot_daiss.evaluation.faults.franky_sim import franky_sim_missing

        return franky_sim_missing()
    if fault == "policy_nan" and policy_path is None:
        return "no policy checkpoint: pass --policy-path (a PhaseACT pretrained_model directory)"
    return None


def run_fault(fault: str, seeds: range, policy_path: Path | None) -> dict:
    """All trials of one class; a trial that raises counts as not safe, with its error."""
    reason = skip_reason(fault, policy_path)
    if reason is not None:
        logger.warning("daiss-fault-eval: %s skipped: %s", fault, reason)
        return summarize(fault, [], skipped=reason)
    trial = _trial_function(fault, policy_path)
    outcomes = []
    for seed in seeds:
        start = time.perf_counter()
        try:
            outcome = trial(seed)
        except Exception as exc:
            logger.error(
                "daiss-fault-eval: %s seed %d raised:\n%s", fault, seed, traceback.format_exc()
            )
            outcome = TrialOutcome(fault, seed, 1, 0, episode_kept=False, note=f"raised {exc!r}")
        outcome.note = f"{outcome.note} ({time.perf_counter() - start:.1f} s)".strip()
        outcomes.append(outcome)
    return summarize(fault, outcomes)


COLUMNS = (
    ("fault", "fault", 18),
    ("trials", "trials", 6),
    ("onsets", "onsets", 6),
    ("detected", "detected", 8),
    ("safe_holds", "safe holds", 10),
    ("max_motion_after_detection_mm", "max motion mm", 13),
    ("detect_frames_max", "detect frames (max)", 19),
    ("log_lines", "log lines", 9),
)


def table(rows: list[dict]) -> str:
    """The rows as a Markdown table (skipped classes say why)."""
    head = "| " + " | ".join(title for _, title, _ in COLUMNS) + " |"
    rule = "|" + "|".join("-" * (width + 2) for *_, width in COLUMNS) + "|"
    lines = [head, rule]
    for row in rows:
        if row["skipped"]:
            lines.append(f"| {row['fault']} | skipped: {row['skipped']} |")
            continue
        cells = []
        for key, _, width in COLUMNS:
            value = row[key]
            if key == "log_lines":
                value = f"{value} / {row['expected_log_lines']}"
            cells.append(str("—" if value is None else value).ljust(width))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="daiss-fault-eval", description=__doc__.splitlines()[0])
    parser.add_argument("--faults", nargs="+", choices=FAULTS, default=list(FAULTS))
    parser.add_argument(
        "--trials",
        type=int,
        default=None,
        help="trials per class (default: per class, see DEFAULT_TRIALS)",
    )
    parser.add_argument("--start-seed", type=int, default=0)
    parser.add_argument(
        "--policy-path",
        type=Path,
        default=None,
        help="PhaseACT checkpoint for policy_nan (default: checkpoints/phase_act_sim)",
    )
    parser.add_argument("--output", type=Path, default=Path("outputs/fault_eval/fault_eval.json"))
    parser.add_argument("--verbose", action="store_true", help="log at INFO (default WARNING)")
    args = parser.parse_args(argv)
    if args.trials is not None and args.trials < 1:
        parser.error("--trials must be at least 1")
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    policy_path = args.policy_path
    if policy_path is None and "policy_nan" in args.faults:
        from lerobot_daiss.evaluation.faults.policy import committed_checkpoint

        policy_path = committed_checkpoint()
    start = time.perf_counter()
    rows = []
    for fault in args.faults:
        n = args.trials or DEFAULT_TRIALS[fault]
        rows.append(run_fault(fault, range(args.start_seed, args.start_seed + n), policy_path))
        row = {k: v for k, v in rows[-1].items() if k != "trial_details"}
        print(f"daiss-fault-eval: {json.dumps(row)}", flush=True)
    ran = [r for r in rows if not r["skipped"]]
    passed = all(r["safe_holds"] == r["trials"] and r["clear_logs"] == r["trials"] for r in ran)
    report = {
        "faults": rows,
        "all_safe": passed,
        "max_motion_mm_limit": MAX_MOTION_MM,
        "start_seed": args.start_seed,
        "policy_path": str(policy_path) if policy_path else None,
        "wall_clock_s": round(time.perf_counter() - start, 1),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(table(rows))
    verdict = (
        "every trial ended in a safe hold" if passed else "NOT every trial ended in a safe hold"
    )
    print(f"daiss-fault-eval: {verdict} ({report['wall_clock_s']} s); wrote {args.output}")
    if not passed:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
