"""The hardware interface the DAISS Robot drives each Franka arm through.

Frames: every pose is in the **arm's base frame** (Franka's frame O). ``F`` is the flange,
``EE`` the end-effector frame the control box is configured with in Desk
(``F_T_EE``, e.g. the Franka Hand's 0.1034 m), ``tip`` the tool tip, ``F_T_tip`` the
configured ``flange_to_tip``. The Robot commands tool-tip poses; a driver streams the
matching ``O_T_EE = O_T_tip · tip_T_F · F_T_EE`` to the arm.

Errors: every failure is an `ArmDriverError` naming the arm and its address and wrapping
the vendor exception (``__cause__``). `ArmConnectionError`: no connection, or the link was
lost; the driver then reports ``is_connected == False`` and refuses commands until
`ArmDriver.connect` succeeds again. `ArmMotionError`: the arm is connected but a motion
was aborted (reflex, control error); commands are refused until `ArmDriver.recover`.

`ArmDriver` keeps this connection and fault state and the error mapping for every vendor
library; a subclass only implements the vendor hooks (``_open``, ``_read``, ...).
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

from lerobot_daiss.geometry import Pose, invert_transform, pose_to_transform, transform_to_pose
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig

logger = logging.getLogger(__name__)

LINK_TIMEOUT = 1.25
"""Seconds without a new state from the arm, while streaming, after which its link counts as
lost. libfranka's own UDP timeout (1 s) normally comes first; this catches the case it
misses: libfranka waits without a timeout for the start of a motion."""


class ArmState(NamedTuple):
    """One measurement of an arm; poses in the arm base frame."""

    joint_positions: np.ndarray
    """(7,) rad."""
    flange: Pose
    """Flange (frame F)."""
    tool_tip: Pose
    """Tool tip: ``flange · flange_to_tip``."""
    timestamp: float
    """Host ``time.monotonic()`` (s) when the state was read; comparable across arms."""


class ArmDriverError(RuntimeError):
    """A failure of one arm, with the arm's name and FCI address in the message."""

    def __init__(self, arm: str, address: str, detail: str):
        super().__init__(f"{arm} at {address}: {detail}")
        self.arm = arm
        self.address = address
        self.detail = detail
        """The message without the arm's name and address."""


class ArmConnectionError(ArmDriverError):
    """No connection to the arm, or the connection was lost."""


class ArmMotionError(ArmDriverError):
    """The arm is connected but refused or aborted a motion (reflex, control error)."""


class LinkWatchdog:
    """Notices a silent link while streaming: the arm's own clock stops advancing."""

    def __init__(self, timeout: float = LINK_TIMEOUT):
        self.timeout = timeout
        self._robot_time: float | None = None
        self._since = 0.0

    def reset(self) -> None:
        self._robot_time = None

    def silent(self, robot_time: float, now: float) -> bool:
        """True once ``robot_time`` (s) has not changed for ``timeout`` host seconds."""
        if robot_time != self._robot_time:
            self._robot_time = robot_time
            self._since = now
        return now - self._since > self.timeout


def release_in_background(connection, name: str) -> None:
    """Drop the last reference to a vendor connection in a daemon thread: its destructor
    joins libfranka's control thread, which blocks forever if that thread is stuck."""
    held = [connection]
    del connection
    threading.Thread(target=held.clear, name=f"release-{name}", daemon=True).start()


