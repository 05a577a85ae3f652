"""What a connected `DaissFollower` shows the `DaissLeader` running in the same process.

LeRobot's record, teleoperate and replay loops hand the teleoperator nothing of the robot,
but the DAISS leader needs two things from its follower:

* the follower's **zero-reference pose** when the leader tools are docked (the absolute
  mapping starts from it; docs/architecture.md), and its current targets for a clutch;
* in simulation, what the simulated clinician **looks at**: the latest observation,
  ultrasound image included, and when a new episode (a new phantom) begins.

The follower publishes a `FollowerSnapshot` on every observation; the leader reads the
latest one. Both run in the loop's thread, so a plain dict is enough.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot_daiss.geometry import Pose


@dataclass(frozen=True)
class FollowerSnapshot:
    """The follower as of its latest observation."""

    probe: Pose
    """Measured probe tool-tip pose, FR3 base frame."""
    needle: Pose
    """Measured needle tool-tip pose, Panda base frame."""
    probe_target: Pose
    """Target the probe arm is heading to or holding (FR3 base)."""
    needle_target: Pose
    """Target the needle arm is heading to or holding (Panda base)."""
    episode: int
    """Index of the current episode (sim: its seed is ``robot.sim.seed + episode``)."""
    time_s: float
    """When it was observed (s): simulated time in sim, host ``time.monotonic()`` on
    hardware. A leader times its tracker samples on this clock."""
    observation: Any = None
    """Simulation only: the `lerobot_daiss.sim.simulation.Observation` of this frame."""
    episode_start: int = 0
    """Episode starts since connect: changes whenever a new procedure begins (sim: a new
    phantom, or the current one restarted)."""


_snapshots: dict[str, FollowerSnapshot] = {}


def publish(robot_id: str, snapshot: FollowerSnapshot) -> None:
    _snapshots[robot_id] = snapshot


def withdraw(robot_id: str) -> None:
    """The follower disconnected."""
    _snapshots.pop(robot_id, None)


def latest(robot_id: str | None = None) -> FollowerSnapshot | None:
    """The snapshot of follower ``robot_id``; with None, of the only connected follower.

    Returns None while no follower has observed yet. Raises ValueError when ``robot_id``
    is None and several followers are connected (name one with ``follower_id``).
    """
    if robot_id is not None:
        return _snapshots.get(robot_id)
    if len(_snapshots) > 1:
        raise ValueError(
            f"several DAISS followers are connected ({sorted(_snapshots)}); "
            "set the leader's follower_id to one of them"
        )
    return next(iter(_snapshots.values()), None)
