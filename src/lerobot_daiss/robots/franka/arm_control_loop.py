"""The real arms' control loop: both arms' command pipeline ticked at the control rate.

A background thread runs `DualArmCommandPipeline.tick` every control period and streams the
gated tool-tip targets: ``probe`` to the FR3's driver, ``needle`` to the Panda's, each pose in
its own arm's base frame. Commands come in through `DualArmControlLoop.submit` from the
command thread (teleoperation or policy) at the command rate.

The thread shares the GIL with the caller: a caller busy in Python for longer than
``sys.getswitchinterval()`` (5 ms by default) delays ticks; they count as late.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from lerobot_daiss.control.dual_arm import DualArmCommandPipeline, SubmitResult, TickResult
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots.franka.arm_driver import ArmDriver, ArmDriverError

logger = logging.getLogger(__name__)

DEFAULT_CONTROL_RATE = 250.0
"""Hz at which targets are streamed to the arms (libfranka interpolates to 1 kHz)."""

JOIN_TIMEOUT = 10.0
"""Seconds `DualArmControlLoop.stop` waits for the thread (a driver's stop takes ≤ 3 s)."""


class DualArmControlLoop:
    """Streams ``pipeline``'s targets to ``probe_arm`` (FR3) and ``needle_arm`` (Panda).

    - `start` resets the pipeline to both arms' measured tool-tip poses (they hold there),
      then starts the thread.
    - `submit` queues a command pair; it is thread-safe with the ticks.
    - `stop` ends the thread and stops both arms (each brought to rest, holding its pose).
    - An exception in the loop (a driver's `ArmConnectionError` or `ArmMotionError`) ends
      streaming to **both** arms: the thread stops every arm still connected, so the other
      arm holds. The exception is kept in `error` and raised again by every `submit` (and
      `check_running`) until the next `start`, as the same `ArmDriverError` type (or
      RuntimeError for anything else), chained to the original.

    The pipeline's target queues must interpolate at ``rate`` (their ``control_period`` is
    ``1 / rate``), else the Cartesian speed caps would not hold.
    """

    def __init__(
        self,
        pipeline: DualArmCommandPipeline,
        probe_arm: ArmDriver,
        needle_arm: ArmDriver,
        rate: float = DEFAULT_CONTROL_RATE,
    ):
        """``rate`` in Hz."""
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"rate must be a positive number of Hz, got {rate}")
        for name, queue in (("probe", pipeline.probe_queue), ("needle", pipeline.needle_queue)):
            if not math.isclose(queue.control_period * rate, 1.0, rel_tol=1e-6):
                raise ValueError(
                    f"the {name} target queue interpolates at {1.0 / queue.control_period:g} Hz, "
                    f"the loop runs at {rate:g} Hz: build the queues with control_period=1/rate"
                )
        self.pipeline = pipeline
        self.probe_arm = probe_arm
        self.needle_arm = needle_arm
        self.period = 1.0 / rate
        """Control period (s)."""
        self.ticks = 0
        """Control periods run since the last `start`."""
        self.late_ticks = 0
        """Periods whose tick and commands ended after the next period began; the schedule
        then restarts from that moment instead of rushing through the missed periods."""
        self._lock = threading.Lock()
        """Serialises the pipeline between `submit` and the ticks."""
        self._stop_requested = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: Exception | None = None
        self._last_result: TickResult | None = None

    @property
    def is_running(self) -> bool:
        """True while the thread runs (streaming, or stopping the arms after an error)."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> Exception | None:
        """The exception that ended streaming since the last `start`, or None."""
        return self._error

    @property
    def last_result(self) -> TickResult | None:
        """A copy of the latest tick's result: the targets (each in its arm's base frame),
        the gate's ``d_min`` and blocked flags; None before the first tick. A copy because
        the pipeline rewrites its one result object at every tick."""
        with self._lock:
            result = self._last_result
            return None if result is None else result.copy()

    def start(self) -> None:
        """Hold both arms' measured tool-tip poses and start streaming.

        Raises the drivers' errors if an arm cannot be read, and `UnsafeStartError` if the
        measured pair is already too close; nothing is started then.
        """
        if self.is_running:
            raise RuntimeError("the arm control loop is already running; call stop() first")
        probe = self.probe_arm.read_state().tool_tip
        needle = self.needle_arm.read_state().tool_tip
        with self._lock:
            self.pipeline.reset(probe, needle)
        self._error = None
        self._last_result = None
        self.ticks = 0
        self.late_ticks = 0
        self._stop_requested.clear()
        self._thread = threading.Thread(target=self._run, name="dual-arm-control", daemon=True)
        self._thread.start()

    def submit(self, probe: Pose, needle: Pose) -> SubmitResult:
        """Queue tool-tip targets (probe: FR3 base frame, needle: Panda base frame).

        Raises as `check_running`, and ValueError for a malformed command (nothing queued).
        """
        self.check_running()
        with self._lock:
            return self.pipeline.submit(probe, needle)

    def check_running(self) -> None:
        """Raise the loop's `error` again (see the class docstring), or RuntimeError when
        it is not running."""
        error = self._error
        if error is not None:
            if isinstance(error, ArmDriverError):
                raise type(error)(
                    error.arm, error.address, f"arm control loop stopped: {error.detail}"
                ) from error
            raise RuntimeError(f"arm control loop stopped: {error!r}") from error
        if not self.is_running:
            raise RuntimeError("the arm control loop is not running; call start() first")

    def stop(self) -> None:
        """End the thread, then stop both arms (those still connected); safe to call twice.

        Raises the first `ArmDriverError` from stopping an arm, after trying both; an
        earlier loop error stays in `error` and is not raised here.
        """
        self._stop_requested.set()
        thread = self._thread
        if thread is not None:
            thread.join(JOIN_TIMEOUT)
            if thread.is_alive():
                raise RuntimeError(f"the arm control loop did not end within {JOIN_TIMEOUT} s")
            self._thread = None
        failures = self._stop_arms()
        if failures:
            raise failures[0]

    def _run(self) -> None:
        """The thread: tick, command both arms, sleep to the next period."""
        tick = self.pipeline.tick
        read_probe, read_needle = self.probe_arm.read_state, self.needle_arm.read_state
        command_probe = self.probe_arm.command_tool_pose
        command_needle = self.needle_arm.command_tool_pose
        lock = self._lock
        stop_requested = self._stop_requested.is_set
        clock = time.monotonic
        period = self.period
        deadline = clock()
        try:
            while not stop_requested():
                probe_measured, needle_measured = read_probe().tool_tip, read_needle().tool_tip
                with lock:  # the gate sweeps the targets over the measured arms' lag
                    result = tick(probe_measured, needle_measured)
                    self._last_result = result
                command_probe(result.probe)
                command_needle(result.needle)
                self.ticks += 1
                deadline += period
                remaining = deadline - clock()
                if remaining > 0.0:
                    time.sleep(remaining)
                else:
                    self.late_ticks += 1
                    deadline = clock()
        except Exception as exc:
            self._error = exc
            logger.error("arm control loop stopped, stopping both arms: %s", exc)
            for failure in self._stop_arms():
                logger.error("stopping %s after the loop error failed: %s", failure.arm, failure)

    def _stop_arms(self) -> list[ArmDriverError]:
        """Stop each connected arm; returns the errors of those that failed to stop."""
        failures = []
        for arm in (self.probe_arm, self.needle_arm):
            if arm.is_connected:
                try:
                    arm.stop()
                except ArmDriverError as exc:
                    failures.append(exc)
        return failures
