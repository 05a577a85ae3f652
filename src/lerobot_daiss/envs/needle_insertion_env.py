"""Gymnasium env of the simulated DAISS procedure, ``lerobot_daiss/NeedleInsertion-v0``.

Observations (LeRobot's ``pixels`` dict + ``agent_pos`` convention, so `lerobot-eval`
maps them to ``observation.images.<camera>`` and ``observation.state``):

* ``pixels``: ``ultrasound``, ``probe_wrist``, ``needle_wrist``, ``overhead``, each
  ``uint8 (H, W, 3)`` (the B-mode image is grey, repeated on three channels);
* ``agent_pos``: the ``observation.state`` vector of `lerobot_daiss.features`.

Action: the 14 tool-tip targets (``probe.*`` in the FR3 base frame, ``needle.*`` in the
Panda base frame; metres, scalar-first quaternions). A wrong action shape raises
ValueError; an action with NaN/inf or a zero quaternion is rejected and the arms hold
their last accepted targets (``info["action_rejected"]``).

``info``: ``is_success``, ``phase``; at the episode's end also ``targeting_error_mm``,
``phase_duration_s`` (per phase name), ``target_in_view_fraction`` (during insertion),
``collisions_blocked`` and ``arm_collisions``. Success: the needle tip inside the lesion,
the lesion visible in the ultrasound image then, and no arm collision.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_daiss import features
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig, check_seed
from lerobot_daiss.sim.simulation import DaissSimulation, Observation


class NeedleInsertionEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        simulation: SimulationConfig | None = None,
        blank_ultrasound: bool = False,
        render_mode: str = "rgb_array",
    ):
        """``simulation``: rates, image sizes and episode length (its `episode_steps`
        truncates an episode); ``blank_ultrasound`` zeroes the ultrasound image the policy
        sees (the image-ablation experiment; the phase tracker and planner still see the
        real image)."""
        self.sim = DaissSimulation(simulation or SimulationConfig())
        self.episode_length = self.sim.config.episode_steps
        self.blank_ultrasound = bool(blank_ultrasound)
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
        self._insertion_steps = 0
        self._insertion_in_view = 0
        return self._observation(self._last), self._info(self._last, done=False)

    def step(self, action):
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        accepted = self.sim.apply_action(action)
        self._last = obs = self.sim.observe()
        self._steps += 1
        self._phase_steps[obs.phase] += 1
        if obs.phase == Phase.NEEDLE_INSERTION:
            self._insertion_steps += 1
            self._insertion_in_view += obs.ultrasound.target.visible
        success = self._is_success(obs)
        truncated = self._steps >= self.episode_length
        terminated = success and self._inserted_and_still(obs)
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

    def _observation(self, obs: Observation) -> dict:
        pixels = dict(obs.images)
        if self.blank_ultrasound:
            pixels["ultrasound"] = np.zeros_like(pixels["ultrasound"])
        return {"pixels": pixels, "agent_pos": obs.state}

    def _is_success(self, obs: Observation) -> bool:
        return bool(
            self.sim.tip_in_target() and obs.ultrasound.target.visible and self.sim.collisions == 0
        )

    def _inserted_and_still(self, obs: Observation) -> bool:
        """The episode ends early once the insertion phase has settled in the target."""
        return obs.phase == Phase.NEEDLE_INSERTION and self.sim.pipeline.needle_queue.settled

    def _info(self, obs: Observation, done: bool) -> dict:
        info = {"is_success": self._is_success(obs), "phase": int(obs.phase)}
        if done:
            dt = 1.0 / self.sim.config.policy_rate_hz
            info.update(
                targeting_error_mm=1e3 * self.sim.tip_to_target(),
                phase_duration_s={p.name: float(self._phase_steps[p] * dt) for p in Phase},
                target_in_view_fraction=(
                    self._insertion_in_view / self._insertion_steps
                    if self._insertion_steps
                    else 0.0
                ),
                collisions_blocked=int(self.sim.pipeline.gate.blocked_count),
                arm_collisions=int(self.sim.collisions),
            )
        return info
