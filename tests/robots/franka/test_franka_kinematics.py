"""The reference the arm tests check the drivers against: `arm_checks.flange_from_dh`.

Checked two independent ways: against flange poses derived by hand from the published
table (below), and against panda-python's forward kinematics (``panda_py.fk``, C++, its
own copy of Franka's kinematics) over the joint space.

Franka's modified-DH table (Craig: RotX(α_{i−1}) TransX(a_{i−1}) RotZ(q_i) TransZ(d_i)),
m and rad, the same for the Panda and the FR3:

    i      1      2      3      4       5      6      7      flange
    a      0      0      0      0.0825 −0.0825 0      0.088  0
    d      0.333  0      0.316  0       0.384  0      0      0.107
    α      0     −π/2    π/2    π/2    −π/2    π/2    π/2    0

At q = 0 the α's cancel in pairs (frames 1, 3, 5 are parallel to the base; joints 1, 3
and 5 share the base z axis), a₃ and a₄ cancel, so link 7 sits at x = a₆ = 0.088 m,
z = d₁ + d₃ + d₅ = 1.033 m, turned α₅ + α₆ = π about x (z pointing down), and the flange
is d_F = 0.107 m below it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from arm_checks import PANDA_JOINT_LIMITS, PANDA_PY_HAND, flange_from_dh

from lerobot_daiss.robots.franka.panda_driver import import_panda_py

panda_py = import_panda_py()

DOWN = np.diag([1.0, -1.0, -1.0])
"""The flange's orientation at q = 0: x along base x, z pointing down."""


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


HALF_PI = math.pi / 2
ELBOW = (0.0, 0.0, 0.0, -HALF_PI, 0.0, HALF_PI, 0.0)
"""Elbow bent −90° and wrist +90°. Joint 4's axis is −y at (0.0825, 0, 0.649); bent, the
forearm runs along +x: −a₄ = 0.0825 m up to frame 5 at (0.0825, 0, 0.7315), then
d₅ = 0.384 m along x; joint 6 turns the hand back down, a₆ = 0.088 m further along x, and
the flange is d_F below: (0.0825 + 0.384 + 0.088, 0, 0.7315 − 0.107) = (0.5545, 0, 0.6245),
orientation `DOWN`."""

HAND_DERIVED = [
    # (q, flange position m, flange orientation): see the module docstring for q = 0.
    ((0.0,) * 7, (0.088, 0.0, 0.926), DOWN),
    # Joints 1, 3 and 5 are coaxial with the base z axis at q = 0: each alone at +π/2
    # turns the whole q = 0 pose by 90° about base z.
    ((HALF_PI, 0, 0, 0, 0, 0, 0), (0.0, 0.088, 0.926), rot_z(HALF_PI) @ DOWN),
    ((0, 0, HALF_PI, 0, 0, 0, 0), (0.0, 0.088, 0.926), rot_z(HALF_PI) @ DOWN),
    ((0, 0, 0, 0, HALF_PI, 0, 0), (0.0, 0.088, 0.926), rot_z(HALF_PI) @ DOWN),
    (ELBOW, (0.5545, 0.0, 0.6245), DOWN),
    # ELBOW turned 90° about base z by joint 1, and the flange 45° about its own z axis
    # (pointing down, through the flange origin) by joint 7.
    (
        (HALF_PI, 0, 0, -HALF_PI, 0, HALF_PI, math.pi / 4),
        (0.0, 0.5545, 0.6245),
        rot_z(HALF_PI) @ DOWN @ rot_z(math.pi / 4),
    ),
    # ELBOW with joint 2 at +π/2: its axis is +y (RotX(−π/2) turns z onto y) through the
    # shoulder (0, 0, 0.333); the flange, (0.5545, 0, 0.2915) from it, turns to
    # (0.2915, 0, −0.5545): (0.2915, 0, 0.333 − 0.5545).
    ((0, HALF_PI, 0, -HALF_PI, 0, HALF_PI, 0), (0.2915, 0.0, -0.2215), rot_y(HALF_PI) @ DOWN),
]


@pytest.mark.parametrize(
    ("q", "position", "rotation"),
    HAND_DERIVED,
    ids=["zero", "joint1", "joint3", "joint5", "elbow", "elbow+joints1,7", "elbow+joint2"],
)
def test_dh_reference_gives_the_hand_derived_flange_poses(q, position, rotation):
    """Both implementations, to float precision (the derivations are exact)."""
    panda_py_flange = panda_py.fk(np.array(q, dtype=float)) @ np.linalg.inv(PANDA_PY_HAND)
    for flange in (flange_from_dh(q), panda_py_flange):
        np.testing.assert_allclose(flange[:3, 3], position, atol=1e-12)
        np.testing.assert_allclose(flange[:3, :3], rotation, atol=1e-12)
        np.testing.assert_array_equal(flange[3], [0.0, 0.0, 0.0, 1.0])


def test_dh_reference_matches_panda_python_across_the_joint_space():
    rng = np.random.default_rng(0)
    for q in rng.uniform(PANDA_JOINT_LIMITS[:, 0], PANDA_JOINT_LIMITS[:, 1], size=(200, 7)):
        expected = panda_py.fk(q) @ np.linalg.inv(PANDA_PY_HAND)
        np.testing.assert_allclose(flange_from_dh(q), expected, atol=1e-12)
