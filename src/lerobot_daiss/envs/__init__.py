"""The gymnasium env (registered here as ``lerobot_daiss/NeedleInsertion-v0``) and its
LeRobot config ``daiss`` (in `configuration_daiss`, imported by the plugin registry)."""

import gymnasium as gym

from lerobot_daiss.sim.config_simulation import SimulationConfig

ENV_ID = "lerobot_daiss/NeedleInsertion-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="lerobot_daiss.envs.needle_insertion_env:NeedleInsertionEnv",
        max_episode_steps=SimulationConfig().episode_steps,
    )
