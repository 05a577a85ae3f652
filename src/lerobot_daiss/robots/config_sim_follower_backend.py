"""Settings of the follower's ``sim`` backend (``--robot.sim.*``); importing it does not import
MuJoCo."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_daiss.sim.config_simulation import SimulationConfig, check_seed


@dataclass
class SimFollowerConfig:
    """The embedded MuJoCo system and its episodes."""

    seed: int = 0
    """Seed of episode 0; episode *i* (dataset episode *i* under ``lerobot-record``) takes
    ``seed + i`` (`sim_follower_backend`, "Episodes")."""
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    """Rates, image sizes, the simulated command path (speed caps, workspace, collision
    cylinders) and the procedure monitor (``--robot.sim.simulation.*``)."""

    def __post_init__(self):
        check_seed(self.seed)
