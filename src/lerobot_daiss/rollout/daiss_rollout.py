"""The DAISS rollout strategies: LeRobot's base and episodic loops on the DAISS features."""

from __future__ import annotations

import logging

from lerobot.rollout import HardwareContext, RolloutContext
from lerobot.rollout.strategies import BaseStrategy, EpisodicStrategy
from lerobot.utils.constants import ACTION

from lerobot_daiss import features
from lerobot_daiss.rollout.config_daiss_rollout import daiss_dataset_features

logger = logging.getLogger(__name__)


def restore_daiss_features(ctx: RolloutContext) -> None:
    """Put the DAISS ``observation.state`` and ``action`` features back into the rollout
    context, in place: the inference engine and the recorder hold these very objects.

    Raises ValueError if the robot does not declare the DAISS features (these strategies
    drive a ``daiss_follower``).
    """
    robot = ctx.hardware.robot_wrapper
    state = [k for k, v in robot.observation_features.items() if v is float]
    actions = list(robot.action_features)
    if state != features.state_names() or actions != features.action_names():
        raise ValueError(
            "the daiss_* rollout strategies drive --robot.type=daiss_follower; robot "
            f"{robot.robot_type!r} declares state {state} and actions {actions}"
        )
    ctx.data.dataset_features.update(daiss_dataset_features())
    ctx.data.ordered_action_keys[:] = ctx.data.dataset_features[ACTION]["names"]


class DaissRolloutMixin:
    """What the DAISS strategies change in LeRobot's: the features, and no homing move."""

    def setup(self, ctx: RolloutContext) -> None:
        restore_daiss_features(ctx)
        super().setup(ctx)

    @staticmethod
    def return_to_initial_position(hw: HardwareContext, duration_s: float = 3.0, fps: int = 50):
        """The arms stay where they are: LeRobot's return move interpolates joint targets
        in a straight line, which for an inserted needle would drag it through the tissue.
        Withdraw the needle by teleoperation (or a policy) first. Returns False (no move)."""
        logger.info(
            "DAISS: no return-to-initial-position; the arms hold their last safe targets "
            "(withdraw the needle under control before moving the arms)"
        )
        return False


class DaissBaseStrategy(DaissRolloutMixin, BaseStrategy):
    """``--strategy.type=daiss_base``: autonomous rollout, nothing recorded."""


class DaissEpisodicStrategy(DaissRolloutMixin, EpisodicStrategy):
    """``--strategy.type=daiss_episodic``: each procedure recorded as a dataset episode."""
