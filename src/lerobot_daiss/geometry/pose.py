"""A tool-tip pose: position (m) and scalar-first unit quaternion, in one named frame.

The control loop reuses poses as buffers: `Pose.buffer` makes one, `Pose.write` fills it
from plain floats and `Pose.floats` reads it back, none of them allocating; `pose_floats`
validates a pose like `Pose.checked` into plain floats.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from lerobot_daiss.geometry.quaternion import (
    FLOAT64,
    Floats4,
    as_unit_quaternion,
    from_matrix,
    to_matrix,
    unit_quaternion_floats,
)
from lerobot_daiss.geometry.transform import as_position

Floats3 = tuple[float, float, float]
"""A position ``(x, y, z)`` (m) in plain floats."""


class Pose(NamedTuple):
    """``position (3,)`` in metres and ``quat (4,)`` = ``(qw, qx, qy, qz)``."""

    position: np.ndarray
    quat: np.ndarray

    @classmethod
    def checked(cls, position, quat, name: str = "pose") -> Pose:
        """A validated pose: finite position, finite non-zero quaternion (normalised).

        Raises ValueError naming the bad value; nothing is clamped or guessed here.
        """
        return cls(
            as_position(position, f"{name}.position"),
            as_unit_quaternion(quat, f"{name}.quat"),
        )

    @classmethod
    def from_vector(cls, vector, name: str = "pose") -> Pose:
        """From the 7 action/state fields ``x y z qw qx qy qz``."""
        vector = np.asarray(vector, dtype=float)
        if vector.shape != (7,):
            raise ValueError(f"{name} must have 7 values (x y z qw qx qy qz), got {vector.shape}")
        return cls.checked(vector[:3], vector[3:], name)

    @classmethod
    def buffer(cls) -> Pose:
        """A pose of its own fresh arrays (origin, identity), to be overwritten with `write`."""
        return cls(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))

    def write(self, position: Floats3, quat: Floats4) -> Pose:
        """Overwrite this pose's arrays in place with ``position`` (m) and ``quat``; returns
        this pose. Nothing is allocated."""
        p, q = self.position, self.quat
        p[0], p[1], p[2] = position
        q[0], q[1], q[2], q[3] = quat
        return self

    def floats(self) -> tuple[Floats3, Floats4]:
        """``(position, quat)`` as plain floats, read without allocating (the arrays must be
        numpy arrays, as `checked` and `buffer` make them)."""
        p, q = self.position, self.quat
        return (p.item(0), p.item(1), p.item(2)), (q.item(0), q.item(1), q.item(2), q.item(3))

    def copy(self) -> Pose:
        """This pose in new arrays (keep it across control ticks: buffers are reused)."""
        return Pose(np.array(self.position, dtype=float), np.array(self.quat, dtype=float))

    def as_vector(self) -> np.ndarray:
        """The 7 fields ``x y z qw qx qy qz``."""
        return np.concatenate((self.position, self.quat))

    def in_frame(self, a_T_b) -> Pose:
        """This pose, given in frame ``b``, expressed in frame ``a`` (``a_T_b``: 4×4 rigid
        transform, m), e.g. a needle pose in the Panda base seen in the FR3 base with
        ``fr3_T_panda``."""
        a_T_b = np.asarray(a_T_b, dtype=float)
        rot = a_T_b[:3, :3]
        return Pose(rot @ self.position + a_T_b[:3, 3], from_matrix(rot @ to_matrix(self.quat)))


def pose_floats(position, quat, name: str = "pose") -> tuple[Floats3, Floats4]:
    """`Pose.checked` in plain floats: ``((x, y, z), (qw, qx, qy, qz))``, the quaternion
    normalised; ValueError naming a bad value. Float64 arrays are read without allocating."""
    try:
        return position_floats(position), unit_quaternion_floats(quat)
    except ValueError:  # again, naming the value: formatting the names each call allocates
        position = position_floats(position, f"{name}.position")
        return position, unit_quaternion_floats(quat, f"{name}.quat")


def position_floats(p, name: str = "position") -> Floats3:
    """`as_position` in plain floats ``(x, y, z)`` (m); float64 arrays are read without
    allocating."""
    if type(p) is np.ndarray and p.dtype is FLOAT64 and p.shape == (3,):
        x, y, z = p.item(0), p.item(1), p.item(2)
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            return x, y, z
    x, y, z = as_position(p, name).tolist()  # raises naming the bad value
    return x, y, z
