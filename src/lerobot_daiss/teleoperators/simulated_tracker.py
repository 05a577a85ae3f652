"""An emulated NDI optical tracker: true tool poses in, `TrackerReading`s out.

`SimulatedTracker` presents simulated tool poses exactly as `NDITrackerReader.latest`
presents the real device's: one `ToolPose` per tool in the **tracker frame** (position in
metres, scalar-first unit quaternion), NaN pose and ``visible=False`` when the tool is not
seen, the tracker's frame number, and ``timestamp_s`` = the caller's clock when the frame
arrived. What it emulates:

* **rate**: frame ``k`` is measured at ``t0 + k / rate_hz`` (``t0``: the first `update`'s
  time), so new frames appear only at the tracker rate, with frame numbers 0, 1, 2, …;
  a caller that polls slower sees the frame numbers jump (the reader keeps the latest);
* **latency**: a frame becomes visible ``latency_s`` after it was measured;
* **jitter**: Gaussian position noise (``position_noise_m`` is the 3-D RMS, i.e. per-axis
  σ = value/√3) and a Gaussian rotation-vector error (``orientation_noise_rad`` the RMS
  angle), applied in the tracker frame;
* **dropouts**: per frame and tool, with probability ``dropout_probability`` the tool
  disappears (NaN, ``visible=False``) for a duration drawn from ``dropout_duration_s``
  (line of sight blocked), and a true pose of ``None`` means the tool is out of view.

The measured pose of frame ``k`` is the most recent true pose the caller passed at or
before the frame's measurement time (sample-and-hold), so call `update` at least at the
tracker rate for faithful timing; any loop rate works. Frame ``k``'s random draws depend
only on the seed and ``k``, so the output does not depend on how often `update` is called.

Example (a 240 Hz loop; ``true`` maps tool names to `Pose`s in the tracker frame)::

    tracker = SimulatedTracker(SimulatedTrackerConfig(seed=3))
    for i in range(n):
        reading = tracker.update(i / 240.0, true)
        probe = reading.tools["probe"]  # a ToolPose; check probe.visible
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from lerobot_daiss.geometry import quaternion
from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.teleoperators.ndi_tracker import (
    NAN_POSITION,
    NAN_QUATERNION,
    NO_SAMPLE,
    ToolPose,
    TrackerReading,
)

_TIME_EPS_S = 1e-9
"""Clock tolerance (s): a frame due at t is measured/delivered by a call at t - 1 ns."""


@dataclass
class SimulatedTrackerConfig:
    """Rate, noise, latency and dropouts of the emulated tracker (SI units).

    Defaults: a Polaris Vicra at 60 Hz with its 0.25 mm RMS position figure. The
    orientation noise (0.05° RMS) and the latency (15 ms) are assumptions, not NDI specs.
    ``dropout_probability`` is per frame and tool (0: never occluded);
    ``dropout_duration_s`` = (min, max) of the uniformly drawn occlusion length.
    """

    tool_names: tuple[str, ...] = ("probe", "needle")
    rate_hz: float = 60.0
    position_noise_m: float = 0.25e-3
    orientation_noise_rad: float = math.radians(0.05)
    latency_s: float = 0.015
    dropout_probability: float = 0.0
    dropout_duration_s: tuple[float, float] = (0.05, 0.5)
    seed: int = 0

    def __post_init__(self) -> None:
        self.tool_names = tuple(self.tool_names)
        if not self.tool_names or len(set(self.tool_names)) != len(self.tool_names):
            raise ValueError(f"tool names must be unique and non-empty, got {self.tool_names}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"rate_hz must be a positive frequency (Hz), got {self.rate_hz}")
        for name in ("position_noise_m", "orientation_noise_rad", "latency_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and non-negative, got {value}")
        if not 0.0 <= self.dropout_probability <= 1.0:
            raise ValueError(
                f"dropout_probability must be in [0, 1], got {self.dropout_probability}"
            )
        low, high = self.dropout_duration_s = tuple(float(v) for v in self.dropout_duration_s)
        if not (math.isfinite(high) and 0.0 < low <= high):
            raise ValueError(
                f"dropout_duration_s must be (min, max) with 0 < min ≤ max seconds, "
                f"got {self.dropout_duration_s}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be non-negative, got {self.seed}")


class SimulatedTracker:
    """Turns true tool poses (tracker frame) into `TrackerReading`s; see the module doc."""

    def __init__(self, config: SimulatedTrackerConfig | None = None):
        self.config = config or SimulatedTrackerConfig()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget all frames; the next `update` starts the clock again at frame 0.
        ``seed`` replaces the config's seed (validated the same way)."""
        c = self.config
        if seed is not None:
            c = self.config = dataclasses.replace(c, seed=seed)
        self._period_s = 1.0 / c.rate_hz
        self._seed = int(c.seed)
        self._t0: float | None = None
        self._last_call_s = -math.inf
        self._next_frame = 0
        self._history: deque[tuple[float, dict[str, Pose | None]]] = deque()
        self._pending: deque[tuple[float, dict[str, ToolPose]]] = deque()
        self._dropout_until = np.full(len(c.tool_names), -math.inf)
        self._reading = TrackerReading(dict.fromkeys(c.tool_names, NO_SAMPLE), True, None, 0)

    @property
    def frames_measured(self) -> int:
        """Frames measured so far (delivered or still in flight)."""
        return self._next_frame

    def latest(self) -> TrackerReading:
        """The reading returned by the last `update` (no sample before the first frame)."""
        return self._reading

    def update(self, now_s: float, true_poses: Mapping[str, Pose | None]) -> TrackerReading:
        """Advance the tracker to ``now_s`` (s, any monotonic clock; non-decreasing).

        ``true_poses`` maps every tool name to its true pose at ``now_s`` in the tracker
        frame (a `Pose` or ``(position m, quaternion wxyz)``), or to None if the tool is out
        of view. Returns every tool's latest delivered frame; before the first frame has
        arrived (latency) a tool shows `NO_SAMPLE` (frame -1). Raises ValueError on a
        clock that goes back, an unknown or missing tool, or a NaN/zero pose.
        """
        now_s = float(now_s)
        if not math.isfinite(now_s) or now_s < self._last_call_s:
            raise ValueError(
                f"now_s must be finite and non-decreasing, got {now_s} after {self._last_call_s}"
            )
        self._history.append((now_s, self._checked(true_poses)))
        self._last_call_s = now_s
        if self._t0 is None:
            self._t0 = now_s
        c = self.config
        while (t_k := self._t0 + self._next_frame * self._period_s) <= now_s + _TIME_EPS_S:
            self._pending.append((t_k + c.latency_s, self._measure(self._next_frame, t_k)))
            self._next_frame += 1
        delivered = None
        while self._pending and self._pending[0][0] <= now_s + _TIME_EPS_S:
            delivered = self._pending.popleft()[1]
        if delivered is not None:
            self._reading = TrackerReading(delivered, True, None, 0)
        return self._reading

    def _checked(self, true_poses: Mapping[str, Pose | None]) -> dict[str, Pose | None]:
        names = self.config.tool_names
        unknown = set(true_poses) - set(names)
        missing = set(names) - set(true_poses)
        if unknown or missing:
            raise ValueError(
                f"true_poses must have exactly the tools {names}: unknown {sorted(unknown)}, "
                f"missing {sorted(missing)} (pass None for a tool out of view)"
            )
        return {
            name: None if pose is None else Pose.checked(*pose, name=f"true pose of {name}")
            for name, pose in true_poses.items()
        }

    def _pose_at(self, t_s: float) -> dict[str, Pose | None]:
        """Latest true poses passed at or before ``t_s``; drops older history."""
        history = self._history
        while len(history) > 1 and history[1][0] <= t_s + _TIME_EPS_S:
            history.popleft()
        return history[0][1]

    def _measure(self, frame: int, t_s: float) -> dict[str, ToolPose]:
        """Frame ``frame`` measured at ``t_s`` (arrives ``latency_s`` later)."""
        c = self.config
        n = len(c.tool_names)
        # One generator per frame: the draws depend only on (seed, frame), never on
        # the caller's loop rate or on which tools are visible.
        rng = np.random.default_rng((self._seed, frame))
        noise = rng.standard_normal((n, 6))
        start_dropout = rng.random(n) < c.dropout_probability
        durations = rng.uniform(*c.dropout_duration_s, size=n)
        starts = start_dropout & (t_s >= self._dropout_until)
        self._dropout_until = np.where(starts, t_s + durations, self._dropout_until)
        occluded = t_s < self._dropout_until
        position_noise = noise[:, :3] * (c.position_noise_m / math.sqrt(3.0))
        rotation_noise = noise[:, 3:] * (c.orientation_noise_rad / math.sqrt(3.0))
        true = self._pose_at(t_s)
        arrival_s = t_s + c.latency_s
        tools = {}
        for i, name in enumerate(c.tool_names):
            pose = true[name]
            if pose is None or occluded[i]:
                tools[name] = ToolPose(NAN_POSITION, NAN_QUATERNION, False, frame, arrival_s)
                continue
            quat = quaternion.multiply(_rotvec_quaternion(rotation_noise[i]), pose.quat)
            if quat[0] < 0.0:
                quat = -quat
            tools[name] = ToolPose(
                position_m=pose.position + position_noise[i],
                quaternion_wxyz=quat / np.linalg.norm(quat),
                visible=True,
                frame_number=frame,
                timestamp_s=arrival_s,
            )
        return tools


def _rotvec_quaternion(rotvec: np.ndarray) -> np.ndarray:
    """Scalar-first unit quaternion of a rotation vector (rad)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = 0.5 * angle
    return np.concatenate(([math.cos(half)], math.sin(half) / angle * rotvec))
