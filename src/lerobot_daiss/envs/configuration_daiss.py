"""LeRobot env config ``daiss`` (``--env.type=daiss``) for the simulated procedure."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_daiss import features
from lerobot_daiss.sim.config_simulation import SimulationConfig

GYM_NAMESPACE = "lerobot_daiss"
TASK = "NeedleInsertion-v0"


@EnvConfig.register_subclass("daiss")
@dataclass
class DaissEnvConfig(EnvConfig):
    """``lerobot-eval --env.type=daiss``: the simulated procedure at 15 Hz.

    ``--env.sim.*`` sets the simulation (image sizes, ``episode_s``: 45 s by default).
    Every step reports ``info["metrics"]`` (targeting error, phases, Phase II time, safety
    counters, success, failure code; see `needle_insertion_env`), which `lerobot-eval`
    stores per episode in ``eval_info.json`` and ``daiss-eval`` summarises.
    """

    task: str | None = TASK
    fps: int = 15
    sim: SimulationConfig = field(default_factory=SimulationConfig)
    blank_ultrasound: bool = False
    """Blank the B-mode image at its source (ablation): the policy, the phase tracker and
    the planner all see zeros, so the phase stays PROBE_POSITIONING and the plan at the
    pre-operative prior."""
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        if self.fps != self.sim.policy_rate_hz:
            raise ValueError(
                f"fps ({self.fps}) must equal the simulation's policy rate "
                f"({self.sim.policy_rate_hz} Hz, --env.sim.policy_rate_hz)"
            )
        shapes = self.sim.image_shapes()
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(features.action_names()),)),
            "agent_pos": PolicyFeature(
                type=FeatureType.STATE, shape=(len(features.state_names()),)
            ),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE}
        for camera in features.IMAGE_KEYS:
            key = f"pixels/{camera}"
            self.features[key] = PolicyFeature(type=FeatureType.VISUAL, shape=shapes[camera])
            self.features_map[key] = features.image_feature_key(camera)

    @property
    def package_name(self) -> str:
        return "lerobot_daiss.envs"

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "simulation": self.sim,
            "blank_ultrasound": self.blank_ultrasound,
            "max_episode_steps": self.sim.episode_steps,
        }

    @property
    def episode_length(self) -> int:
        """Longest episode in policy steps (``--env.sim.episode_s`` × fps)."""
        return self.sim.episode_steps
