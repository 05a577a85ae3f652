"""Registration of DAISS types with LeRobot's config registries.

Each module below registers a config class with a draccus ``register_subclass`` decorator
when imported. Adding a type to LeRobot is one line in `PLUGIN_TYPES`.
"""

from __future__ import annotations

import importlib
from typing import NamedTuple


class PluginType(NamedTuple):
    kind: str
    """LeRobot's config group: ``robot``, ``teleop``, ``env``, ``policy`` or ``strategy``
    (``lerobot-rollout --strategy.type``)."""
    name: str
    """The choice on the command line, e.g. ``--policy.type=phase_act``."""
    module: str
    """Module whose import registers the config class."""


PLUGIN_TYPES: tuple[PluginType, ...] = (
    PluginType("policy", "phase_act", "lerobot_daiss.policies.phase_act.configuration_phase_act"),
    PluginType("env", "daiss", "lerobot_daiss.envs.configuration_daiss"),
    PluginType("robot", "daiss_follower", "lerobot_daiss.robots.config_daiss_follower"),
    PluginType("teleop", "daiss_leader", "lerobot_daiss.teleoperators.config_daiss_leader"),
    PluginType("strategy", "daiss_base", "lerobot_daiss.rollout.config_daiss_rollout"),
    PluginType("strategy", "daiss_episodic", "lerobot_daiss.rollout.config_daiss_rollout"),
)


def register_all() -> tuple[PluginType, ...]:
    """Import every plugin module; returns the types. Errors propagate (no silent skip)."""
    for plugin in PLUGIN_TYPES:
        importlib.import_module(plugin.module)
    return PLUGIN_TYPES
