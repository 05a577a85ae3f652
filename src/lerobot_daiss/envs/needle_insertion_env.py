"""Gymnasium env of the simulated DAISS procedure, ``lerobot_daiss/NeedleInsertion-v0``.

Observations (LeRobot's ``pixels`` dict + ``agent_pos`` convention, so `lerobot-eval`
maps them to ``observation.images.<camera>`` and ``observation.state``):

* ``pixels``: ``ultrasound``, ``probe_wrist``, ``needle_wrist``, ``overhead``, each
  ``uint8 (H, W, 3)`` (the B-mode image is grey, repeated on three channels);
* ``agent_pos``: the ``observation.state`` vector of `lerobot_daiss.features`.

Action: the 14 tool-tip targets (``probe.*`` in the FR3 base frame, ``needle.*`` in the
Panda base frame; metres, scalar-first quaternions): an integer or floating array, or a list
or tuple of 14 real numbers (`control.action_validation.action_from_array`). A wrong shape
raises ValueError before anything runs. Any other dtype or element (strings, numeric ones
included; bools; None; objects; NaN/inf), or a quaternion too short to normalise, is
rejected: the step runs with the arms holding their last accepted targets,
``info["action_rejected"]`` says so, ``actions_rejected`` counts it and the log names the
problem (the first of each kind, then every `action_validation.LOG_EVERY`-th). A huge
finite position is clamped to the workspace box (``commands_clamped``), not rejected.

Success (``info["is_success"]``, the reward): the needle tip inside the lesion (ground
truth) and at rest there for ``REST_STEPS`` frames in a row (each frame's tip motion at most
``REST_MOTION``), the lesion visible in this frame's ultrasound image, and no arm collision
so far. The episode ends at its first success, so a needle passing through the lesion on
its way elsewhere is no success and the targeting error is that of the needle at rest.

``info["metrics"]``, on every reset and step: the episode so far, as flat floats, which
`lerobot-eval` stores per episode at its done step (``eval_info.json``, ``per_task[..]
["metrics"]["per_episode"][i]["metrics"]``). Times in s of simulated time, lengths in mm.

* ``targeting_error_mm``: needle tip to lesion centre now (ground truth);
* ``phase_reached``: the highest phase id so far (the tracker's, from observations only);
* ``phase_<name>_s`` (``phase_probe_positioning_s`` …): time in each phase, counted by the
  phase after each step, so they sum to the elapsed time;
* ``phase2_time_s``: the paper's Phase II time, from entering ANATOMICAL_SCANNING (first
  ultrasound contact) to entering NEEDLE_ALIGNMENT (target plane acquired); ``-1`` while
  NEEDLE_ALIGNMENT has not been reached;
* ``probe_overshoot_mm``: how far the probe tip travelled from where it was when the
  target plane was acquired (entering NEEDLE_ALIGNMENT), at most, over the rest of the
  episode (mm, phantom frame): a scan that runs on past the plane, as the paper saw at low
  scanning weights; ``-1`` while NEEDLE_ALIGNMENT has not been reached;
* ``target_in_view_fraction``: fraction of the NEEDLE_INSERTION steps with the lesion
  visible in the image (0 before insertion);
* ``commands_blocked``: control ticks (``--env.sim.control_rate_hz``) at which the
  collision gate held at least one arm; ``commands_clamped``: arm commands the workspace
  box saturated (each arm counted); ``actions_rejected``: actions refused (see Action);
  ``collisions``: policy steps that ended with the arms in contact;
* ``success``: 1 once ``is_success`` has been true at any step of the episode (sticky,
  as LeRobot scores an episode: ``any`` over its steps), else 0;
* ``failure_code``: a `FailureReason` if the episode ended now: 0 success, else 1 arm
  collision, else 2 timeout before NEEDLE_INSERTION, else 3 tip outside the lesion, else
  4 tip in the lesion but the lesion not visible.

At the episode's end ``info`` also has the older summary keys: ``targeting_error_mm``,
``phase_duration_s`` (by phase name), ``target_in_view_fraction``, ``collisions_blocked``
and ``arm_collisions`` (the same values as the metrics).

``blank_ultrasound`` blanks the B-mode image at its source (`DaissSimulation.
blank_ultrasound`): the policy, the phase tracker and the planner see zeros, so the phase
stays PROBE_POSITIONING and the plan stays at the pre-operative prior.
"""

from __future__ import annotations

import logging
from enum import IntEnum
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_daiss import features
from lerobot_daiss.control.action_validation import (
    RejectedAction,
    RejectionLog,
    action_from_array,
)
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig, check_seed
from lerobot_daiss.sim.simulation import HOLD_ACTION, DaissSimulation, Observation

