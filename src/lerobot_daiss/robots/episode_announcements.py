"""LeRobot's episode announcements, the one episode signal a sim follower gets from its loops.

``lerobot-record`` (and ``lerobot-rollout``'s episodic strategy) begin every recorded episode
with ``log_say(f"Recording episode {dataset.num_episodes}")``: one INFO line on the root
logger, the dataset's index of the episode about to be recorded. Between episodes they call
nothing on a Robot other than LeRobot's own `SimRobot` (`lerobot.robots.start_episode` resets
only that one), and the leader is told nothing either. `EpisodeAnnouncements` is a filter on
the root logger that notes the index of the latest announcement, for the follower to start
that episode at its next observation; it lets every record through unchanged.

LeRobot's ``init_logging`` enables the root logger for INFO; a root logger set above INFO
drops the announcements (and every episode then continues one procedure).
"""

from __future__ import annotations

import logging
import re

ANNOUNCEMENT = re.compile(r"Recording episode (\d+)")


class EpisodeAnnouncements(logging.Filter):
    """Notes the latest "Recording episode N" line logged on the root logger."""

    def __init__(self) -> None:
        super().__init__()
        self._pending: int | None = None

    def filter(self, record: logging.LogRecord) -> bool:
        try:
            message = record.getMessage()
        except (TypeError, ValueError):  # a malformed record is its logger's to report
            return True
        match = ANNOUNCEMENT.fullmatch(message)
        if match:
            self._pending = int(match[1])
        return True

    def take(self) -> int | None:
        """The index announced since the last `take`, or None."""
        pending, self._pending = self._pending, None
        return pending

    def install(self) -> EpisodeAnnouncements:
        logging.getLogger().addFilter(self)
        return self

    def remove(self) -> None:
        logging.getLogger().removeFilter(self)
