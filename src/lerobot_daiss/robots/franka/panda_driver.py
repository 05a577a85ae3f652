"""The Panda ("needle arm") driver on panda-python (PyPI ``panda-python``, import ``panda_py``).

Panda system images speak the research-interface protocol of libfranka 0.9.x; franky's PyPI
wheel bundles a newer, FR3-only libfranka. panda-python's PyPI wheels (1.1.1 here) bundle
libfranka 0.9.2. Other libfranka builds are published on panda-python's GitHub releases.

Streaming: panda-python's ``CartesianImpedance`` torque controller, which it runs in
libfranka's 1 kHz thread; each `PandaArmDriver.command_tool_pose` only calls its
``set_control`` (position, scalar-last quaternion, and the joints when the stream started
as the nullspace posture). panda-python has no error clip, so the driver bounds the target's offset
from the measured pose by ``max_position_error`` / ``max_rotation_error`` itself.

panda-python reports libfranka's errors as ``RuntimeError`` carrying libfranka's message,
and keeps those of its control thread until ``Panda.raise_error``; the driver classifies
them by that message (network and protocol → `ArmConnectionError`, the rest →
`ArmMotionError`).
"""

from __future__ import annotations

import socket

import numpy as np

from lerobot_daiss.geometry import quaternion, slerp, transform_to_pose
from lerobot_daiss.robots.franka.arm_driver import ArmConnectionError, ArmDriver, ArmMotionError
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig

LINK_ERROR_MARKERS = ("UDP", "TCP", "onnection", "etwork", "incorrect object size", "version")
"""Substrings of libfranka messages that mean the link (not a motion) failed."""

FCI_COMMAND_PORT = 1337
"""TCP port of the Franka Control Interface (libfranka's command connection)."""

NULLSPACE_STIFFNESS = 0.5
"""panda-python's default nullspace gain (Nm/rad) holding the posture the stream began in."""


def import_panda_py():
    """The ``panda_py`` module, or an ImportError saying how to install it."""
    try:
        import panda_py
        import panda_py.controllers
        import panda_py.libfranka
    except ImportError as exc:
        raise ImportError(
            "the Panda driver needs panda-python (bundling libfranka 0.9.x): "
            "pip install 'lerobot_robot_daiss[franka]'"
        ) from exc
    return panda_py


def _column_major(values) -> np.ndarray:
    """libfranka's 16-element column-major matrix as a 4×4 array."""
    return np.asarray(values, dtype=float).reshape(4, 4, order="F")


class PandaArmDriver(ArmDriver):
    """A Franka Panda through panda-python; see the module docstring."""

    model = "panda"
    model_name = "Panda"

    def __init__(self, config: FrankaArmConfig, name: str = "needle_arm"):
        super().__init__(config, name)
        self._panda_py = import_panda_py()
        self._posture = np.zeros(7)
        """Joint positions (rad) when the stream started: the nullspace target."""

    def _open(self):
        self._check_reachable()  # libfranka 0.9 would wait 60 s on a silent address
        libfranka = self._panda_py.libfranka
        realtime = (
            libfranka.RealtimeConfig.kEnforce
            if self.config.realtime
            else libfranka.RealtimeConfig.kIgnore
        )
        torque = [self.config.collision_torque_threshold] * 7
        force = [self.config.collision_force_threshold] * 6
        try:
            panda = self._panda_py.Panda(self.config.ip, name=self.name, realtime_config=realtime)
            panda.get_robot().set_collision_behavior(torque, torque, force, force)
            state = panda.get_state()
        except RuntimeError as exc:
            hint = ""
            if "incorrect object size" in str(exc):
                hint = (
                    " (this panda-python speaks libfranka 0.9.2's protocol; the server speaks "
                    "another version: install the panda-python build matching the arm)"
                )
            raise self._connection_error(f"connecting failed: {exc}{hint}") from exc
        return panda, _column_major(state.F_T_EE), None

    def _read(self, panda):
        state = panda.get_state()
        return state.q, _column_major(state.O_T_EE)

    def _clock(self, panda) -> float:
        return panda.get_state().time.to_sec()

    def _start_stream(self, panda):
        stiffness = (self.config.translational_stiffness, self.config.rotational_stiffness)
        controller = self._panda_py.controllers.CartesianImpedance(
            impedance=np.diag(np.repeat(stiffness, 3)), nullspace_stiffness=NULLSPACE_STIFFNESS
        )
        panda.start_controller(controller)
        self._posture = np.array(panda.get_state().q)
        return controller

    def _send(self, panda, controller, base_T_ee: np.ndarray) -> None:
        position, quat = self._bounded(base_T_ee, self._read(panda)[1])
        controller.set_control(position, np.roll(quat, -1), self._posture)

    def _stream_running(self, panda, controller) -> bool:
        panda.raise_error()  # what ended the control thread, kept by panda-python
        return panda.is_moving()

    def _stop_stream(self, panda, controller) -> None:
        panda.stop_controller()
        panda.raise_error()

    def _recover(self, panda) -> None:
        panda.recover()

    def _error_kind(self, exc: Exception):
        if not isinstance(exc, RuntimeError):
            return None
        link = any(marker in str(exc) for marker in LINK_ERROR_MARKERS)
        return ArmConnectionError if link else ArmMotionError

    def _check_reachable(self) -> None:
        """Fail within ``connect_timeout`` if nothing accepts FCI connections."""
        address = (self.config.ip, FCI_COMMAND_PORT)
        try:
            socket.create_connection(address, timeout=self.config.connect_timeout).close()
        except OSError as exc:
            reason = (
                f"no answer within {self.config.connect_timeout} s"
                if isinstance(exc, TimeoutError)
                else str(exc)
            )
            raise self._connection_error(
                f"no Franka control interface on TCP port {FCI_COMMAND_PORT} ({reason}); check "
                "the cable, the address and that FCI is activated in Desk"
            ) from exc

    def _bounded(self, target: np.ndarray, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``target`` (O_T_EE) moved to within the configured error bounds of ``measured``."""
        position, quat = transform_to_pose(target)
        measured_position, measured_quat = transform_to_pose(measured)
        bound = self.config.max_position_error
        position = measured_position + np.clip(position - measured_position, -bound, bound)
        angle = float(quaternion.angle_between(measured_quat, quat))
        if angle > self.config.max_rotation_error:
            quat = slerp(measured_quat, quat, self.config.max_rotation_error / angle)
        return position, quat
