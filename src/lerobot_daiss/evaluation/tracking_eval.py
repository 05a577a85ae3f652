"""``daiss-tracking-eval``: the paper's move-and-hold tracking protocol in simulation.

The whole teleoperation path (`TeleopRig`: leader tools → simulated tracker → optional
low-pass filter → the leader's docking/hold/clutch and absolute mapping → workspace clamp
→ target queue → collision gate → mink IK → MuJoCo), one tracker frame per control tick
(60 Hz). The tools first rest at home until both arms have docked.

Each trial moves **both** leader tools at once, each from its home pose to its own random
target (offset 1–3 cm in a random direction, rotation 1–5° about a random axis) along a
minimum-jerk profile of ``MOVE_S``, holds it for the 2 s dwell, then returns home and
rests. Every trial gives one sample per arm; the summary pools both arms (2 × n_trials
samples) and ``per_arm`` gives each arm alone.

Metrics (printed as one JSON line; mm, degrees, seconds):

* ``position_error_mm`` / ``orientation_error_deg``: over the dwell's steady state (its
  last ``STEADY_S``), the mean distance / geodesic angle between the measured tool-tip
  pose and the **mapped command** submitted one control tick earlier, per trial and
  arm; then mean ± std over the samples. Tracker jitter that passes the mapping is in the
  command, so the follower's lag behind a jittering command counts as error.
* ``latency_s``: per trial and arm, ``t_F − t_L``, where ``t_L`` is when the true leader
  tool first comes within (``TOL_POSITION_M``, ``TOL_ANGLE_RAD``) of its target pose and
  ``t_F`` when the measured follower first comes within the same tolerance of its own
  steady-state pose (the mean over the steady window); crossing times are interpolated
  between ticks. A pure delay τ between leader and follower gives exactly τ.
* ``command_jitter_mm``: RMS deviation of the mapped command from its steady-state mean
  (the tracker jitter that reaches the arm).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping

import numpy as np

from lerobot_daiss.evaluation.teleop_rig import (
    COMMAND_RATE_HZ,
    LEADER_HOME,
    Frame,
    TeleopRig,
    interpolate,
    minimum_jerk,
    rotvec_quaternion,
)
from lerobot_daiss.features import ARMS
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

MOVE_S = 1.0
DWELL_S = 2.0
RETURN_S = 1.0
REST_S = 0.5
STEADY_S = 1.0
"""Steady-state window: the last second of the 2 s dwell."""
TOL_POSITION_M = 0.5e-3
TOL_ANGLE_RAD = math.radians(0.25)
OFFSET_RANGE_M = (0.01, 0.03)
ANGLE_RANGE_RAD = (math.radians(1.0), math.radians(5.0))


def crossing_time(times: np.ndarray, error: np.ndarray) -> float:
    """First time ``error`` (normalised, ≤ 1 inside the tolerance) drops to ≤ 1,
    interpolated linearly between samples; NaN if it never does."""
    inside = np.flatnonzero(error <= 1.0)
    if inside.size == 0:
        return math.nan
    i = int(inside[0])
    if i == 0:
        return float(times[0])
    e0, e1 = float(error[i - 1]), float(error[i])
    return float(times[i - 1] + (e0 - 1.0) / (e0 - e1) * (times[i] - times[i - 1]))


def _stack(frames: list[Frame], field: str, arm: str) -> tuple[np.ndarray, np.ndarray]:
    poses = [getattr(f, field)[arm] for f in frames]
    return np.array([p.position for p in poses]), np.array([p.quat for p in poses])


def _mean_quat(quats: np.ndarray) -> np.ndarray:
    aligned = quaternion.same_hemisphere(quats[0], quats)
    mean = aligned.mean(axis=0)
    return mean / np.linalg.norm(mean)


def _tolerance_error(positions, quats, goal_position, goal_quat) -> np.ndarray:
    dp = np.linalg.norm(positions - goal_position, axis=1) / TOL_POSITION_M
    dr = quaternion.angle_between(quats, goal_quat) / TOL_ANGLE_RAD
    return np.maximum(dp, dr)


def score_trial(frames: list[Frame], arrival_s: float, goals: Mapping[str, Pose]) -> dict:
    """Per-arm errors and latency of one trial (``frames`` from its start to the dwell's end)."""
    times = np.array([f.time_s for f in frames])
    steady = times >= arrival_s + DWELL_S - STEADY_S - 1e-9
    out = {}
    for arm in ARMS:
        mp, mq = _stack(frames, "measured", arm)
        cp, cq = _stack(frames, "command", arm)
        lp, lq = _stack(frames, "leader", arm)
        position_error = np.linalg.norm(mp[steady] - cp[steady], axis=1)
        angle_error = quaternion.angle_between(mq[steady], cq[steady])
        final_p, final_q = mp[steady].mean(axis=0), _mean_quat(mq[steady])
        t_leader = crossing_time(times, _tolerance_error(lp, lq, *goals[arm]))
        # The follower's pose after tick i is measured at times[i] + dt.
        dt = times[1] - times[0]
        t_follower = crossing_time(times + dt, _tolerance_error(mp, mq, final_p, final_q))
        jitter = cp[steady] - cp[steady].mean(axis=0)
        out[arm] = {
            "position_error_mm": 1e3 * float(position_error.mean()),
            "orientation_error_deg": math.degrees(float(angle_error.mean())),
            "latency_s": t_follower - t_leader,
            "command_jitter_mm": 1e3 * math.sqrt(float((jitter**2).sum(axis=1).mean())),
        }
    return out


def random_target(rng: np.random.Generator, home: Pose) -> Pose:
    """A leader target: 1–3 cm and 1–5° from ``home`` in random directions (tracker frame)."""
    direction = rng.normal(size=3)
    axis = rng.normal(size=3)
    offset = rng.uniform(*OFFSET_RANGE_M) * direction / np.linalg.norm(direction)
    angle = rng.uniform(*ANGLE_RANGE_RAD)
    rot = rotvec_quaternion(angle * axis / np.linalg.norm(axis))
    return Pose(home.position + offset, quaternion.multiply(rot, home.quat))


def run_trials(
    n_trials: int,
    seed: int = 0,
    tracker_config: SimulatedTrackerConfig | None = None,
    filter_hz: float = 0.0,
    traces: list[list[Frame]] | None = None,
) -> tuple[list[dict], TeleopRig]:
    """Run ``n_trials`` move-and-hold trials in one simulation; per-trial scores. With
    ``traces``, each trial's frames (move and dwell) are appended to it."""
    rig = TeleopRig(seed, tracker_config, filter_hz=filter_hz)
    rng = np.random.default_rng([seed, 4])
    home = dict(LEADER_HOME)
    rig.dock(home)
    for _ in range(round(REST_S / rig.dt)):
        rig.step(home)
    results = []
    for _ in range(n_trials):
        goals = {arm: random_target(rng, home[arm]) for arm in ARMS}
        start_s = rig.time_s
        arrival_s = start_s + MOVE_S
        frames = []
        for k in range(round((MOVE_S + DWELL_S) / rig.dt)):
            alpha = float(minimum_jerk(k * rig.dt / MOVE_S))
            frames.append(
                rig.step({arm: interpolate(home[arm], goals[arm], alpha) for arm in ARMS})
            )
        results.append(score_trial(frames, arrival_s, goals))
        if traces is not None:
            traces.append(frames)
        for k in range(round((RETURN_S + REST_S) / rig.dt)):
            alpha = float(minimum_jerk(k * rig.dt / RETURN_S))
            rig.step({arm: interpolate(goals[arm], home[arm], alpha) for arm in ARMS})
    return results, rig


def _mean_std(values) -> tuple[float, float]:
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std())