logger = logging.getLogger(__name__)

REST_STEPS = 15
"""Frames (1 s at 15 Hz, the scripted clinician's final hold) the tip must rest in the lesion."""
REST_MOTION = 0.00015
"""Largest tip motion (m) between two frames that counts as at rest: the clinician's hand
tremor moves it ~0.05 mm a frame, an insertion at 3–8 mm/s 0.2–0.5 mm."""
NOT_REACHED = -1.0
"""``phase2_time_s`` of an episode that never reached NEEDLE_ALIGNMENT."""


class FailureReason(IntEnum):
    """Why an episode did not succeed (``info["metrics"]["failure_code"]``)."""

    SUCCESS = 0
    COLLISION = 1
    """The arms touched (and the episode had not succeeded before)."""
    TIMEOUT = 2
    """The episode ended before NEEDLE_INSERTION."""
    TIP_OUTSIDE_LESION = 3
    """Inserted, but the needle tip ended outside the lesion."""
    LESION_NOT_VISIBLE = 4
    """The tip ended in the lesion, but the final image did not show the lesion."""

    @classmethod
    def classify(
        cls, *, succeeded: bool, collided: bool, phase_reached: int, tip_in_lesion: bool
    ) -> FailureReason:
        """The reason, first match wins: success at any step so far, an arm collision, no
        NEEDLE_INSERTION, the tip (now) outside the lesion, else the lesion not visible."""
        if succeeded:
            return cls.SUCCESS
        if collided:
            return cls.COLLISION
        if phase_reached < Phase.NEEDLE_INSERTION:
            return cls.TIMEOUT
        if not tip_in_lesion:
            return cls.TIP_OUTSIDE_LESION
        return cls.LESION_NOT_VISIBLE

    def describe(self, phase_reached: int) -> str:
        """One line, e.g. ``timeout in phase 1 (ANATOMICAL_SCANNING)``."""
        if self is FailureReason.TIMEOUT:
            phase = Phase(int(phase_reached))
            return f"timeout in phase {int(phase)} ({phase.name})"
        return {
            FailureReason.SUCCESS: "success",
            FailureReason.COLLISION: "arm collision",
            FailureReason.TIP_OUTSIDE_LESION: "inserted, tip outside the lesion",
            FailureReason.LESION_NOT_VISIBLE: "tip in the lesion, lesion not visible at the end",
        }[self]


def phase_metric(phase: Phase) -> str:
    """Name of the metric holding the time (s) spent in ``phase``."""
    return f"phase_{phase.name.lower()}_s"


class NeedleInsertionEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        simulation: SimulationConfig | None = None,
        blank_ultrasound: bool = False,
        render_mode: str = "rgb_array",
    ):
        """``simulation``: rates, image sizes and episode length (its `episode_steps`
        truncates an episode); ``blank_ultrasound``: the B-mode image is zeros for the
        policy, the phase tracker and the planner alike (the image-ablation experiment)."""
        self.sim = DaissSimulation(simulation or SimulationConfig())
        self.sim.blank_ultrasound = bool(blank_ultrasound)
        self.episode_length = self.sim.config.episode_steps
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(self.sim.config.policy_rate_hz)}
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict(
                    {
                        name: spaces.Box(0, 255, shape, np.uint8)
                        for name, shape in self.sim.config.image_shapes().items()
                    }
                ),
                "agent_pos": spaces.Box(
                    -np.inf, np.inf, (len(features.state_names()),), np.float32
                ),
            }
        )
        self.action_space = spaces.Box(-np.inf, np.inf, (len(features.action_names()),), np.float32)
        self._last: Observation | None = None
        self._seed: int | None = None
        self._rejections = RejectionLog(logger, "NeedleInsertionEnv.step")

    @property
    def last_observation(self) -> Observation | None:
        """The simulation's latest frame (images, state, phase, plan, ultrasound
        features): what a scripted expert acts on."""
        return self._last

    # gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._seed = seed
        elif self._seed is None:
            self._seed = int(self.np_random.integers(0, 2**31))
        else:  # an unseeded reset continues the sequence deterministically
            self._seed = (self._seed + 1) % (2**31)
        self._last = self.sim.reset(self._seed)
        self._steps = 0
        self._phase_steps = np.zeros(len(Phase), dtype=int)
        self._phase_reached = Phase(self._last.phase)
        self._entered = {self._phase_reached: 0}
        """Step at which each phase reached so far was first observed."""
        self._insertion_steps = 0
        self._insertion_in_view = 0
        self._plane_probe: np.ndarray | None = None
        """Probe tip (phantom frame, m) when the target plane was acquired."""
        self._overshoot = NOT_REACHED
        self._rejected = 0
        self._succeeded = False
        self._tip = self._tip_position()
        self._rest_steps = 0
        return self._observation(self._last), self._info(self._last, done=False)

    def step(self, action):
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        accepted = self._apply(action)
        self._last = obs = self.sim.observe()
        self._steps += 1
        self._rejected += not accepted
        self._phase_steps[obs.phase] += 1
        if obs.phase > self._phase_reached:
            self._phase_reached = Phase(obs.phase)
            self._entered[self._phase_reached] = self._steps
        if obs.phase >= Phase.NEEDLE_ALIGNMENT:
            probe = self.sim.scene.tool_pose("probe", "phantom")[0]
            if self._plane_probe is None:
                self._plane_probe, self._overshoot = probe.copy(), 0.0
            travel = 1e3 * float(np.linalg.norm(probe - self._plane_probe))
            self._overshoot = max(self._overshoot, travel)
        if obs.phase == Phase.NEEDLE_INSERTION:
            self._insertion_steps += 1
            self._insertion_in_view += obs.ultrasound.target.visible
        tip = self._tip_position()
        resting = np.linalg.norm(tip - self._tip) <= REST_MOTION and self.sim.tip_in_target()
        self._rest_steps = self._rest_steps + 1 if resting else 0
        self._tip = tip
        success = self._is_success(obs)
        self._succeeded |= success
        truncated = self._steps >= self.episode_length
        terminated = success
        info = self._info(obs, done=terminated or truncated)
        info["action_rejected"] = not accepted
        return self._observation(obs), float(success), terminated, truncated, info

    def render(self):
        if self._last is None:
            return None
        return self._last.images["overhead"]

    def close(self):
        self.sim.scene.close()

    # helpers ----------------------------------------------------------------------------

    def _apply(self, action) -> bool:
        """Run one policy period toward ``action``; False if it is rejected (logged), the
        arms then holding their last accepted targets. A wrong shape raises ValueError
        before anything runs."""
        try:
            vector = action_from_array(action)
        except RejectedAction as exc:
            self._rejections.reject(exc)
            self.sim.apply_action(HOLD_ACTION)
            return False
        return self.sim.apply_action(vector)

    def _observation(self, obs: Observation) -> dict:
        return {"pixels": dict(obs.images), "agent_pos": obs.state}

    def _tip_position(self) -> np.ndarray:
        """Needle tip in the phantom frame (m, ground truth)."""
        return self.sim.scene.tool_pose("needle", "phantom")[0].copy()

    def _is_success(self, obs: Observation) -> bool:
        return bool(
            self._rest_steps >= REST_STEPS
            and obs.ultrasound.target.visible
            and self.sim.collisions == 0
        )

    def _metrics(self) -> dict[str, float]:
        dt = 1.0 / self.sim.config.policy_rate_hz
        scanning, aligned = Phase.ANATOMICAL_SCANNING, Phase.NEEDLE_ALIGNMENT
        return {
            "targeting_error_mm": 1e3 * self.sim.tip_to_target(),
            "phase_reached": float(self._phase_reached),
            **{phase_metric(p): float(self._phase_steps[p] * dt) for p in Phase},
            "phase2_time_s": (
                float((self._entered[aligned] - self._entered[scanning]) * dt)
                if aligned in self._entered
                else NOT_REACHED
            ),
            "probe_overshoot_mm": self._overshoot,
            "target_in_view_fraction": (
                self._insertion_in_view / self._insertion_steps if self._insertion_steps else 0.0
            ),
            "commands_blocked": float(self.sim.pipeline.gate.blocked_count),
            "commands_clamped": float(self.sim.pipeline.clamped_commands),
            "actions_rejected": float(self._rejected),
            "collisions": float(self.sim.collisions),
            "success": float(self._succeeded),
            "failure_code": float(
                FailureReason.classify(
                    succeeded=self._succeeded,
                    collided=self.sim.collisions > 0,
                    phase_reached=self._phase_reached,
                    tip_in_lesion=self.sim.tip_in_target(),
                )
            ),
        }

    def _info(self, obs: Observation, done: bool) -> dict:
        metrics = self._metrics()
        info = {"is_success": self._is_success(obs), "phase": int(obs.phase), "metrics": metrics}
        if done:
            info.update(
                targeting_error_mm=metrics["targeting_error_mm"],
                phase_duration_s={p.name: metrics[phase_metric(p)] for p in Phase},
                target_in_view_fraction=metrics["target_in_view_fraction"],
                collisions_blocked=int(self.sim.pipeline.gate.blocked_count),
                arm_collisions=int(self.sim.collisions),
            )
        return info
