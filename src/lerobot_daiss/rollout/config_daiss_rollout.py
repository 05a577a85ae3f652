"""``lerobot-rollout --strategy.type=daiss_base | daiss_episodic`` for the DAISS follower.

LeRobot 0.7.1's rollout context keeps, for any robot other than its own ``SimRobot``, only
the float features whose names end in ``.pos`` or ``.vel`` (joint-space robots). DAISS
commands Cartesian tool-tip targets (``probe.x`` … ``needle.qz``) and observes poses, the
phase and the plan, so with ``--strategy.type=base`` the policy would see the 14 joint
positions instead of its 35-value ``observation.state`` and no action would reach the arms.
Renaming the features would break the contract the datasets and checkpoints share, and
LeRobot's context builder has no hook; a strategy is LeRobot's documented extension point
(``lerobot_strategy_*`` discovery, here through this package's plugin registry). These two
are LeRobot's ``base`` and ``episodic`` strategies, unchanged but for restoring the DAISS
``observation.state`` and ``action`` features (`features.state_names`,
`features.action_names`) before the policy engine starts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from lerobot.rollout.configs import (
    BaseStrategyConfig,
    EpisodicStrategyConfig,
    RolloutStrategyConfig,
)
from lerobot.utils.constants import ACTION, OBS_STATE, OBS_STR
from lerobot.utils.feature_utils import hw_to_dataset_features

from lerobot_daiss import features


def daiss_dataset_features() -> dict[str, dict]:
    """The ``observation.state`` and ``action`` dataset features of the DAISS contract."""
    state = hw_to_dataset_features(dict.fromkeys(features.state_names(), float), OBS_STR)
    action = hw_to_dataset_features(dict.fromkeys(features.action_names(), float), ACTION)
    return {OBS_STATE: state[OBS_STATE], ACTION: action[ACTION]}


@RolloutStrategyConfig.register_subclass("daiss_base")
@dataclass
class DaissBaseStrategyConfig(BaseStrategyConfig):
    """LeRobot's ``base`` strategy (autonomous, no recording) with the DAISS features."""


@RolloutStrategyConfig.register_subclass("daiss_episodic")
@dataclass
class DaissEpisodicStrategyConfig(EpisodicStrategyConfig):
    """LeRobot's ``episodic`` strategy (one dataset episode per procedure) with the DAISS
    features in the recorded dataset.

    Between episodes the arms hold where they are (``reset_to_initial_position`` is off:
    LeRobot's return move is in joint space, which the Cartesian follower does not take).
    In simulation the strategy's "Recording episode *i*" line starts procedure *i* on seed
    ``robot.sim.seed + i`` (`lerobot_daiss.robots.sim_follower_backend`, "Episodes").
    """

    supports_interactive: ClassVar[bool] = False
    reset_to_initial_position: bool = False

    def extra_dataset_features(self) -> dict[str, dict]:
        return {**super().extra_dataset_features(), **daiss_dataset_features()}
