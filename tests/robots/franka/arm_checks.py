"""Shared by the arm tests: addresses and tool, Franka kinematics, streaming like the Robot."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from lerobot_daiss.control import TargetQueue
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig

CONTROL_RATE = 100.0
"""Hz at which the driver tests stream targets."""

SIM_HOST = "127.0.0.2"
SECOND_SIM_HOST = "127.0.0.3"
"""Loopback addresses of the franky-sim servers (one arm each)."""

PROBE_TOOL = [0.02, 0.0, 0.15, math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15))]
"""A probe 15 cm beyond the flange, 2 cm off-axis, turned 30° about the flange z axis."""


def fr3_config(ip: str, realtime: bool, **overrides) -> FrankaArmConfig:
    """The FR3 with `PROBE_TOOL`."""
    return FrankaArmConfig(ip=ip, realtime=realtime, flange_to_tip=PROBE_TOOL, **overrides)


def hardware_ip(variable: str) -> str:
    """The FCI address in the environment ``variable``, or skip (franka_hardware tests)."""
    ip = os.environ.get(variable)
    if not ip:
        pytest.skip(f"set {variable} to the arm's FCI address to run on the real arm")
    return ip


FRANKA_DH = [  # (a_{i-1} m, d_i m, alpha_{i-1} rad), Craig's convention; the last row is the flange
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
    (0.0, 0.107, 0.0),
]
"""Franka's published kinematics (shared by the Panda and the FR3)."""


PANDA_JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
"""rad, Franka's Panda datasheet."""

PANDA_PY_HAND = np.array(
    [
        [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
        [-math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.103],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""The end effector whose base pose ``panda_py.fk(q)`` returns, as flange-to-EE: the Franka
Hand's −45° about the flange z axis, 0.103 m along it (fk(0) has z = 0.926 − 0.103 =
0.823 m; Desk's Franka Hand is 0.1034 m)."""


def flange_from_dh(q) -> np.ndarray:
    """Base-to-flange transform from joint positions, independent of franky and franky-sim."""
    transform = np.eye(4)
    for (a, d, alpha), theta in zip(FRANKA_DH, [*q, 0.0], strict=True):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        link = np.array(
            [
                [ct, -st, 0.0, a],
                [st * ca, ct * ca, -sa, -d * sa],
                [st * sa, ct * sa, ca, d * ca],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        transform = transform @ link
    return transform


def offset_goal(pose: Pose, offset, angle: float) -> Pose:
    """``pose`` moved by ``offset`` (m, base frame) and turned by ``angle`` (rad) about base x."""
    turn = np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])
    return Pose(pose.position + np.asarray(offset), quaternion.multiply(turn, pose.quat))


def stream(drivers_and_goals, duration: float) -> list[float]:
    """Stream each driver to its goal through a TargetQueue at CONTROL_RATE for ``duration``
    s, all in one loop as the Robot does; returns the command call times (s)."""
    queues = []
    for driver, goal in drivers_and_goals:
        queue = TargetQueue(
            driver.read_state().tool_tip,
            control_period=1.0 / CONTROL_RATE,
            command_period=1.0 / 30.0,
            max_linear_speed=0.05,
            max_angular_speed=0.5,
        )
        queue.push(goal)
        queues.append((driver, queue))
    call_times = []
    start = time.perf_counter()
    for tick in range(round(duration * CONTROL_RATE)):
        for driver, queue in queues:
            target = queue.step()
            before = time.perf_counter()
            driver.command_tool_pose(target)
            call_times.append(time.perf_counter() - before)
        time.sleep(max(0.0, start + (tick + 1) / CONTROL_RATE - time.perf_counter()))
    return call_times


def pose_errors(pose: Pose, goal: Pose) -> tuple[float, float]:
    """(position error m, rotation error rad)."""
    return (
        float(np.linalg.norm(pose.position - goal.position)),
        float(quaternion.angle_between(pose.quat, goal.quat)),
    )
