"""Does a checkpoint fit what feeds it? Its input features against a source's (env or robot).

A checkpoint trained with another camera set, another image size or another state layout
would otherwise fail deep inside a convolution, or worse, run on misread state dims. The
check runs before the first rollout (`daiss-eval`) and on a policy's first batch
(`PhaseACTPolicy.select_action`), and names every mismatch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import OBS_STATE


class FeatureMismatchError(ValueError):
    """A checkpoint's inputs are not what the env or robot provides."""


def input_mismatches(
    required: Mapping[str, PolicyFeature],
    provided: Mapping[str, tuple[int, ...]],
    required_state_names: Sequence[str] | None = None,
    provided_state_names: Sequence[str] | None = None,
) -> list[str]:
    """Every way ``provided`` (feature key → shape) fails the checkpoint's ``required`` input
    features: a missing key (a camera it was trained with), another shape (image size, state
    dims), and, when both name the state dims, the first differing names. Extra provided
    features are fine (a policy reads what it was trained on)."""
    problems = []
    for key, feature in required.items():
        if key not in provided:
            kind = "camera" if feature.type is FeatureType.VISUAL else "input"
            problems.append(f"{kind} {key!r} is missing (provided: {sorted(provided)})")
        elif tuple(provided[key]) != tuple(feature.shape):
            problems.append(
                f"{key!r} has shape {tuple(provided[key])}, the checkpoint was trained on "
                f"{tuple(feature.shape)}"
            )
    if required_state_names is not None and provided_state_names is not None:
        required_names, provided_names = list(required_state_names), list(provided_state_names)
        if required_names != provided_names:
            differing = [
                f"[{i}] {a!r} vs {b!r}"
                for i, (a, b) in enumerate(zip(required_names, provided_names, strict=False))
                if a != b
            ][:5]
            problem = (
                f"{OBS_STATE} layout differs: checkpoint {len(required_names)} names, "
                f"provided {len(provided_names)}"
            )
            if differing:
                problem += f"; first differences (checkpoint vs provided): {', '.join(differing)}"
            problems.append(problem)
    return problems


def check_inputs(
    required: Mapping[str, PolicyFeature],
    provided: Mapping[str, tuple[int, ...]],
    required_state_names: Sequence[str] | None = None,
    provided_state_names: Sequence[str] | None = None,
    source: str = "the env",
) -> None:
    """Raise `FeatureMismatchError` listing `input_mismatches`, if any."""
    problems = input_mismatches(required, provided, required_state_names, provided_state_names)
    if problems:
        raise FeatureMismatchError(
            f"the checkpoint does not fit {source}: "
            + "; ".join(problems)
            + ". Use a checkpoint trained on the same cameras and state layout, or retrain "
            "(PhaseACT: --policy.external_cameras names the external cameras it reads)."
        )