def summarize(results: list[dict], rig: TeleopRig, filter_hz: float) -> dict:
    """The JSON summary: pooled over both arms, then per arm."""

    def stats(samples: list[dict]) -> dict:
        out = {}
        for key in ("position_error_mm", "orientation_error_deg", "latency_s"):
            out[f"{key}_mean"], out[f"{key}_std"] = _mean_std([s[key] for s in samples])
        out["command_jitter_mm"] = float(np.mean([s["command_jitter_mm"] for s in samples]))
        return out

    pooled = [r[arm] for r in results for arm in ARMS]
    tc = rig.tracker.config
    return {
        **stats(pooled),
        "per_arm": {arm: stats([r[arm] for r in results]) for arm in ARMS},
        "n_trials": len(results),
        "arms": "both (moved together; one sample per arm per trial)",
        "samples": len(pooled),
        "tracker": {
            "rate_hz": tc.rate_hz,
            "position_noise_mm_rms": 1e3 * tc.position_noise_m,
            "orientation_noise_deg_rms": math.degrees(tc.orientation_noise_rad),
            "latency_s": tc.latency_s,
        },
        "filter_hz": filter_hz,
        "blocked_commands": int(rig.pipeline.gate.blocked_count),
        "clamped_commands": int(rig.pipeline.clamped_commands),
        "collisions": int(rig.sim.collisions),
    }


def evaluate(argv: list[str] | None = None) -> dict:
    """Parse the CLI arguments, run the trials, return the summary."""
    parser = argparse.ArgumentParser(
        prog="daiss-tracking-eval", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--n-trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--filter-hz",
        type=float,
        default=0.0,
        help="first-order low-pass cutoff on the tracker signal (Hz); 0 = off",
    )
    parser.add_argument(
        "--position-noise-mm", type=float, default=0.25, help="tracker jitter, 3-D RMS (mm)"
    )
    parser.add_argument("--tracker-latency-s", type=float, default=0.015)
    args = parser.parse_args(argv)
    if args.n_trials < 1:
        parser.error("--n-trials must be at least 1")
    tracker_config = SimulatedTrackerConfig(
        rate_hz=COMMAND_RATE_HZ,
        position_noise_m=args.position_noise_mm * 1e-3,
        latency_s=args.tracker_latency_s,
        seed=args.seed,
    )
    results, rig = run_trials(args.n_trials, args.seed, tracker_config, args.filter_hz)
    return summarize(results, rig, args.filter_hz)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: prints the summary as one JSON line."""
    print(json.dumps(evaluate(argv)))


if __name__ == "__main__":
    main()
