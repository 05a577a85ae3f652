"""Spherical linear interpolation of unit quaternions (paper eq. 2), hemisphere-safe.

`SlerpArc` is the one definition: the arc is set up once (hemisphere, angle) and then
evaluated at any α with plain floats, as the 1 kHz target queue needs; it takes unit
quaternions as given (the queue's come through `Pose.checked`). `slerp` is the one-call
form, and validates and normalises what it is given.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_daiss.geometry.quaternion import as_unit_quaternion, same_hemisphere

_LINEAR_BELOW = 1e-6
"""Below this sin θ (θ the arc between the inputs), normalised LERP equals SLERP to 1e-12."""


class SlerpArc:
    """The great-circle arc from ``q_start`` to ``q_end`` (unit quaternions ``(4,)``).

    ``q_end`` is first moved to ``q_start``'s hemisphere (``q_start · q_end ≥ 0``), so the
    arc is the shorter one: ``end`` is that quaternion and ``theta`` (rad, in [0, π/2])
    the arc's angle, half the rotation angle between the two.
    """

    __slots__ = ("_sin_theta", "end", "start", "theta")

    def __init__(self, q_start, q_end):
        self.start = np.asarray(q_start, dtype=float)
        self.end = same_hemisphere(self.start, q_end)
        self.theta = math.acos(min(1.0, float(self.start @ self.end)))
        self._sin_theta = math.sin(self.theta)

    def at(self, alpha: float) -> np.ndarray:
        """``q(α) = sin((1-α)θ)/sin θ · q_start + sin(αθ)/sin θ · q_end``, normalised.

        Constant angular velocity in α; α outside [0, 1] extrapolates along the circle.
        """
        if self._sin_theta < _LINEAR_BELOW:
            q = (1.0 - alpha) * self.start + alpha * self.end
        else:
            w0 = math.sin((1.0 - alpha) * self.theta) / self._sin_theta
            w1 = math.sin(alpha * self.theta) / self._sin_theta
            q = w0 * self.start + w1 * self.end
        return q / math.sqrt(float(q @ q))


def slerp(q_prev, q_target, alpha) -> np.ndarray:
    """SLERP from ``q_prev`` to ``q_target`` (quaternions ``(4,)``, any non-zero finite
    magnitude: they are normalised) at ``alpha``: a scalar gives ``(4,)``, an array of
    shape ``S`` gives ``S + (4,)`` (see `SlerpArc`). Raises ValueError naming the argument
    for a wrong shape, a NaN/inf entry or a quaternion too short to have a direction."""
    q_prev, q_target = (
        _checked_quaternion(q, name) for q, name in ((q_prev, "q_prev"), (q_target, "q_target"))
    )
    alpha = np.asarray(alpha, dtype=float)
    if not np.isfinite(alpha).all():
        raise ValueError(f"alpha must be finite, got {alpha}")
    arc = SlerpArc(q_prev, q_target)
    if alpha.ndim == 0:
        return arc.at(float(alpha))
    return np.stack([arc.at(a) for a in alpha.ravel().tolist()]).reshape(*alpha.shape, 4)


def _checked_quaternion(q, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim != 1:
        raise ValueError(f"{name} must be one quaternion, shape (4,), got shape {q.shape}")
    return as_unit_quaternion(q, name)
