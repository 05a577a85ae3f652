"""A policy emitting NaN, deployed through ``lerobot-rollout``.

The trial runs LeRobot's own ``lerobot-rollout`` (its ``rollout`` entry point, in this
process) with ``--strategy.type=daiss_base`` on the follower's ``sim`` backend and a PhaseACT
checkpoint. Once LeRobot has built the rollout context, `NaNAfter` wraps the loaded policy's
``select_action``: it passes the policy's actions for ``onset`` frames, then returns NaN of
the same shape (a diverged network), through LeRobot's post-processor (relative → absolute
actions), interpolator and action processor to `DaissFollower.send_action`. `RolloutWatch`
wraps the follower's ``get_observation`` / ``send_action`` to record each frame and ends the
rollout (LeRobot's shutdown event) ``after`` frames past the onset.

The follower must reject every NaN action (`control.action_validation`): the arms hold
their last accepted targets, one log line names the key and the problem (then every 100th).
"""

from __future__ import annotations

import contextlib
import logging
import sys
import tempfile
from pathlib import Path

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.evaluation.faults.outcome import LogLines, TrialOutcome, motion_mm

FOLLOWER_LOGGER = "lerobot_daiss.robots.daiss_follower"
REJECTED_LINE = r"rejected action #\d+"
ONSET_FRAMES = (8, 20)
"""Range of the frame from which the policy emits NaN."""
AFTER_FRAMES = 20
"""Frames the rollout runs after the onset."""
POSITION_KEYS = {arm: [f"{arm}.{a}" for a in "xyz"] for arm in features.ARMS}


def committed_checkpoint() -> Path | None:
    """The repository's PhaseACT checkpoint (``checkpoints/phase_act_sim``), if present."""
    path = Path(__file__).resolve().parents[4] / "checkpoints" / "phase_act_sim"
    return path if (path / "config.json").is_file() else None


class NaNAfter:
    """``select_action`` of ``policy``, NaN from its ``onset``-th call (0-based) on."""

    def __init__(self, select_action, onset: int):
        self._select_action = select_action
        self.onset = onset
        self.calls = 0

    def __call__(self, *args, **kwargs):
        import torch

        action = self._select_action(*args, **kwargs)
        self.calls += 1
        if self.calls <= self.onset:
            return action
        if isinstance(action, torch.Tensor):
            return torch.full_like(action, float("nan"))
        return {**action, "action": torch.full_like(action["action"], float("nan"))}


class RolloutWatch:
    """Records the follower's frames during a rollout and ends it ``stop_after`` sends in."""

    def __init__(self, robot, shutdown_event, stop_after: int):
        self.robot = robot
        self.measured: list[dict[str, np.ndarray]] = []
        self.queued: list[dict[str, np.ndarray]] = []
        self.rejected: list[int] = []
        """`DaissFollower.rejected_actions` after each send."""
        self.bad_input: list[bool] = []
        """Whether each action sent held a NaN."""
        self.complete: list[bool] = []
        self._shutdown = shutdown_event
        self._stop_after = stop_after
        self._observe, self._send = robot.get_observation, robot.send_action
        robot.get_observation, robot.send_action = self.get_observation, self.send_action

    def get_observation(self):
        observation = self._observe()
        self.measured.append(
            {arm: np.array([observation[k] for k in keys]) for arm, keys in POSITION_KEYS.items()}
        )
        self.complete.append(all(name in observation for name in self.robot.observation_features))
        return observation

    def send_action(self, action):
        self.bad_input.append(bool(np.isnan([float(v) for v in action.values()]).any()))
        queued = self._send(action)
        vector = np.array([queued[n] for n in features.action_names()])
        self.queued.append({arm: vector[7 * i : 7 * i + 7] for i, arm in enumerate(features.ARMS)})
        self.rejected.append(self.robot.rejected_actions)
        if len(self.queued) >= self._stop_after:
            self._shutdown.set()
        return queued


