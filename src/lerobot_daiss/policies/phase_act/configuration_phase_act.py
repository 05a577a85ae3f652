"""Configuration of PhaseACT, the phase-aware action-chunking policy of DAISS."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_daiss.clinician.scripted_clinician import nominal_fr3_T_panda
from lerobot_daiss.features import PHASE_NAME, action_names, image_feature_key, state_names
from lerobot_daiss.phases import N_PHASES, Phase

PLAN_PREFIX = "plan."
PROBE_PREFIX = "probe."
NEEDLE_PREFIX = "needle."
BACKBONES = ("small_cnn", "resnet18", "resnet34")


def _flat_names(names: Any) -> list[str] | None:
    """Feature names as a flat list (LeRobot stores either a list or ``{group: [names]}``)."""
    if names is None:
        return None
    if isinstance(names, dict):
        return [str(n) for group in names.values() for n in group]
    return [str(n) for n in names]


@PreTrainedConfig.register_subclass("phase_act")
@dataclass
class PhaseACTConfig(PreTrainedConfig):
    """PhaseACT: ACT with a phase embedding, a dynamic (per-phase) mask loss and dual heads.

    Inputs: ``observation.state`` (its ``phase`` entry is the live phase id, its ``plan.*``
    entries the plan, the rest the proprioception), the ultrasound image (``ultrasound_key``,
    one channel of it), the tool-tip motion over the last ``history_offsets`` frames and the
    external cameras named in ``external_cameras`` (none by default), which share one image
    encoder. Image features of the dataset that are not named are dropped from the inputs.
    Output: ``action``; the probe head predicts the ``probe.*`` dims and the needle head the
    ``needle.*`` dims, wherever those names sit in ``action_names``.

    With ``use_relative_actions`` (default) the chunk's tool positions are predicted relative
    to the measured tool-tip positions of the chunk's first frame, by LeRobot's own
    ``RelativeActionsProcessorStep`` / ``AbsoluteActionsProcessorStep`` pair in the pre- and
    post-processor: the Robot and the env still receive absolute targets. Orientations
    (``relative_exclude_joints``) stay absolute. The relative actions have their own
    normalisation statistics (``relative_action_stats``), computed from the training dataset
    when the policy is built and saved with the config.

    Feature names default to the DAISS contract (``lerobot_daiss.features``) and are replaced
    by the dataset's own names when LeRobot's ``make_policy`` calls
    ``set_dataset_feature_metadata``; they are saved with the config, so a policy loaded for
    ``lerobot-eval`` (no dataset) reads the same entries.

    Defaults are sized for CPU training: small from-scratch CNN encoders, ``dim_model=128``,
    two encoder layers and one decoder layer. ``vision_backbone`` may instead name a
    torchvision ResNet, randomly initialised; pretrained weights are only ever read from the
    local files ``pretrained_backbone_path`` / ``pretrained_ultrasound_backbone_path``
    (a ``state_dict`` saved with ``torch.save``), never downloaded.

    ``phase_loss_weights`` holds one weight per phase (ids as in ``lerobot_daiss.phases``):
    each step of an action chunk is weighted by the weight of the phase of *that step's*
    frame. The paper weights the interactive phases (scanning, insertion) higher.
    """

    # Input / output structure.
    n_obs_steps: int = 1
    chunk_size: int = 20
    n_action_steps: int = 10

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Feature names (see the class docstring).
    action_names: list[str] = field(default_factory=action_names)
    state_names: list[str] = field(default_factory=state_names)
    ultrasound_key: str = image_feature_key("ultrasound")
    ultrasound_channel: int = 0
    ultrasound_downsample: int = 2
    """Average-pool the ultrasound image by this factor before its encoder: 128 × 128 px
    (40 × 60 mm) become 64 × 64 px of 0.63 × 0.94 mm."""
    external_cameras: list[str] = field(default_factory=list)
    """Image feature keys of the external cameras to use, e.g.
    ``["observation.images.overhead"]``; empty: ultrasound, state and plan only."""
    fr3_T_panda: list[list[float]] = field(default_factory=lambda: nominal_fr3_T_panda().tolist())
    """The needle arm's base in the probe arm's base (4 × 4, m; the base-to-base
    calibration; the simulated work cell's by default): the plan (FR3 base) is also given to
    the policy as seen from the needle tip, in the needle arm's base frame."""
    history_offsets: list[int] = field(default_factory=lambda: [5, 15])
    """Frames back at which the tool-tip motion is taken (current minus past position, per
    frame); empty: no motion history."""

    # Action representation.
    use_relative_actions: bool = True
    relative_exclude_joints: list[str] = field(default_factory=lambda: ["qw", "qx", "qy", "qz"])
    """Action names containing any of these stay absolute (LeRobot's matching rule)."""
    relative_action_stats: dict[str, list[float]] | None = None
    """``mean``/``std``/``min``/``max`` of the relative actions (set from the dataset)."""

    # Encoders.
    vision_backbone: str = "small_cnn"
    cnn_channels: list[int] = field(default_factory=lambda: [32, 64, 128])
    """Channels of the small CNN's stride-2 stages: three stages make an 8 × 8 token grid of a
    64 × 64 px image (one token per 5 × 7.5 mm of the ultrasound image)."""
    pretrained_backbone_path: str | None = None
    pretrained_ultrasound_backbone_path: str | None = None

    # Transformer.
    dim_model: int = 128
    n_heads: int = 4
    dim_feedforward: int = 256
    feedforward_activation: str = "relu"
    n_encoder_layers: int = 2
    n_decoder_layers: int = 1
    pre_norm: bool = False
    dropout: float = 0.1

    # Conditional VAE, as in ACT.
    use_vae: bool = True
    latent_dim: int = 32
    n_vae_encoder_layers: int = 2
    kl_weight: float = 10.0

    # Phase awareness.
    phase_loss_weights: list[float] = field(default_factory=lambda: [1.0, 2.0, 1.0, 2.0])
    use_phase_head: bool = False
    phase_head_loss_weight: float = 0.1

    # Inference.
    temporal_ensemble_coeff: float | None = None

    # Training preset.
    optimizer_lr: float = 3e-4
    optimizer_weight_decay: float = 1e-4
    optimizer_lr_backbone: float = 3e-4

    def __post_init__(self):
        super().__post_init__()
        if len(self.phase_loss_weights) != N_PHASES:
            raise ValueError(
                f"phase_loss_weights needs one weight per phase ({N_PHASES}: "
                f"{', '.join(p.name for p in Phase)}), got {len(self.phase_loss_weights)}: "
                f"{self.phase_loss_weights}"
            )
        weights = self.phase_loss_weights
        if not all(math.isfinite(w) and w >= 0 for w in weights) or not any(weights):
            raise ValueError(f"phase_loss_weights must be finite, >= 0, not all 0; got {weights}")
        if self.vision_backbone not in BACKBONES:
            raise ValueError(
                f"vision_backbone must be one of {BACKBONES}, got {self.vision_backbone!r}"
            )
        if self.vision_backbone == "small_cnn" and (
            not self.cnn_channels or any(c <= 0 or c % 8 for c in self.cnn_channels)
        ):
            raise ValueError(
                f"cnn_channels must be multiples of 8 (GroupNorm), got {self.cnn_channels}"
            )
        if self.dim_model % self.n_heads or self.dim_model % 4:
            raise ValueError(
                f"dim_model ({self.dim_model}) must be divisible by 4 and n_heads ({self.n_heads})"
            )
        if int(self.ultrasound_downsample) < 1:
            raise ValueError(
                f"ultrasound_downsample must be >= 1, got {self.ultrasound_downsample}"
            )
        if self.n_action_steps > self.chunk_size:
            raise ValueError(
                f"n_action_steps ({self.n_action_steps}) exceeds chunk_size ({self.chunk_size})"
            )
        if self.temporal_ensemble_coeff is not None and self.n_action_steps > 1:
            raise ValueError(
                "temporal ensembling queries the policy every step: set n_action_steps=1"
            )
        if self.temporal_ensemble_coeff is not None and self.use_relative_actions:
            raise ValueError(
                "temporal ensembling averages chunks anchored at different states, which relative "
                "actions cannot be: set use_relative_actions=false to ensemble"
            )
        transform = np.asarray(self.fr3_T_panda, dtype=float)
        if transform.shape != (4, 4) or not np.allclose(
            transform[:3, :3] @ transform[:3, :3].T, np.eye(3), atol=1e-6
        ):
            raise ValueError(f"fr3_T_panda must be a 4x4 rigid transform, got {self.fr3_T_panda}")
        if any(int(k) < 1 for k in self.history_offsets):
            raise ValueError(f"history_offsets must be >= 1 frame, got {self.history_offsets}")
        if self.n_obs_steps != 1:
            raise ValueError(
                f"PhaseACT uses the current observation only; got n_obs_steps={self.n_obs_steps}"
            )

    def set_dataset_feature_metadata(self, dataset_features: dict[str, Any]) -> None:
        """Take the action and state names from the dataset (called by ``make_policy``)."""
        for attr, key in (("action_names", ACTION), ("state_names", OBS_STATE)):
            names = _flat_names(dataset_features.get(key, {}).get("names"))
            if names is not None:
                setattr(self, attr, names)

    def validate_features(self) -> None:
        """Check the names against the features; a missing ``phase`` is an error here."""
        if PHASE_NAME not in self.state_names:
            raise ValueError(
                f"PhaseACT reads the live phase from the {OBS_STATE} entry named {PHASE_NAME!r}, "
                f"which is missing from the state names {self.state_names}"
            )
        if not any(n.startswith(PLAN_PREFIX) for n in self.state_names):
            raise ValueError(
                f"PhaseACT is conditioned on the plan: no '{PLAN_PREFIX}*' state names"
            )
        state = self.robot_state_feature
        if state is None:
            raise ValueError(f"PhaseACT needs '{OBS_STATE}' among the input features")
        if state.shape[0] != len(self.state_names):
            raise ValueError(
                f"{OBS_STATE} has {state.shape[0]} dims but {len(self.state_names)} names"
            )
        action = self.action_feature
        if action is None:
            raise ValueError(f"PhaseACT needs '{ACTION}' among the output features")
        if action.shape[0] != len(self.action_names):
            raise ValueError(
                f"{ACTION} has {action.shape[0]} dims but {len(self.action_names)} names"
            )
        other = [n for n in self.action_names if not n.startswith((PROBE_PREFIX, NEEDLE_PREFIX))]
        if other or not all(
            any(n.startswith(p) for n in self.action_names) for p in (PROBE_PREFIX, NEEDLE_PREFIX)
        ):
            raise ValueError(
                "the dual heads split the action into 'probe.*' and 'needle.*' dims; both must be "
                f"present and nothing else, got {self.action_names}"
            )
        if self.ultrasound_key not in self.image_features:
            raise ValueError(
                f"PhaseACT needs the ultrasound image {self.ultrasound_key!r}; image features are "
                f"{list(self.image_features)}"
            )
        unknown = [k for k in self.external_cameras if k not in self.image_features]
        if unknown or self.ultrasound_key in self.external_cameras:
            raise ValueError(
                f"external_cameras {self.external_cameras} must name image features other than "
                f"the ultrasound; available: {[k for k in self.image_features]}"
            )
        # The images not used are no input: their frames are neither normalised nor checked.
        self.input_features = {
            k: f
            for k, f in self.input_features.items()
            if f.type is not FeatureType.VISUAL or k in (self.ultrasound_key, *self.camera_keys)
        }
        shapes = {tuple(self.image_features[k].shape) for k in self.camera_keys}
        if len(shapes) > 1:
            raise ValueError(f"the cameras sharing one encoder must share a shape, got {shapes}")
        if self.use_relative_actions:
            self._validate_relative_layout()

    def _validate_relative_layout(self) -> None:
        """LeRobot's relative step subtracts ``state[i]`` from ``action[i]``: the state must
        begin with the action's names, in the action's order."""
        head = self.state_names[: len(self.action_names)]
        if head != self.action_names:
            raise ValueError(
                "use_relative_actions needs observation.state to begin with the action names in "
                f"action order (the measured tool poses); state begins {head}, action is "
                f"{self.action_names}. Record with the DAISS feature contract or set "
                "use_relative_actions=false"
            )

    @property
    def camera_keys(self) -> list[str]:
        """The external cameras used (``external_cameras``), sharing one encoder."""
        return list(self.external_cameras)

    @property
    def read_features(self) -> dict:
        """The input features the policy reads (state, ultrasound, the external cameras it
        uses): what an env or robot must provide, whatever else the dataset held."""
        keys = {OBS_STATE, self.ultrasound_key, *self.external_cameras}
        return {k: f for k, f in self.input_features.items() if k in keys}

    @property
    def action_feature_names(self) -> list[str]:
        """The action names under the attribute LeRobot's relative-action wiring reads and
        ``make_policy`` writes."""
        return self.action_names

    @action_feature_names.setter
    def action_feature_names(self, names: list[str]) -> None:
        self.action_names = list(names)

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None
