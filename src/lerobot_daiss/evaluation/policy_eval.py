"""``daiss-eval``: LeRobot's own ``lerobot-eval`` on the simulated procedure, then its report.

::

    daiss-eval --policy.path=outputs/train/phase_act/checkpoints/last/pretrained_model \\
        --env.type=daiss --eval.n_episodes=10 --eval.batch_size=1 --seed=1000 \\
        --output_dir=outputs/eval/phase_act [--daiss.rrd_dir=outputs/eval/phase_act/rrd]
    daiss-eval --report outputs/eval/phase_act/eval_info.json   # report an existing run

The first form takes every ``lerobot-eval`` argument (LeRobot's ``EvalPipelineConfig``
parsing; ``--config_path=configs/eval_sim.yaml`` too) and runs
``lerobot.scripts.lerobot_eval.eval_main``, which writes ``eval_info.json``. A
``--policy.path`` that names a local directory without a checkpoint fails first, with one
message naming it (LeRobot would take it for a Hub repo id). ``--daiss.rrd_dir=DIR`` (this
command's own, off by default) also writes each episode's DAISS view with the policy's
predicted chunks and its failure reason to ``DIR/episode_<episode_ix>.rrd``
(`viz.rollout_recorder`; the envs must run in this process). Both forms then write, beside
``eval_info.json``:

* ``daiss_eval.json``: ``{"eval_info", "aggregate", "episodes"}``;
* ``daiss_eval_episodes.csv``: one row per episode (`CSV_COLUMNS`);

and print a short summary, then the aggregate as one JSON line.

Each episode's values are the env's ``info["metrics"]`` at its done step, as LeRobot stores
them (``per_task[..]["metrics"]["per_episode"][i]["metrics"]``; their meaning, units and
frames: `lerobot_daiss.envs.needle_insertion_env`). ``success`` is LeRobot's (``is_success``
at any step of the episode); the env's sticky ``success`` metric must agree with it, and
the success rate with ``pc_success``, else the report refuses the file (ValueError).

Aggregate: ``n_episodes``, ``n_success``, ``success_rate``, LeRobot's ``pc_success_ci95``;
``targeting_error_mm`` over the successes and over all episodes; ``phase2_time_s`` over
the episodes that reached NEEDLE_ALIGNMENT, and ``probe_overshoot_mm`` over those (null
in an older file without it); ``target_in_view_fraction`` over those that
reached NEEDLE_INSERTION; ``phase_duration_s_mean`` (all episodes); ``failure_reasons``
(count per `FailureReason.describe` text, failures only); totals of ``collisions`` (policy
steps with the arms in contact), ``commands_blocked`` (control ticks), ``commands_clamped``
and ``actions_rejected``, and ``episodes_with_collision``. Each statistic is ``{n, mean,
std, median}`` (population std), null over no episodes; mm and s.
"""

# No ``from __future__ import annotations``: LeRobot's ``parser.wrap`` reads the config
# class from the wrapped function's annotation object.

import argparse
import csv
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from lerobot_daiss.envs.needle_insertion_env import FailureReason, phase_metric
from lerobot_daiss.phases import Phase

EVAL_INFO = "eval_info.json"
REPORT_JSON = "daiss_eval.json"
EPISODES_CSV = "daiss_eval_episodes.csv"

PHASE_COLUMNS = [phase_metric(p) for p in Phase]
COUNTERS = ["commands_blocked", "commands_clamped", "actions_rejected", "collisions"]
RRD_DIR_ARG = "--daiss.rrd_dir"
METRICS = [
    "targeting_error_mm",
    "phase_reached",
    *PHASE_COLUMNS,
    "phase2_time_s",
    "target_in_view_fraction",
    *COUNTERS,
    "success",
    "failure_code",
]
"""The env's metrics an episode of ``eval_info.json`` must have."""
OPTIONAL_METRICS = ["probe_overshoot_mm"]
"""Metrics added later: an older ``eval_info.json`` without them reports them as null."""
CSV_COLUMNS = [
    "episode_ix",
    "seed",
    "success",
    "targeting_error_mm",
    "phase_reached",
    *PHASE_COLUMNS,
    "phase2_time_s",
    *OPTIONAL_METRICS,
    "target_in_view_fraction",
    *COUNTERS,
    "failure_reason",
]


