"""Settings of the follower's ``sim`` backend (``--robot.sim.*``); importing it does not import
MuJoCo."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_daiss.sim.config_simulation import SimulationConfig, check_seed


@dataclass
class SimFollowerConfig:
    """The embedded MuJoCo system and its episodes."""

    seed: int = 0
    """Seed of the first simulated episode; each new episode takes the next seed."""
    new_episode_after_pause_s: float = 0.5
    """A pause of the command stream at least this long (s) starts a new episode with the
    next seed. ``lerobot-record`` pauses while it saves an episode, so each recorded episode
    is one procedure on a fresh phantom. 0 disables it."""
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    """Rates, image sizes, the simulated command path (speed caps, workspace, collision
    cylinders) and the procedure monitor (``--robot.sim.simulation.*``)."""

    def __post_init__(self):
        check_seed(self.seed)
        if not self.new_episode_after_pause_s >= 0:
            raise ValueError(
                f"new_episode_after_pause_s must be ≥ 0 s, got {self.new_episode_after_pause_s}"
            )
