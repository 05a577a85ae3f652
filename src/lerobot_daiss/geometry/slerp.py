"""Spherical linear interpolation of unit quaternions (paper eq. 2), hemisphere-safe.

`SlerpArc` is the one definition: the arc is set up once (hemisphere, angle) and then
evaluated at any α in plain floats, as the 1 kHz target queue needs (`aim` re-aims an arc
in place and `wxyz_at` evaluates it, neither allocating); it takes unit quaternions as
given (the queue's come through `Pose.checked` or `pose_floats`). `slerp` is the one-call
form, and validates and normalises what it is given.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_daiss.geometry.quaternion import Floats4, as_unit_quaternion

_LINEAR_BELOW = 1e-6
"""Below this sin θ (θ the arc between the inputs), normalised LERP equals SLERP to 1e-12."""


class SlerpArc:
    """The great-circle arc from ``q_start`` to ``q_end`` (unit quaternions ``(4,)``).

    ``q_end`` is first moved to ``q_start``'s hemisphere (``q_start · q_end ≥ 0``), so the
    arc is the shorter one: ``end`` is that quaternion and ``theta`` (rad, in [0, π/2])
    the arc's angle, half the rotation angle between the two.
    """

    __slots__ = ("_sin_theta", "end_wxyz", "start_wxyz", "theta")

    def __init__(self, q_start, q_end):
        self.aim(_four_floats(q_start), _four_floats(q_end))

    def aim(self, q_start: Floats4, q_end: Floats4) -> None:
        """Make this the arc from ``q_start`` to ``q_end`` (unit quaternions as 4 floats),
        in place: the hemisphere rule, then the angle. Allocates nothing."""
        w0, x0, y0, z0 = q_start
        w1, x1, y1, z1 = q_end
        dot = w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1
        if dot < 0.0:  # the same rotation in q_start's hemisphere: the shorter arc
            w1, x1, y1, z1, dot = -w1, -x1, -y1, -z1, -dot
        self.start_wxyz = q_start
        self.end_wxyz = (w1, x1, y1, z1)
        self.theta = math.acos(dot if dot < 1.0 else 1.0)  # (no min(): it allocates)
        self._sin_theta = math.sin(self.theta)

    @property
    def start(self) -> np.ndarray:
        """``q_start`` ``(4,)``."""
        return np.array(self.start_wxyz)

    @property
    def end(self) -> np.ndarray:
        """``q_end`` in ``q_start``'s hemisphere ``(4,)``."""
        return np.array(self.end_wxyz)

    def at(self, alpha: float) -> np.ndarray:
        """`wxyz_at` as an array ``(4,)``."""
        return np.array(self.wxyz_at(alpha))

    def wxyz_at(self, alpha: float) -> Floats4:
        """``q(α) = sin((1-α)θ)/sin θ · q_start + sin(αθ)/sin θ · q_end``, normalised.

        Constant angular velocity in α; α outside [0, 1] extrapolates along the circle.
        """
        if self._sin_theta < _LINEAR_BELOW:
            w0, w1 = 1.0 - alpha, alpha
        else:
            w0 = math.sin((1.0 - alpha) * self.theta) / self._sin_theta
            w1 = math.sin(alpha * self.theta) / self._sin_theta
        a, b, c, d = self.start_wxyz
        e, f, g, h = self.end_wxyz
        qw, qx, qy, qz = w0 * a + w1 * e, w0 * b + w1 * f, w0 * c + w1 * g, w0 * d + w1 * h
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        return qw / norm, qx / norm, qy / norm, qz / norm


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


def _four_floats(q) -> Floats4:
    w, x, y, z = np.asarray(q, dtype=float).reshape(4).tolist()
    return w, x, y, z