class CheckpointError(ValueError):
    """``--policy.path`` names a local checkpoint that is not there."""


# -- report -------------------------------------------------------------------------------


def report_from_eval_info(path: str | Path) -> dict:
    """The DAISS report of one ``eval_info.json`` (see the module docstring)."""
    path = Path(path)
    eval_info = json.loads(path.read_text())
    if not {"per_task", "overall"} <= set(eval_info):
        raise ValueError(f"{path} is not a lerobot-eval eval_info.json (no per_task/overall)")
    episodes = _episodes(eval_info, path)
    if not episodes:
        raise ValueError(f"{path}: no episodes")
    n = len(episodes)
    n_success = sum(e["success"] for e in episodes)
    pc_success = eval_info["overall"]["pc_success"]
    if not math.isclose(100.0 * n_success / n, pc_success, abs_tol=1e-6):
        raise ValueError(
            f"{path}: {n_success}/{n} episodes succeeded but pc_success is {pc_success}"
        )
    reached_alignment = [e for e in episodes if e["phase_reached"] >= Phase.NEEDLE_ALIGNMENT]
    reached_insertion = [e for e in episodes if e["phase_reached"] >= Phase.NEEDLE_INSERTION]
    failures = Counter(e["failure_reason"] for e in episodes if not e["success"])
    aggregate = {
        "n_episodes": n,
        "n_success": n_success,
        "success_rate": n_success / n,
        "pc_success_ci95": eval_info["overall"].get("pc_success_ci95"),
        "targeting_error_mm": {
            "successes": _stats([e["targeting_error_mm"] for e in episodes if e["success"]]),
            "all": _stats([e["targeting_error_mm"] for e in episodes]),
        },
        "phase2_time_s": _stats([e["phase2_time_s"] for e in reached_alignment]),
        "probe_overshoot_mm": _stats(
            [
                e["probe_overshoot_mm"]
                for e in reached_alignment
                if e["probe_overshoot_mm"] is not None
            ]
        ),
        "target_in_view_fraction": _stats(
            [e["target_in_view_fraction"] for e in reached_insertion]
        ),
        "phase_duration_s_mean": {
            p.name.lower(): float(np.mean([e[phase_metric(p)] for e in episodes])) for p in Phase
        },
        "failure_reasons": dict(failures.most_common()),
        **{f"{name}_total": int(sum(e[name] for e in episodes)) for name in COUNTERS},
        "episodes_with_collision": sum(e["collisions"] > 0 for e in episodes),
    }
    return {"eval_info": str(path), "aggregate": aggregate, "episodes": episodes}


def _episodes(eval_info: dict, path: Path) -> list[dict]:
    """One row per episode of every task, in `CSV_COLUMNS` order."""
    rows = []
    for task in eval_info["per_task"]:
        for episode in task["metrics"]["per_episode"]:
            ix = episode["episode_ix"]
            metrics = episode.get("metrics") or {}
            missing = [name for name in METRICS if name not in metrics]
            if missing:
                raise ValueError(
                    f"{path}: episode {ix} lacks the DAISS metrics {missing} "
                    "(evaluated on another env, or before the env reported them?)"
                )
            success = bool(episode["success"])
            if success != bool(metrics["success"]):
                raise ValueError(
                    f"{path}: episode {ix}: LeRobot's success is {success} but the env's "
                    f"success metric is {metrics['success']}"
                )
            phase_reached = int(metrics["phase_reached"])
            rows.append(
                {
                    "episode_ix": ix,
                    "seed": episode.get("seed"),
                    "success": success,
                    "targeting_error_mm": metrics["targeting_error_mm"],
                    "phase_reached": phase_reached,
                    **{name: metrics[name] for name in PHASE_COLUMNS},
                    "phase2_time_s": metrics["phase2_time_s"],
                    **{name: metrics.get(name) for name in OPTIONAL_METRICS},
                    "target_in_view_fraction": metrics["target_in_view_fraction"],
                    **{name: int(metrics[name]) for name in COUNTERS},
                    "failure_reason": failure_reason(metrics),
                }
            )
    return rows


