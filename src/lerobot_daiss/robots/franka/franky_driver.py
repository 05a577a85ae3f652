"""The FR3 ("probe arm") driver on franky (PyPI ``franky-control``, import ``franky``).

Streaming: one long-lived ``franky.CartesianImpedanceTrackingMotion`` (franky's torque-level
Cartesian impedance controller, run by libfranka's 1 kHz thread); each
`FrankyArmDriver.command_tool_pose` only publishes a new reference (never blocks), with a
velocity feed-forward from the last two targets.

Measured against franky-sim 1.0.4 (MuJoCo; 2 shared CPU cores; franky-control 2.0.0) with
`TargetQueue` targets, a 15 cm tool, the default gains: a Python loop sustains 100, 250 and
500 Hz (1 kHz with 2 % late ticks); ``command_tool_pose`` takes 0.15–0.35 ms (p99 < 0.45 ms);
moving at 0.1 m/s the tip trails its target by 3.5–4 mm on average (9–11 mm at most) and
overshoots by ≤ 4 mm; at rest it stays 1–3 mm off (no integral action against the
simulated joint friction). The alternative, a new asynchronous ``CartesianMotion`` per
target preempting the last, overshot by 4–25 mm per run (0.39 m once) on franky-sim: franky
re-plans from the commanded velocity the server reports, which franky-sim only estimates by
finite differences. Impedance also keeps the probe compliant in tissue contact, with the
force bounded by ``max_position_error × translational_stiffness``.
"""

from __future__ import annotations

import time

import numpy as np

from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError, ArmDriver, ArmMotionError
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig

FEEDFORWARD_MAX_GAP = 0.05
"""Targets further apart than this (s) get no velocity feed-forward (the stream paused)."""

PERIOD_SMOOTHING = 0.05
"""Weight of each new command interval in the smoothed command period."""

STOP_TIMEOUT = 3.0
"""Seconds to wait for the arm to come to rest in `FrankyArmDriver.stop`."""

LINK_LOST_MESSAGE = "Net Exception"
"""franky raises a plain RuntimeError with this message from ``Robot.state`` and
``set_reference`` once its control thread has lost the link (seen with franky-control 2.0.0
when the server is killed)."""


def import_franky():
    """The ``franky`` module, or an ImportError saying how to install it."""
    try:
        import franky
    except ImportError as exc:
        raise ImportError(
            "the FR3 driver needs franky-control: pip install 'lerobot_robot_daiss[franka]'"
        ) from exc
    return franky


class FrankyArmDriver(ArmDriver):
    """A Franka Research 3 through franky; see the module docstring for the streaming mode."""

    model = "fr3"  # franky's PyPI wheel bundles an FR3-only libfranka
    model_name = "FR3"

    def __init__(self, config: FrankaArmConfig, name: str = "probe_arm"):
        super().__init__(config, name)
        self._franky = franky = import_franky()
        self._last_target: tuple[np.ndarray, float] | None = None
        """Last streamed ``O_T_EE`` and its host time, for the velocity feed-forward."""
        self._command_period: float | None = None
        """Smoothed interval between targets (s)."""
        self._link_errors = (franky.NetworkException, franky.ProtocolException)
        self._motion_errors = (
            franky.Exception,  # libfranka's ControlException, CommandException, ...
            franky.InvalidMotionTypeException,
            franky.MotionReuseException,
            franky.ReactionRecursionException,
            franky.TorqueSignalTimeoutException,
            RuntimeError,
        )

    def _open(self):
        franky = self._franky  # its libfranka gives up on a silent address after about 1 s
        realtime = (
            franky.RealtimeConfig.Enforce if self.config.realtime else franky.RealtimeConfig.Ignore
        )
        try:
            robot = franky.Robot(
                self.config.ip,
                relative_dynamics_factor=self.config.dynamics_factor,
                default_torque_threshold=self.config.collision_torque_threshold,
                default_force_threshold=self.config.collision_force_threshold,
                realtime_config=realtime,
            )
            state = robot.state
        except franky.RealtimeException as exc:
            raise self._connection_error(
                f"{exc} (realtime=True needs a PREEMPT_RT kernel; set realtime=False only for "
                "simulation servers)"
            ) from exc
        except (franky.Exception, RuntimeError) as exc:
            raise self._connection_error(f"connecting failed: {exc}") from exc
        fault = (
            RuntimeError("the arm reported an error when connecting") if robot.has_errors else None
        )
        return robot, np.array(state.F_T_EE.matrix), fault

    def _read(self, robot):
        state = robot.state
        return state.q, np.array(state.O_T_EE.matrix)

    def _clock(self, robot) -> float:
        return robot.state.time.to_sec()

    def _start_stream(self, robot):
        franky = self._franky
        stream = franky.CartesianImpedanceTrackingMotion(
            translational_stiffness=self.config.translational_stiffness,
            rotational_stiffness=self.config.rotational_stiffness,
            translational_error_clip=np.full(3, self.config.max_position_error),
            rotational_error_clip=np.full(3, self.config.max_rotation_error),
        )
        stream.set_reference(franky.CartesianReference(target=robot.current_pose.end_effector_pose))
        robot.move(stream, asynchronous=True)
        self._last_target = None
        self._command_period = None
        return stream

    def _send(self, robot, stream, base_T_ee: np.ndarray) -> None:
        stream.set_reference(self._reference(base_T_ee))

    def _stream_running(self, robot, stream) -> bool:
        return not robot.join_motion(timeout=0.0)  # raises how the motion ended, if it did

    def _stop_stream(self, robot, stream) -> None:
        franky = self._franky
        if robot.is_in_control:
            robot.move(franky.TorqueStopMotion(), asynchronous=True)
        try:
            finished = robot.join_motion(timeout=STOP_TIMEOUT)
        except franky.ControlException as exc:
            if "preempted" not in str(exc):  # our own stop preempting the stream is fine
                raise
            finished = True
        if not finished:
            raise self._motion_error(f"the arm did not come to rest within {STOP_TIMEOUT} s")

    def _recover(self, robot) -> None:
        if robot.has_errors and not robot.recover_from_errors():
            raise self._motion_error("automatic error recovery failed; check the arm in Desk")

    def _error_kind(self, exc: Exception):
        if isinstance(exc, self._link_errors) or (
            isinstance(exc, RuntimeError) and str(exc).startswith(LINK_LOST_MESSAGE)
        ):
            return ArmConnectionError
        return ArmMotionError if isinstance(exc, self._motion_errors) else None

    def _reference(self, base_T_ee: np.ndarray):
        """The franky reference for ``O_T_EE``, with a velocity feed-forward: the change from
        the last target over the smoothed command period (m/s, rad/s, base frame)."""
        franky = self._franky
        now = time.monotonic()
        twist = None
        if self._last_target is not None:
            last, last_time = self._last_target
            dt = now - last_time
            if dt > FEEDFORWARD_MAX_GAP:
                self._command_period = None
            else:
                period = self._command_period or dt
                period += PERIOD_SMOOTHING * (dt - period)  # host jitter would be velocity noise
                self._command_period = period
                rel = base_T_ee[:3, :3] @ last[:3, :3].T  # small rotation: ω ≈ vee(R − Rᵀ)/2
                angular = 0.5 * np.array(
                    (rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1])
                )
                twist = franky.Twist((base_T_ee[:3, 3] - last[:3, 3]) / period, angular / period)
        self._last_target = (base_T_ee, now)
        return franky.CartesianReference(target=franky.Affine(base_T_ee), target_twist=twist)
