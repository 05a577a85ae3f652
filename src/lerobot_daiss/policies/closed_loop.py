"""A trained LeRobot policy driving `NeedleInsertionEnv` in this process, one frame at a time.

The pieces `lerobot-eval` puts together, for tools that need more than its report: the
policy and its pre/post-processors loaded from a ``pretrained_model`` directory (the
relative-action steps bound to the policy, as LeRobot's own factory does), and one frame's
env observation turned into the absolute tool targets the env takes. Used by
``daiss-dagger`` and the diagnosis and figure scripts under ``examples/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from lerobot.envs.utils import preprocess_observation


@dataclass
class ClosedLoopPolicy:
    """A policy with its processors; `act` maps an env observation to an action (14,)."""

    policy: Any
    pre: Any
    post: Any
    cameras: frozenset[str] = field(init=False)
    """The env camera names the policy reads (``observation.images.<name>``)."""

    def __post_init__(self) -> None:
        prefix = "observation.images."
        inputs = self.policy.config.input_features
        self.cameras = frozenset(k.removeprefix(prefix) for k in inputs if k.startswith(prefix))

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

    def reset(self) -> None:
        """At an episode's start: empties the action queue and the processors' state."""
        self.policy.reset()
        self.pre.reset()

    def act(self, obs: dict) -> np.ndarray:
        """The absolute tool targets (14,) for one env observation, converted as LeRobot's
        eval loop does (`lerobot.envs.utils.preprocess_observation`), the cameras the
        policy does not read left out."""
        pixels = {name: image for name, image in obs["pixels"].items() if name in self.cameras}
        with torch.inference_mode():
            batch = self.pre(
                preprocess_observation({"agent_pos": obs["agent_pos"], "pixels": pixels})
            )
            return self.post(self.policy.select_action(batch))[0].numpy()