def failure_reason(metrics: dict[str, float]) -> str:
    """`FailureReason.describe` of an episode's ``info["metrics"]``."""
    reason = FailureReason(int(metrics["failure_code"]))
    return reason.describe(int(metrics["phase_reached"]))


def _stats(values: list[float]) -> dict:
    if not values:
        return {"n": 0, "mean": None, "std": None, "median": None}
    a = np.asarray(values, dtype=float)
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "std": float(a.std()),
        "median": float(np.median(a)),
    }


def write_report(report: dict, directory: str | Path) -> tuple[Path, Path]:
    """Write `REPORT_JSON` and `EPISODES_CSV` into ``directory``; returns their paths."""
    directory = Path(directory)
    json_path, csv_path = directory / REPORT_JSON, directory / EPISODES_CSV
    json_path.write_text(json.dumps(report, indent=2))
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(report["episodes"])
    return json_path, csv_path


def summary_lines(report: dict) -> list[str]:
    """A few human-readable lines (mm, s)."""
    a = report["aggregate"]
    error = a["targeting_error_mm"]
    phase2 = a["phase2_time_s"]
    failures = ", ".join(f"{reason} ×{count}" for reason, count in a["failure_reasons"].items())
    durations = ", ".join(f"{name} {s:.1f}" for name, s in a["phase_duration_s_mean"].items())
    return [
        f"success {100 * a['success_rate']:.1f}% ({a['n_success']}/{a['n_episodes']} episodes)",
        f"targeting error (mm): successes {_mean_std(error['successes'])}, "
        f"all {_mean_std(error['all'])}",
        f"Phase II time (s): {_mean_std(phase2)} over {phase2['n']} episode(s) that reached "
        "NEEDLE_ALIGNMENT",
        f"probe travel after the target plane (mm): {_mean_std(a['probe_overshoot_mm'])}",
        f"mean time per phase (s): {durations}",
        f"failures: {failures or 'none'}",
        f"safety: {a['collisions_total']} collision steps, {a['commands_blocked_total']} "
        f"gate-blocked ticks, {a['commands_clamped_total']} clamped commands, "
        f"{a['actions_rejected_total']} rejected actions",
    ]


def _mean_std(stats: dict) -> str:
    if stats["n"] == 0:
        return "n/a"
    return f"{stats['mean']:.2f} ± {stats['std']:.2f} (median {stats['median']:.2f})"


# -- running LeRobot's evaluation -------------------------------------------------------


def check_checkpoint(path: str | None) -> None:
    """Raise `CheckpointError` if ``path`` (``--policy.path``) names a local directory
    that does not exist or holds no ``config.json``. A path counts as local when it is
    absolute, starts with ``.`` or ``~``, has two or more ``/``, or its parent exists; any
    other name is left to LeRobot as a Hub repo id."""
    if path is None:
        return
    local = Path(path).expanduser()
    if local.is_dir():
        if not (local / "config.json").is_file():
            raise CheckpointError(
                f"no checkpoint in {local} (no config.json): --policy.path must be a "
                "pretrained_model directory, e.g. outputs/train/<job>/checkpoints/last/"
                "pretrained_model"
            )
        return
    looks_local = (
        local.is_absolute()
        or path.startswith((".", "~"))
        or path.count("/") >= 2
        or (path.count("/") == 1 and local.parent.is_dir())
    )
    if local.exists() or looks_local:
        raise CheckpointError(f"checkpoint not found: {local} is not a directory")


