"""The scripted clinician as a leader operator: it holds the two tracked tools.

It looks at what the follower shows (the simulated ultrasound image and the measured poses,
through `follower_link`), decides where it wants the instruments
(`ScriptedClinician`), and moves the leader tools so that the leader's own mapping will
put them there: the inverse of the docking-time mapping. The tools are then seen through
a `SimulatedTracker` (rate, jitter, latency, dropouts), so the leader's whole path runs as
with a real operator and a real tracker. Until both arms are engaged the tools rest in
their docks.
"""

from __future__ import annotations

import numpy as np

from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
from lerobot_daiss.control.reference_mapping import ReferenceMapping
from lerobot_daiss.geometry import Pose
from lerobot_daiss.robots.follower_link import FollowerSnapshot
from lerobot_daiss.teleoperators.config_daiss_leader import TOOL_NAMES, DaissLeaderConfig
from lerobot_daiss.teleoperators.ndi_tracker import TrackerReading
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTracker

DOCK_POSES = {
    "probe": Pose(np.array([-0.1, 0.0, -1.0]), np.array([1.0, 0.0, 0.0, 0.0])),
    "needle": Pose(np.array([0.1, 0.0, -1.0]), np.array([1.0, 0.0, 0.0, 0.0])),
}
"""Where the docked tools rest in the tracker frame (m): a metre in front of the camera."""


class SimulatedOperator:
    """Tool poses from the scripted clinician, as the emulated tracker reports them."""

    def __init__(self, config: DaissLeaderConfig):
        self.config = config
        self.tracker = SimulatedTracker(config.sim.tracker)
        self._intent = {
            name: ReferenceMapping(config.rotation(f"{name}_tracker_to_base"), config.scale)
            for name in TOOL_NAMES
        }
        self.clinician: ScriptedClinician | None = None

    def start_episode(self, snapshot: FollowerSnapshot) -> None:
        """A new procedure: a fresh clinician, the tools back in their docks."""
        if snapshot.observation is None:
            raise RuntimeError(
                "teleop backend=sim needs robot backend=sim: the simulated clinician watches "
                "the simulated ultrasound image"
            )
        self.clinician = ScriptedClinician(seed=self.config.sim.seed + snapshot.episode)
        self.clinician.reset(snapshot.observation)
        self._intent["probe"].engage(DOCK_POSES["probe"], snapshot.probe_target)
        self._intent["needle"].engage(DOCK_POSES["needle"], snapshot.needle_target)
        self.tracker.reset(self.config.sim.tracker.seed + snapshot.episode)

    @property
    def done(self) -> bool:
        """The clinician has finished this episode's procedure (`ScriptedClinician.done`)."""
        return self.clinician is not None and self.clinician.done

    def read(self, snapshot: FollowerSnapshot, engaged: bool) -> TrackerReading:
        """The tracker's reading at the snapshot's (simulated) time; the clinician acts on
        the snapshot's observation only once the leader has engaged both arms."""
        if self.clinician is None:
            raise RuntimeError("SimulatedOperator.read before start_episode")
        if not engaged:
            hands = DOCK_POSES
        else:
            action = self.clinician.act(snapshot.observation)
            hands = {
                "probe": self._intent["probe"].leader_for(Pose(action[:3], action[3:7])),
                "needle": self._intent["needle"].leader_for(Pose(action[7:10], action[10:])),
            }
        return self.tracker.update(snapshot.time_s, hands)