class ArmDriver(ABC):
    """One Franka arm streaming tool-tip targets; subclasses wrap one vendor library.

    `command_tool_pose` is called by the control loop at its control rate from a single
    thread; the other methods may be called from other threads (a lock serialises them).
    """

    model: str
    """The ``FrankaArmConfig.model`` this driver drives (``fr3`` or ``panda``)."""
    model_name: str
    """Robot model as shown in messages (e.g. ``FR3``)."""

    def __init__(self, config: FrankaArmConfig, name: str):
        if config.model != self.model:
            raise ValueError(
                f"{name}: {type(self).__name__} drives the {self.model_name} "
                f"(model={self.model!r}), got model={config.model!r}; make_arm_driver(config) "
                "picks the driver for the model"
            )
        self.config = config
        self.name = name
        self._flange_T_tip = config.flange_to_tip_transform()
        self._tip_T_flange = invert_transform(self._flange_T_tip)
        self._flange_T_ee = np.eye(4)
        """``F_T_EE`` (4×4) as the control box reported it when connecting."""
        self._connection: Any = None
        """The vendor's robot object, or None when not connected."""
        self._stream: Any = None
        """The vendor's running streaming controller, or None when not streaming."""
        self._fault: Exception | None = None
        """The motion error that ended streaming; commands are refused until `recover`."""
        self._lost: Exception | None = None
        """Why the link was lost; commands are refused until `connect`."""
        self._watchdog = LinkWatchdog()
        self._lock = threading.RLock()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.config.ip!r})"

    @property
    def is_connected(self) -> bool:
        """True while the arm answers; False before `connect` and after a lost link."""
        return self._connection is not None

    @property
    def is_streaming(self) -> bool:
        """True while the streaming controller runs, as last seen by a driver call."""
        return self._stream is not None

    def connect(self) -> None:
        """Open the connection and set the collision behaviour; does not move the arm."""
        with self._lock:
            if self._connection is not None:
                return
            connection, flange_T_ee, fault = self._open()
            self._connection, self._flange_T_ee = connection, flange_T_ee
            self._lost = None
            self._fault = fault
            logger.info("%s connected (%s at %s)", self.name, self.model_name, self.config.ip)

    def disconnect(self) -> None:
        """Stop streaming (if running) and close the connection; safe to call twice."""
        with self._lock:
            if self._connection is None:
                return
            try:
                self.stop()
            except ArmConnectionError:
                return  # lost while stopping, and already released
            except ArmDriverError as exc:  # its control thread may still run: do not wait for it
                logger.warning("%s: stopping before disconnect failed: %s", self.name, exc)
                connection, self._connection = self._connection, None
                release_in_background(connection, self.name)
                return
            self._connection = None  # closes the connection now, so a reconnect finds it free

    def read_state(self) -> ArmState:
        """The latest measured state."""
        with self._lock:
            connection = self._connected()
            with self._vendor_errors("reading the state"):
                self._poll_stream(connection)
                joint_positions, base_T_ee = self._read(connection)
            base_T_flange = base_T_ee @ invert_transform(self._flange_T_ee)
            return ArmState(
                np.array(joint_positions, dtype=float),
                Pose(*transform_to_pose(base_T_flange)),
                Pose(*transform_to_pose(base_T_flange @ self._flange_T_tip)),
                time.monotonic(),
            )

    def command_tool_pose(self, pose: Pose) -> None:
        """Stream one tool-tip target (arm base frame); returns without waiting for motion.

        The first call after `connect` or `stop` starts the arm's streaming controller,
        seeded with the measured pose. A NaN or zero-quaternion target raises ValueError and
        is not sent.
        """
        with self._lock:
            connection = self._connected()
            pose = Pose.checked(*pose, name=f"{self.name} tool target")
            target = pose_to_transform(*pose) @ self._tip_T_flange @ self._flange_T_ee
            with self._vendor_errors("streaming a target"):
                self._poll_stream(connection)
                if self._fault is not None:
                    raise self._motion_error(
                        f"refusing commands after a motion error ({self._fault}); call recover()"
                    ) from self._fault
                if self._stream is None:
                    self._stream = self._start_stream(connection)
                    self._watchdog.reset()
                self._send(connection, self._stream, target)

    def stop(self) -> None:
        """End streaming and bring the arm to rest, holding its pose."""
        with self._lock:
            connection = self._connected()
            if self._stream is None:
                return
            stream, self._stream = self._stream, None
            with self._vendor_errors("stopping"):
                self._stop_stream(connection, stream)

    def recover(self) -> None:
        """Clear a reflex or control error (Franka's automatic error recovery)."""
        with self._lock:
            connection = self._connected()
            with self._vendor_errors("recovering from errors"):
                self._recover(connection)
            self._fault = None
            self._stream = None

    # Vendor hooks, called with the lock held; vendor exceptions they raise are classified
    # by `_error_kind`.

    @abstractmethod
    def _open(self) -> tuple[Any, np.ndarray, Exception | None]:
        """Connect: the vendor's robot object, ``F_T_EE`` (4×4) and the error the arm
        already reports (or None); raises `ArmConnectionError` when it cannot connect."""

    @abstractmethod
    def _read(self, connection) -> tuple[Any, np.ndarray]:
        """Joint positions (7, rad) and ``O_T_EE`` (4×4, m)."""

    @abstractmethod
    def _clock(self, connection) -> float:
        """The arm's own clock (s) in its latest state."""

    @abstractmethod
    def _start_stream(self, connection) -> Any:
        """Start the streaming controller holding the measured pose; returns it."""

    @abstractmethod
    def _send(self, connection, stream, base_T_ee: np.ndarray) -> None:
        """Publish ``O_T_EE`` (4×4) as the stream's new target, without waiting."""

    @abstractmethod
    def _stream_running(self, connection, stream) -> bool:
        """False once the stream has ended; raises the vendor error that ended it."""

    @abstractmethod
    def _stop_stream(self, connection, stream) -> None:
        """End the stream and wait for the arm to come to rest."""

    @abstractmethod
    def _recover(self, connection) -> None:
        """Run the arm's automatic error recovery."""

    @abstractmethod
    def _error_kind(self, exc: Exception) -> type[ArmDriverError] | None:
        """`ArmConnectionError` for a vendor exception meaning a dead link,
        `ArmMotionError` for a refused or aborted motion, None for anything else."""

    def _connection_error(self, message: str) -> ArmConnectionError:
        return ArmConnectionError(self.name, self.config.ip, f"{self.model_name}: {message}")

    def _motion_error(self, message: str) -> ArmMotionError:
        return ArmMotionError(self.name, self.config.ip, f"{self.model_name}: {message}")

    def _connected(self):
        """The vendor connection, or the `ArmConnectionError` saying why there is none."""
        if self._connection is not None:
            return self._connection
        if self._lost is not None:
            raise self._connection_error(
                f"connection lost ({self._lost}); call connect() again"
            ) from self._lost
        raise self._connection_error("not connected; call connect() first")

    def _poll_stream(self, connection) -> None:
        """Collect how the stream ended, if it did: a lost link propagates (to
        `_vendor_errors`), a motion error becomes the fault that refuses commands, and an
        arm clock that stopped while streaming is a lost link."""
        if self._stream is None:
            return
        try:
            running = self._stream_running(connection, self._stream)
        except Exception as exc:
            if self._error_kind(exc) is not ArmMotionError:
                raise
            logger.error("%s: streaming aborted: %s", self.name, exc)
            self._fault = exc
            running = False
        if not running:
            self._stream = None
        elif self._watchdog.silent(self._clock(connection), time.monotonic()):
            silence = TimeoutError(f"no state from the arm for {self._watchdog.timeout} s")
            raise self._lose(silence, "streaming") from silence

    def _lose(self, cause: Exception, action: str) -> ArmConnectionError:
        """Forget the dead connection (released in the background, as its thread may hang)
        and return the error to raise."""
        self._lost = cause
        connection, self._connection, self._stream = self._connection, None, None
        release_in_background(connection, self.name)
        return self._connection_error(f"connection lost while {action}: {cause}")

    @contextmanager
    def _vendor_errors(self, action: str):
        """Translate vendor exceptions: a lost link drops the connection; a motion error
        ends streaming and is kept as the fault that refuses further commands."""
        try:
            yield
        except ArmDriverError:
            raise
        except Exception as exc:
            kind = self._error_kind(exc)
            if kind is ArmConnectionError:
                raise self._lose(exc, action) from exc
            if kind is not ArmMotionError:
                raise
            self._stream = None
            self._fault = exc
            raise self._motion_error(f"{action} failed: {exc}; call recover()") from exc