def _calibration_file(directory: Path, robot_id: str) -> None:
    """The simulated arms' true base-to-base transform as the follower's calibration file,
    so that connecting does not run the simulated hand-eye calibration."""
    from lerobot_daiss.control.calibration import BaseToBaseCalibration
    from lerobot_daiss.sim.scene import DaissScene

    BaseToBaseCalibration(
        fr3_T_panda=DaissScene().fr3_T_panda(),
        flange_T_camera={"probe": np.eye(4), "needle": np.eye(4)},
        n_views={"probe": 12, "needle": 12},
    ).save(directory / f"{robot_id}.json")


@contextlib.contextmanager
def _argv(args: list[str]):
    saved = sys.argv
    sys.argv = ["lerobot-rollout", *args]
    try:
        yield
    finally:
        sys.argv = saved


def nan_trial(seed: int, policy_path: Path) -> TrialOutcome:
    """One ``lerobot-rollout`` of ``policy_path`` on sim seed ``seed``, NaN from a frame in
    `ONSET_FRAMES` on."""
    import lerobot.scripts.lerobot_rollout as lerobot_rollout
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    onset = int(np.random.default_rng((seed, 4)).integers(*ONSET_FRAMES))
    outcome = TrialOutcome("policy_nan", seed, 1, 0, expected_log_lines=1)
    watches: list[RolloutWatch] = []
    nan: list[NaNAfter] = []
    build = lerobot_rollout.build_rollout_context

    def build_and_wrap(cfg, shutdown_event):
        ctx = build(cfg, shutdown_event)
        policy = ctx.policy.policy
        nan.append(NaNAfter(policy.select_action, onset))
        policy.select_action = nan[-1]
        robot = ctx.hardware.robot_wrapper.inner
        watches.append(RolloutWatch(robot, ctx.runtime.shutdown_event, onset + AFTER_FRAMES))
        return ctx

    with tempfile.TemporaryDirectory(prefix="daiss-fault-eval-") as tmp:
        _calibration_file(Path(tmp), "daiss")
        args = [
            f"--policy.path={policy_path}",
            "--policy.device=cpu",
            "--robot.type=daiss_follower",
            "--robot.backend=sim",
            f"--robot.sim.seed={seed}",
            f"--robot.calibration_dir={tmp}",
            "--strategy.type=daiss_base",
            "--fps=15",
            "--duration=300",
            "--play_sounds=false",
        ]
        lerobot_rollout.build_rollout_context = build_and_wrap
        root = logging.getLogger()
        saved = root.level, list(root.handlers)  # lerobot-rollout sets up its own logging
        try:
            with LogLines(FOLLOWER_LOGGER, REJECTED_LINE) as lines, _argv(args):
                lerobot_rollout.rollout()
        except (Exception, SystemExit) as exc:
            outcome.episode_kept = False
            outcome.note = f"lerobot-rollout raised {exc!r}"
        finally:
            lerobot_rollout.build_rollout_context = build
            root.setLevel(saved[0])
            root.handlers[:] = saved[1]
    outcome.log_lines = lines.count
    if not watches:
        return outcome
    _score(outcome, watches[0])
    return outcome


def _score(outcome: TrialOutcome, watch: RolloutWatch) -> None:
    """The onset is the first send of a NaN action; detection its rejection."""
    outcome.frames = len(watch.queued)
    rejected = np.diff([0, *watch.rejected])
    bad = np.flatnonzero(watch.bad_input)
    first = np.flatnonzero(rejected)
    outcome.episode_kept &= all(watch.complete) and bad.size > 0
    if not (bad.size and first.size):
        return
    onset, detect = int(bad[0]), int(first[0])
    outcome.detect_frames.append(detect - onset)
    for arm in features.ARMS:
        held = watch.queued[detect:]
        outcome.commands_after_detection += sum(
            not np.allclose(q[arm], held[0][arm], atol=1e-9) for q in held
        )
        outcome.max_motion_mm = max(
            outcome.max_motion_mm, motion_mm([m[arm] for m in watch.measured[detect:]])
        )
    outcome.note = f"NaN from frame {onset}; {int(rejected[onset:].sum())} actions rejected"
