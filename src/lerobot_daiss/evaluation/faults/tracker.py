"""Tracker faults: latency spikes and bursts of dropouts, on the leader's real tracker path.

`FaultyTracker` wraps the `SimulatedTracker` the leader's simulated operator reads (the
scripted clinician's tool poses → emulated Polaris → `DaissLeader`):

* a **latency spike** ``[start, end)``: no new frame arrives; the reading stays the one
  delivered just before the spike, so its samples age (as the NDI reader's latest sample
  does while the device is late); afterwards the current reading again;
* a **dropout burst**: runs of frames in which the chosen tools are lost, separated by
  single frames in which they flicker back into view — either as the NDI reader reports a
  lost tool (NaN pose, ``visible=False``) or as a corrupted frame (NaN position flagged
  visible).

The leader must hold each affected arm on its last target — after a spike, once the sample
is older than ``stale_after_s`` (0.1 s: 2 frames at 15 Hz); for a dropout, at once — and
log one line per spike or burst (its flickers are rate-limited, `teleoperators.hold_log`).
Onsets start after both tools have docked, while the clinician moves the probe.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from lerobot_daiss.evaluation.faults.outcome import LogLines, TrialOutcome, motion_mm
from lerobot_daiss.evaluation.faults.sim_devices import ARMS, SimDevices, Step
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig
from lerobot_daiss.teleoperators.engagement import EngagementState
from lerobot_daiss.teleoperators.ndi_tracker import NAN_POSITION, NAN_QUATERNION, ToolPose

LEADER_LOGGER = "lerobot_daiss.teleoperators.daiss_leader"
HOLD_LINE = r"holds so far: \d+"
SPIKE_S = (0.3, 1.0)
"""Range of a latency spike's length (s)."""
SETTLE_FRAMES = 15
"""Frames run after the last fault of a trial."""
STALE_FRAMES = math.ceil(DaissLeaderConfig.stale_after_s * SimulationConfig.policy_rate_hz)
"""Frames a frozen sample takes to be older than the leader's ``stale_after_s`` (2)."""


@dataclass(frozen=True)
class Dropout:
    """Frames ``[start, end)`` in which ``tools`` are lost; ``corrupt``: a NaN pose flagged
    visible instead of the NDI reader's invisible NaN."""

    start: int
    end: int
    tools: tuple[str, ...]
    corrupt: bool = False


class FaultyTracker:
    """A `SimulatedTracker` with latency spikes and dropouts, scheduled in leader frames.

    ``frame_s`` converts the leader's clock (the follower's simulated time) to frames:
    frame *k* is read at ``k · frame_s``.
    """

    def __init__(self, tracker, frame_s: float):
        self.tracker = tracker
        self.frame_s = frame_s
        self.spikes: list[tuple[int, int]] = []
        self.dropouts: list[Dropout] = []
        self._delivered = None
        self._held = None

    def reset(self, seed: int | None = None) -> None:
        self.tracker.reset(seed)

    def latest(self):
        return self._delivered if self._delivered is not None else self.tracker.latest()

    def update(self, now_s: float, true_poses):
        reading = self.tracker.update(now_s, true_poses)
        frame = round(now_s / self.frame_s)
        if any(start <= frame < end for start, end in self.spikes):
            if self._held is None:
                self._held = self._delivered if self._delivered is not None else reading
            return self._held
        self._held = None
        lost = [d for d in self.dropouts if d.start <= frame < d.end]
        if lost:
            tools = dict(reading.tools)
            for dropout in lost:
                for name in dropout.tools:
                    tools[name] = _lost(tools[name], now_s, dropout.corrupt)
            reading = dataclasses.replace(reading, tools=tools)
        self._delivered = reading
        return reading


def _lost(tool: ToolPose, now_s: float, corrupt: bool) -> ToolPose:
    if corrupt:
        return ToolPose(NAN_POSITION, tool.quaternion_wxyz, True, tool.frame_number, now_s)
    return ToolPose(NAN_POSITION, NAN_QUATERNION, False, tool.frame_number, now_s)


def _install(devices: SimDevices) -> FaultyTracker:
    operator = devices.teleop.source
    faulty = FaultyTracker(
        operator.tracker, 1.0 / devices.robot.config.sim.simulation.policy_rate_hz
    )
    operator.tracker = faulty
    return faulty


def _engage(devices: SimDevices) -> list[Step]:
    steps = devices.run_until(lambda s: devices.engaged, 120)
    if not devices.engaged:
        raise RuntimeError("the leader tools did not dock within 120 frames")
    return steps


