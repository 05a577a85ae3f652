"""The DAISS leader as a LeRobot Teleoperator: tracked tools → follower tool-tip targets.

`get_action` reads the latest tracker frame (NDI in a background thread, the emulated
tracker with the scripted clinician, or a replayed log), runs docking / hold / clutch per
tool (`ArmEngagement`) and returns the 14 follower targets through each arm's absolute
`ReferenceMapping`, each arm in its own base frame. A missing, NaN or stale tool, and an
unhealthy or silent tracker, hold that arm on its last target; each onset of a hold is one
log line (`hold_log`, rate-limited: a flickering tool gives a few lines, not one a frame).

The zero-reference comes from the follower: the leader reads the connected
`DaissFollower` of the same process (`follower_link`), which LeRobot's loops observe
before they ask the leader for an action. When the follower starts a new episode the
leader starts over: both tools dock again (and in sim, a new clinician takes the tools).
"""

from __future__ import annotations

import logging
import time
from functools import cached_property

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_daiss import features
from lerobot_daiss.control.reference_mapping import ReferenceMapping
from lerobot_daiss.robots import follower_link
from lerobot_daiss.teleoperators.config_daiss_leader import TOOL_NAMES, DaissLeaderConfig
from lerobot_daiss.teleoperators.engagement import ArmEngagement, EngagementState
from lerobot_daiss.teleoperators.hold_log import HoldLog
from lerobot_daiss.teleoperators.ndi_tracker import NO_SAMPLE, TrackerReading
from lerobot_daiss.teleoperators.tracker_log import ReplayTracker, TrackerLogWriter

logger = logging.getLogger(__name__)


class DaissLeader(Teleoperator):
    """Probe and needle leader tools (``--teleop.type=daiss_leader``)."""

    config_class = DaissLeaderConfig
    name = "daiss_leader"

    def __init__(self, config: DaissLeaderConfig):
        if config.id is None:
            config.id = "daiss"
        super().__init__(config)
        self.config = config
        self.arms = {
            name: ArmEngagement(
                ReferenceMapping(config.rotation(f"{name}_tracker_to_base"), config.scale),
                config.dock_still_s,
                config.dock_tolerance_m,
                config.stale_after_s,
            )
            for name in TOOL_NAMES
        }
        self._source = None
        self._log: TrackerLogWriter | None = None
        self._episode_start: int | None = None
        """The follower's episode start this leader has set up for (`FollowerSnapshot`)."""
        self._healthy = True
        self.last_reading: TrackerReading | None = None
        self.hold_log = HoldLog(logger, str(self))
        """Hold onsets of both arms (counted, logged once per onset)."""

    @cached_property
    def action_features(self) -> dict:
        return dict.fromkeys(features.action_names(), float)

    @cached_property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._source is not None

    @property
    def source(self):
        """Where tracker readings come from while connected: the `NDITrackerReader`, the
        `SimulatedOperator` (its ``tracker``) or the `ReplayTracker`; None otherwise."""
        return self._source

    @property
    def is_calibrated(self) -> bool:
        """The docking stand defines the zero-reference: nothing to calibrate."""
        return True

    def calibrate(self) -> None:
        """Nothing to do: docking the tools sets the mapping's zero-reference."""

    def configure(self) -> None:
        """Nothing to set beyond `connect`."""

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        c = self.config
        if c.backend == "ndi":
            from lerobot_daiss.teleoperators.ndi_tracker import NDITrackerConfig, NDITrackerReader

            reader = NDITrackerReader(
                NDITrackerConfig(
                    c.ndi.serial_port,
                    list(c.ndi.rom_files),
                    list(TOOL_NAMES),
                    c.ndi.silence_timeout_s,
                )
            )
            reader.connect()
            source = reader
        elif c.backend == "replay":
            source = ReplayTracker(c.replay.path, list(TOOL_NAMES))
        else:
            from lerobot_daiss.teleoperators.simulated_operator import SimulatedOperator

            source = SimulatedOperator(c)
        if c.log_path:
            self._log = TrackerLogWriter(c.log_path)
        self._source = source
        self._episode_start = None
        logger.info("%s connected (backend %s)", self, c.backend)

    @check_if_not_connected
    def get_action(self) -> dict:
        snapshot = follower_link.latest(self.config.follower_id)
        if snapshot is None:
            raise RuntimeError(
                "daiss_leader needs a connected daiss_follower in the same process (its pose is "
                "the mapping's zero-reference); observe the follower before asking for actions"
            )
        if snapshot.episode_start != self._episode_start:
            self._episode_start = snapshot.episode_start
            for arm in self.arms.values():
                arm.reset()
            if self.config.backend == "sim":
                self._source.start_episode(snapshot)
        reading, now_s = self._read(snapshot)
        self.last_reading = reading
        if self._log is not None:
            self._log.write(now_s, reading)
        if reading.healthy != self._healthy:
            self._healthy = reading.healthy
            if reading.healthy:
                logger.info("%s: tracker healthy again", self)
            else:
                logger.warning(
                    "%s: tracker %s: both arms hold their last targets", self, reading.error
                )
        targets = {}
        onsets = {}
        for name, follower_target in (
            ("probe", snapshot.probe_target),
            ("needle", snapshot.needle_target),
        ):
            tool = reading.tools.get(name, NO_SAMPLE) if reading.healthy else NO_SAMPLE
            arm = self.arms[name]
            before = arm.hold_onsets
            targets[name] = arm.update(tool, now_s, follower_target)
            if arm.hold_onsets != before:
                onsets[name] = arm.hold_reason
        if reading.healthy:  # an unhealthy tracker has its own line above
            self.hold_log.note(now_s, onsets)
        values = [*targets["probe"].as_vector(), *targets["needle"].as_vector()]
        return dict(zip(features.action_names(), map(float, values), strict=True))

    def _read(self, snapshot) -> tuple[TrackerReading, float]:
        if self.config.backend == "sim":
            engaged = all(a.state is not EngagementState.DOCKING for a in self.arms.values())
            return self._source.read(snapshot, engaged), snapshot.time_s
        now_s = time.monotonic()
        if self.config.backend == "replay":
            return self._source.latest(now_s), now_s
        return self._source.latest(), now_s

    @property
    @check_if_not_connected
    def procedure_done(self) -> bool:
        """``backend=sim``: the scripted clinician has finished this episode's procedure
        (needle placed, final hold over). Always False with a person (``ndi``) or a log
        (``replay``) holding the tools: only they know."""
        return self.config.backend == "sim" and self._source.done

    @property
    def engaged(self) -> bool:
        """Both tools docked at least once this episode and currently driving their arms."""
        return all(a.state is EngagementState.ENGAGED for a in self.arms.values())

    def send_feedback(self, feedback: dict) -> None:
        """The tools are passive: no feedback."""

    @check_if_not_connected
    def disconnect(self) -> None:
        if self.config.backend == "ndi":
            self._source.close()
        if self._log is not None:
            self._log.close()
            self._log = None
        self._source = None
