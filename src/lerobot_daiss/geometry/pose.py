"""A tool-tip pose: position (m) and scalar-first unit quaternion, in one named frame."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lerobot_daiss.geometry.quaternion import as_unit_quaternion, from_matrix, to_matrix
from lerobot_daiss.geometry.transform import as_position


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
