"""A trained LeRobot policy driving `NeedleInsertionEnv` in this process, one frame at a time.

The pieces `lerobot-eval` puts together, for tools that need more than its report: the
policy and its pre/post-processors loaded from a ``pretrained_model`` directory (the
relative-action steps bound to the policy, as LeRobot's own factory does), and one frame's
env observation turned into the absolute tool targets the env takes. Used by
``daiss-dagger`` and the diagnosis and figure scripts under ``examples/``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch


@dataclass
class ClosedLoopPolicy:
    """A policy with its processors; `act` maps an env observation to an action (14,)."""

    policy: Any
    pre: Any
    post: Any

    @classmethod
    def load(cls, path: str) -> ClosedLoopPolicy:
        """From a checkpoint's ``pretrained_model`` directory (no download: a local path)."""
        from lerobot.configs import PreTrainedConfig
        from lerobot.policies import get_policy_class, make_pre_post_processors
        from lerobot.processor import bind_relative_anchor

        import lerobot_robot_daiss  # noqa: F401  (registers the policy, env and gym id)

        config = PreTrainedConfig.from_pretrained(path)
        policy = get_policy_class(config.type).from_pretrained(path)
        policy.eval()
        pre, post = make_pre_post_processors(policy.config, pretrained_path=path)
        bind_relative_anchor(policy, pre)
        return cls(policy, pre, post)

    @property
    def input_keys(self) -> set[str]:
        return set(self.policy.config.input_features)

    def reset(self) -> None:
        """At an episode's start: empties the action queue and the processors' state."""
        self.policy.reset()
        self.pre.reset()

    def act(self, obs: dict) -> np.ndarray:
        """The absolute tool targets (14,) for one env observation."""
        with torch.inference_mode():
            batch = self.pre(policy_observation(obs, self.input_keys))
            return self.post(self.policy.select_action(batch))[0].numpy()


def policy_observation(obs: dict, keys: set[str]) -> dict[str, torch.Tensor]:
    """The env's observation as LeRobot's eval loop hands it to the pre-processor: the
    state, and the images among ``keys`` as float CHW in [0, 1]."""
    out = {"observation.state": torch.from_numpy(np.asarray(obs["agent_pos"])).float()}
    for name, image in obs["pixels"].items():
        key = f"observation.images.{name}"
        if key in keys:
            out[key] = torch.from_numpy(image).permute(2, 0, 1).float() / 255.0
    return out
