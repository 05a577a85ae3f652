"""Pre- and post-processing pipelines of PhaseACT.

The pre-processor is LeRobot's default (rename, batch, device, normalize) with three steps
before normalization:

* LeRobot's ``RelativeActionsProcessorStep`` (with ``use_relative_actions``): in training,
  the action chunk's tool positions minus the measured ones of its first frame; at inference
  it keeps that frame's state as the chunk's anchor;
* `PhaseFromStateStep`: the raw phase id out of ``observation.state`` (by its name) into
  ``observation.phase``, since the normalized state no longer holds the integer id;
* `RawPositionsStep`: the raw measured tool-tip positions and plan points into
  ``observation.raw_positions``, from which the policy takes its motion history and the
  plan as seen from the probe.

The post-processor un-normalizes and, with relative actions, adds the anchor back with
LeRobot's ``AbsoluteActionsProcessorStep``: the Robot and the env receive absolute targets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    AbsoluteActionsProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RelativeActionsProcessorStep,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_daiss.features import PHASE_NAME, PLAN_NAMES

from .configuration_phase_act import PhaseACTConfig

OBS_PHASE = "observation.phase"
"""Batch key of the live phase id (int64, shape ``(B,)``), written by `PhaseFromStateStep`."""
OBS_RAW_POSITIONS = "observation.raw_positions"
"""Batch key of the raw ``RAW_POSITION_NAMES`` entries of the state (m; ``(B, 12)``): the
measured tool tips, each in its arm's base frame, then the plan's entry and target (FR3
base), written by `RawPositionsStep`."""
TOOL_POSITION_NAMES = tuple(f"{tool}.{axis}" for tool in ("probe", "needle") for axis in "xyz")
RAW_POSITION_NAMES = (*TOOL_POSITION_NAMES, *PLAN_NAMES)


@ProcessorStepRegistry.register(name="phase_act_phase_from_state")
@dataclass
class PhaseFromStateStep(ObservationProcessorStep):
    """Copy ``observation.state[..., phase_index]`` (rounded, int64) into ``observation.phase``."""

    phase_index: int

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        state = observation[OBS_STATE]
        observation[OBS_PHASE] = state[..., self.phase_index].round().long()
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"phase_index": self.phase_index}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


@ProcessorStepRegistry.register(name="phase_act_raw_positions")
@dataclass
class RawPositionsStep(ObservationProcessorStep):
    """Copy the raw ``observation.state`` entries ``state_indices`` into
    ``observation.raw_positions``."""

    state_indices: list[int]

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        state = observation[OBS_STATE]
        observation[OBS_RAW_POSITIONS] = state[..., self.state_indices].clone()
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"state_indices": list(self.state_indices)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def _with_relative_action_stats(
    config: PhaseACTConfig, dataset_stats: dict[str, dict[str, Any]] | None
) -> dict[str, dict[str, Any]] | None:
    """The dataset statistics with the action's replaced by the relative actions' ones."""
    if dataset_stats is None or not config.use_relative_actions:
        return dataset_stats
    if config.relative_action_stats is None:
        raise ValueError(
            "use_relative_actions needs the relative actions' statistics: build the policy with "
            "the dataset's metadata first (lerobot.policies.make_policy does), which sets "
            "config.relative_action_stats"
        )
    stats = dict(dataset_stats)
    stats[ACTION] = {k: torch.tensor(v) for k, v in config.relative_action_stats.items()}
    return stats


def make_phase_act_pre_post_processors(
    config: PhaseACTConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Pipelines for PhaseACT (found by LeRobot by name from the ``processor_*`` module)."""
    steps = make_default_policy_processor_steps(
        config, _with_relative_action_stats(config, dataset_stats)
    )
    relative = RelativeActionsProcessorStep(
        enabled=config.use_relative_actions,
        exclude_joints=list(config.relative_exclude_joints),
        action_names=list(config.action_names),
    )
    phase = PhaseFromStateStep(phase_index=config.state_names.index(PHASE_NAME))
    raw = RawPositionsStep([config.state_names.index(n) for n in RAW_POSITION_NAMES])
    return make_policy_processor_pipelines(
        input_steps=[
            steps.rename_observations,
            steps.add_batch_dim,
            relative,
            steps.to_device,
            phase,
            raw,
            steps.normalize,
        ],
        output_steps=[
            steps.unnormalize,
            AbsoluteActionsProcessorStep(
                enabled=config.use_relative_actions, relative_step=relative
            ),
            steps.to_cpu,
        ],
    )
