"""Safety level 1: a per-arm Cartesian workspace box in the arm's base frame."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lerobot_daiss.geometry.pose import Floats3
from lerobot_daiss.geometry.transform import as_position


class ClampResult(NamedTuple):
    position: np.ndarray
    """The position inside the box (m, arm base frame)."""
    clamped: bool
    """True if the command was outside the box and has been saturated."""


class WorkspaceLimits:
    """Axis-aligned box ``lower ≤ p ≤ upper`` (m, arm base frame); saturates commands.

    `bounds` and `clamp_floats` are the control loop's plain-float forms: they allocate
    nothing.
    """

    def __init__(self, lower, upper):
        self.lower = as_position(lower, "workspace lower corner")
        self.upper = as_position(upper, "workspace upper corner")
        if not np.all(self.lower < self.upper):
            raise ValueError(
                f"workspace lower corner {self.lower} must be below the upper {self.upper} "
                "on every axis"
            )
        lx, ly, lz = self.lower.tolist()
        ux, uy, uz = self.upper.tolist()
        self.bounds = ((lx, ux), (ly, uy), (lz, uz))
        """``(lower, upper)`` (m) on x, y and z, in plain floats."""

    def contains(self, position) -> bool:
        p = np.asarray(position, dtype=float)
        return bool(np.all(p >= self.lower) and np.all(p <= self.upper))

    def clamp(self, position) -> ClampResult:
        """Saturate a commanded position; NaN/inf raise ValueError (never clamped to a face)."""
        p = as_position(position, "commanded position")
        clamped = np.minimum(np.maximum(p, self.lower), self.upper)
        return ClampResult(clamped, bool((clamped != p).any()))

    def clamp_floats(self, position: Floats3) -> tuple[Floats3, bool]:
        """`clamp` of a finite position given as floats: ``((x, y, z), clamped)``."""
        x, y, z = position
        bx, by, bz = self.bounds
        cx, cy, cz = _saturate(x, bx), _saturate(y, by), _saturate(z, bz)
        return (cx, cy, cz), (cx != x or cy != y or cz != z)


def _saturate(value: float, bounds: tuple[float, float]) -> float:
    lower, upper = bounds
    return lower if value < lower else upper if value > upper else value