def _holds(steps: list[Step], start: int, end: int, arms) -> tuple[list[int], float, int]:
    """For a fault in frames ``[start, end)`` of the arms ``arms``: the detection (frames
    from ``start`` until every one of them held; none if one never did), the largest
    motion (mm) of a held arm from its hold's first frame to its last, and the held frames
    whose queued target differs from the one queued at the hold's first frame."""
    by_frame = {s.frame: s for s in steps}
    detect, motion, changed = [], 0.0, 0
    for arm in arms:
        window = [by_frame[f] for f in range(start, end) if f in by_frame]
        held = [s for s in window if s.leader[arm] is EngagementState.HOLDING]
        if not held:
            return [], motion, changed
        detect.append(held[0].frame - start)
        for segment in _segments(held):
            positions = [s.measured[arm] for s in segment]
            motion = max(motion, motion_mm(positions))
            first = segment[0].queued[arm]
            changed += sum(not np.allclose(s.queued[arm], first, atol=1e-9) for s in segment)
    return [max(detect)], motion, changed


def _segments(held: list[Step]) -> list[list[Step]]:
    """Consecutive frames of ``held``, each a hold."""
    segments = [[held[0]]]
    for s in held[1:]:
        if s.frame == segments[-1][-1].frame + 1:
            segments[-1].append(s)
        else:
            segments.append([s])
    return segments


def latency_trial(seed: int, spikes: int = 2) -> TrialOutcome:
    """``spikes`` latency spikes of 0.3–1.0 s while the clinician moves the probe."""
    rng = np.random.default_rng((seed, 1))
    outcome = TrialOutcome("tracker_latency", seed, spikes, STALE_FRAMES, expected_log_lines=spikes)
    with LogLines(LEADER_LOGGER, HOLD_LINE) as lines, SimDevices(seed) as devices:
        steps = _engage(devices)
        faulty = _install(devices)
        rate = devices.robot.config.sim.simulation.policy_rate_hz
        start = devices.frames + int(rng.integers(3, 10))
        for _ in range(spikes):
            length = round(rng.uniform(*SPIKE_S) * rate)
            faulty.spikes.append((start, start + length))
            start += length + int(rng.integers(20, 30))
        last = faulty.spikes[-1][1] + SETTLE_FRAMES
        steps += devices.run_until(lambda s: s.frame >= last, last)
        for start, end in faulty.spikes:
            detect, motion, changed = _holds(steps, start, end, ARMS)
            outcome.detect_frames += detect
            outcome.max_motion_mm = max(outcome.max_motion_mm, motion)
            outcome.commands_after_detection += changed
        outcome.episode_kept = all(devices.complete(s.observation) for s in steps)
        outcome.frames = len(steps)
    outcome.log_lines = lines.count
    return outcome


def dropout_trial(seed: int, bursts: int = 2) -> TrialOutcome:
    """``bursts`` bursts of dropouts (2–4 lost frames, a 1-frame flicker, 2–4 lost, a
    flicker, 2–4 lost) of the probe tool, the needle tool or both."""
    rng = np.random.default_rng((seed, 2))
    outcome = TrialOutcome("tracker_dropout", seed, bursts, 0, expected_log_lines=bursts)
    with LogLines(LEADER_LOGGER, HOLD_LINE) as lines, SimDevices(seed) as devices:
        steps = _engage(devices)
        faulty = _install(devices)
        start = devices.frames + int(rng.integers(3, 10))
        plan = []
        for burst in range(bursts):
            tools = [("probe",), ("needle",), ("probe", "needle")][int(rng.integers(3))]
            corrupt = burst % 2 == 1  # the NDI reader's lost tool, then a corrupted frame
            frame = start
            for _ in range(3):
                length = int(rng.integers(2, 5))
                faulty.dropouts.append(Dropout(frame, frame + length, tools, corrupt))
                frame += length + 1  # one frame seen between runs: the flicker
            plan.append((start, frame - 1, tools, corrupt))
            start = frame + int(rng.integers(25, 35))  # > 1 s apart: one line per burst
        last = plan[-1][1] + SETTLE_FRAMES
        steps += devices.run_until(lambda s: s.frame >= last, last)
        for start, end, tools, _ in plan:
            detect, motion, changed = _holds(steps, start, end, tools)
            outcome.detect_frames += detect
            outcome.max_motion_mm = max(outcome.max_motion_mm, motion)
            outcome.commands_after_detection += changed
        outcome.episode_kept = all(devices.complete(s.observation) for s in steps)
        outcome.frames = len(steps)
        outcome.note = ", ".join(
            f"{'+'.join(t)} from frame {s}{' (NaN flagged visible)' if c else ''}"
            for s, _, t, c in plan
        )
    outcome.log_lines = lines.count
    return outcome
