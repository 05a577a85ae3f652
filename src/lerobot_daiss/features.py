"""The feature names shared by the Robot, the gym env, the dataset and the policy.

One definition, in one order (docs/architecture.md, "Feature contract"):

* action (14): the target tool-tip pose of each arm, ``probe.*`` then ``needle.*``, each
  ``x y z`` (metres) and ``qw qx qy qz`` (scalar-first unit quaternion), in that arm's
  base frame.
* ``observation.state``: the measured tool-tip poses under the same 14 names, then the
  joint positions (radians) of the probe arm (FR3) and the needle arm (Panda), then
  ``phase`` (the phase id as a float), then the plan: the planned needle entry point and
  target point, both in the FR3 base frame (metres).
* images: ultrasound, the two wrist cameras and the overhead camera.
"""

from __future__ import annotations

import numpy as np

ARMS = ("probe", "needle")
"""Tool prefixes, in action order: the probe on the FR3, the needle on the Panda."""

ARM_JOINT_PREFIX = {"probe": "probe_arm", "needle": "needle_arm"}
N_JOINTS = 7
POSE_FIELDS = ("x", "y", "z", "qw", "qx", "qy", "qz")
PLAN_NAMES = (
    "plan.entry.x",
    "plan.entry.y",
    "plan.entry.z",
    "plan.target.x",
    "plan.target.y",
    "plan.target.z",
)
PHASE_NAME = "phase"

IMAGE_KEYS = ("ultrasound", "probe_wrist", "needle_wrist", "overhead")
"""Camera names; the dataset key of each is ``observation.images.<name>``."""


def pose_names(arm: str) -> list[str]:
    """``<arm>.x … <arm>.qz`` for one arm."""
    if arm not in ARMS:
        raise ValueError(f"unknown arm {arm!r}; expected one of {ARMS}")
    return [f"{arm}.{f}" for f in POSE_FIELDS]


def action_names() -> list[str]:
    """The 14 action names: both arms' target tool-tip poses."""
    return [n for arm in ARMS for n in pose_names(arm)]


def joint_names(arm: str) -> list[str]:
    """``probe_arm.joint_1.pos`` … for the arm holding ``arm``'s tool."""
    prefix = ARM_JOINT_PREFIX[arm]
    return [f"{prefix}.joint_{i}.pos" for i in range(1, N_JOINTS + 1)]


def state_names() -> list[str]:
    """The ``observation.state`` names, in their one order."""
    return [
        *action_names(),
        *(n for arm in ARMS for n in joint_names(arm)),
        PHASE_NAME,
        *PLAN_NAMES,
    ]


def state_indices(names) -> list[int]:
    """Where ``names`` sit in ``observation.state``; a tool-pose name sits at the same place
    in the action (its 14 values open the state)."""
    index = {name: i for i, name in enumerate(state_names())}
    return [index[name] for name in names]


def image_feature_key(camera: str) -> str:
    """Dataset key of a camera's images, e.g. ``observation.images.ultrasound``."""
    if camera not in IMAGE_KEYS:
        raise ValueError(f"unknown camera {camera!r}; expected one of {IMAGE_KEYS}")
    return f"observation.images.{camera}"


def state_vector(probe_pose, needle_pose, probe_joints, needle_joints, phase, plan) -> np.ndarray:
    """``observation.state`` values in `state_names` order (float32).

    Poses are 7-vectors ``x y z qw qx qy qz`` (each in its arm's base frame), joints (7,)
    rad, ``phase`` the phase id, ``plan`` the 6 plan values (entry, target; FR3 base, m).
    """
    parts = (probe_pose, needle_pose, probe_joints, needle_joints, [float(phase)], plan)
    sizes = (len(POSE_FIELDS), len(POSE_FIELDS), N_JOINTS, N_JOINTS, 1, len(PLAN_NAMES))
    for part, size, name in zip(
        parts,
        sizes,
        ("probe_pose", "needle_pose", "probe_joints", "needle_joints", "phase", "plan"),
        strict=True,
    ):
        if np.shape(part) != (size,):
            raise ValueError(f"{name} must have {size} values, got shape {np.shape(part)}")
    return np.concatenate([np.asarray(p, dtype=np.float32) for p in parts])