def check_policy_fits_env(policy_cfg, env_cfg) -> None:
    """Refuse (`FeatureMismatchError`) a checkpoint whose inputs the env does not provide: a
    camera it was trained with, an image size, the state layout (PhaseACT names its state
    dims; the DAISS env's are `features.state_names`)."""
    from lerobot.envs.utils import env_to_policy_features

    from lerobot_daiss import features
    from lerobot_daiss.envs.configuration_daiss import DaissEnvConfig
    from lerobot_daiss.policies.input_check import check_inputs

    provided = {k: tuple(f.shape) for k, f in env_to_policy_features(env_cfg).items()}
    required = getattr(policy_cfg, "read_features", policy_cfg.input_features)
    state_names = getattr(policy_cfg, "state_names", None)
    env_state_names = features.state_names() if isinstance(env_cfg, DaissEnvConfig) else None
    check_inputs(
        required, provided, state_names, env_state_names, source=f"--env.type={env_cfg.type}"
    )


def pop_rrd_dir(args: list[str]) -> tuple[Path | None, list[str]]:
    """``--daiss.rrd_dir`` (``=DIR`` or ``DIR``) out of ``args``, and the other arguments."""
    rest, rrd_dir = [], None
    arguments = iter(args)
    for arg in arguments:
        if arg == RRD_DIR_ARG:
            rrd_dir = next(arguments, "")
        elif arg.startswith(f"{RRD_DIR_ARG}="):
            rrd_dir = arg.removeprefix(f"{RRD_DIR_ARG}=")
        else:
            rest.append(arg)
    if rrd_dir == "":
        raise ValueError(f"{RRD_DIR_ARG} needs a directory")
    return (None if rrd_dir is None else Path(rrd_dir)), rest


def run_lerobot_eval(rrd_dir: Path | None = None) -> Path:
    """``lerobot-eval`` with this process's command line; returns its eval_info.json.
    ``rrd_dir``: also write each episode's .rrd there (`record_rollouts`)."""
    from lerobot.configs import parser
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.scripts.lerobot_eval import eval_main

    @parser.wrap()
    def evaluate(cfg: EvalPipelineConfig) -> Path:
        try:
            check_policy_fits_env(cfg.policy, cfg.env)
        except ValueError as error:
            sys.exit(f"daiss-eval: error: {error}")
        if rrd_dir is None:
            eval_main(cfg)
        else:
            from lerobot_daiss.viz.rollout_recorder import record_rollouts

            if cfg.eval.use_async_envs and cfg.eval.batch_size > 1:
                sys.exit(
                    f"daiss-eval: error: {RRD_DIR_ARG} records the envs in this process: add "
                    "--eval.use_async_envs=false (or --eval.batch_size=1)"
                )
            with record_rollouts(rrd_dir, cfg.eval.n_episodes, failure_reason):
                eval_main(cfg)
        return Path(cfg.output_dir) / EVAL_INFO

    return evaluate()


def main() -> None:
    args = sys.argv[1:]
    if any(arg == "--report" or arg.startswith("--report=") for arg in args):
        cli = argparse.ArgumentParser(
            prog="daiss-eval", description="Report an existing lerobot-eval run."
        )
        cli.add_argument("--report", type=Path, required=True, metavar="EVAL_INFO_JSON")
        eval_info = cli.parse_args(args).report
        if not eval_info.is_file():
            sys.exit(f"daiss-eval: error: no such file: {eval_info}")
    else:
        from lerobot.configs import parser
        from lerobot.utils.import_utils import register_third_party_plugins
        from lerobot.utils.utils import init_logging

        try:
            rrd_dir, args = pop_rrd_dir(args)
            check_checkpoint(parser.get_path_arg("policy", args))
        except ValueError as error:
            sys.exit(f"daiss-eval: error: {error}")
        sys.argv[1:] = args  # LeRobot's parser reads sys.argv; --daiss.* is not its
        init_logging()
        register_third_party_plugins()
        eval_info = run_lerobot_eval(rrd_dir)
    try:
        report = report_from_eval_info(eval_info)
    except ValueError as error:
        sys.exit(f"daiss-eval: error: {error}")
    paths = write_report(report, eval_info.parent)
    print("\n".join(f"daiss-eval: {line}" for line in summary_lines(report)))
    print(f"daiss-eval: wrote {paths[0]} and {paths[1]}")
    print(json.dumps(report["aggregate"]))


if __name__ == "__main__":
    main()
