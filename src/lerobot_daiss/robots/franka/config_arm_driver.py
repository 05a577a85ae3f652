"""Settings of one Franka arm's hardware driver (draccus-friendly, validated on creation)."""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lerobot_daiss.geometry import check_rigid_transform, make_transform, quaternion

ArmModel = Literal["fr3", "panda"]
ARM_MODELS = ("fr3", "panda")

IDENTITY_TIP = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]


@dataclass
class FrankaArmConfig:
    """One Franka arm on its FCI address.

    ``flange_to_tip`` is the rigid transform ``F_T_tip`` from Franka's flange frame F (before
    any hand) to the tool tip, as 7 numbers ``x y z qw qx qy qz`` (m,
    scalar-first) or 16 numbers (a 4×4 matrix, row-major); a nested 4×4 list is accepted
    from Python and flattened. The tool mass is not set here: configure the end effector in
    Franka Desk, as Franka requires.
    """

    ip: str
    """FCI address of the arm's control box (IPv4 or host name)."""
    model: ArmModel = "fr3"
    """``fr3`` (driven through franky) or ``panda`` (through panda-python, libfranka 0.9)."""
    realtime: bool = True
    """Require a real-time kernel (libfranka ``RealtimeConfig.Enforce``); False for sims."""
    flange_to_tip: list[float] = field(default_factory=lambda: list(IDENTITY_TIP))
    dynamics_factor: float = 0.2
    """Franka's relative dynamics factor in (0, 1], set on the FR3's franky connection for
    franky's own motion generators. The pose stream does not use it (the Robot's target queue
    limits its speed); panda-python has no such setting."""
    translational_stiffness: float = 2500.0
    """Cartesian impedance of the pose stream, N/m (Franka's range 10–3000)."""
    rotational_stiffness: float = 250.0
    """Cartesian impedance of the pose stream, Nm/rad (Franka's range 1–300)."""
    max_position_error: float = 0.012
    """Tracking error (m) beyond which the impedance force stops growing: bounds the force
    to ``translational_stiffness × max_position_error`` (30 N by default) when a target jumps
    or contact blocks the tool."""
    max_rotation_error: float = 0.12
    """Same bound for orientation (rad; 30 Nm by default)."""
    collision_torque_threshold: float = 20.0
    """Joint torque (Nm) above which the arm stops with a collision reflex."""
    collision_force_threshold: float = 30.0
    """Tool force (N) above which the arm stops with a collision reflex."""
    connect_timeout: float = 3.0
    """Seconds to wait for the Panda's control box to accept a connection (the FR3's
    libfranka gives up after about 1 s by itself)."""

    def __post_init__(self):
        _check_address(self.ip)
        if self.model not in ARM_MODELS:
            raise ValueError(f"model must be one of {ARM_MODELS}, got {self.model!r}")
        self.flange_to_tip = _flat_transform(self.flange_to_tip)
        _check_range("dynamics_factor", self.dynamics_factor, 0.0, 1.0, "", low_open=True)
        _check_range("translational_stiffness", self.translational_stiffness, 10.0, 3000.0, "N/m")
        _check_range("rotational_stiffness", self.rotational_stiffness, 1.0, 300.0, "Nm/rad")
        _check_range("max_position_error", self.max_position_error, 0.0, 0.1, "m", low_open=True)
        _check_range("max_rotation_error", self.max_rotation_error, 0.0, 1.0, "rad", low_open=True)
        _check_range(
            "collision_torque_threshold", self.collision_torque_threshold, 0.0, 100.0, "Nm", True
        )
        _check_range(
            "collision_force_threshold", self.collision_force_threshold, 0.0, 200.0, "N", True
        )
        _check_range("connect_timeout", self.connect_timeout, 0.0, 120.0, "s", low_open=True)

    def flange_to_tip_transform(self) -> np.ndarray:
        """``F_T_tip`` as a 4×4 rigid transform (m)."""
        return _transform_of(self.flange_to_tip)


def _check_address(ip) -> None:
    if not isinstance(ip, str) or not ip.strip():
        raise ValueError(f"ip must be the arm's FCI address (e.g. '172.16.0.2'), got {ip!r}")
    try:
        ipaddress.ip_address(ip)
    except ValueError:
        if any(c.isspace() for c in ip) or ip.count(":") or len(ip) > 253:
            raise ValueError(f"ip {ip!r} is neither an IP address nor a host name") from None


def _flat_transform(value) -> list[float]:
    """``flange_to_tip`` flattened to 7 or 16 floats, after checking it is a rigid transform."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"flange_to_tip must be a list of numbers, got {value!r}") from None
    if array.shape == (4, 4):
        array = array.ravel()
    if array.shape not in ((7,), (16,)):
        raise ValueError(
            "flange_to_tip must have 7 numbers (x y z qw qx qy qz) or 16 (4×4 row-major), "
            f"got shape {array.shape}"
        )
    _transform_of(array)
    return array.tolist()


def _transform_of(values) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape == (7,):
        quat = quaternion.as_unit_quaternion(array[3:], "flange_to_tip quaternion")
        if not np.isfinite(array[:3]).all():
            raise ValueError(f"flange_to_tip translation has non-finite entries: {array[:3]}")
        return make_transform(quaternion.to_matrix(quat), array[:3])
    return check_rigid_transform(array.reshape(4, 4), "flange_to_tip")


def _check_range(name, value, low, high, unit, low_open=False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (low < value if low_open else low <= value) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(
            f"{name} must be in {bracket}{low}, {high}] {unit}".rstrip() + f", got {value!r}"
        )
