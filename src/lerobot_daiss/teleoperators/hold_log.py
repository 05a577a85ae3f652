"""The leader's log of arms going to hold: one line per onset, never one per frame.

A tool lost to the tracker (occluded, NaN, a stale sample after a latency spike) holds its
arm (`engagement.ArmEngagement`). `HoldLog.note` takes the arms that started holding in one
leader cycle and writes one WARNING line naming each tool and why, with the running count
of onsets. A tool flickering in and out of view would start a hold every other frame: an
onset within ``interval_s`` of the last line is counted but not logged, and the next line
says how many went unlogged.
"""

from __future__ import annotations

import logging
import math

INTERVAL_S = 1.0
"""Onsets closer than this (s, leader clock) to the last line are counted, not logged."""


class HoldLog:
    """Rate-limited onset lines for one leader."""

    def __init__(self, logger: logging.Logger, source: str, interval_s: float = INTERVAL_S):
        self._logger = logger
        self._source = source
        self._interval_s = interval_s
        self.onsets = 0
        """Arms that went from engaged to holding, summed over arms, since connect."""
        self.lines = 0
        """Lines written."""
        self._last_line_s = -math.inf
        self._unlogged = 0

    def note(self, now_s: float, reasons: dict[str, str]) -> None:
        """``reasons``: arm name → why it started holding this cycle (empty: nothing new);
        ``now_s``: the leader's clock (s)."""
        if not reasons:
            return
        self.onsets += len(reasons)
        if now_s - self._last_line_s < self._interval_s:
            self._unlogged += len(reasons)
            return
        tools = "; ".join(f"{arm} tool {reason}" for arm, reason in reasons.items())
        if len(reasons) == 1:
            holds = f"the {next(iter(reasons))} arm holds its last target"
        else:
            holds = f"the {' and '.join(reasons)} arms hold their last targets"
        unlogged = f", {self._unlogged} not logged since the last line" if self._unlogged else ""
        self._logger.warning(
            "%s: %s: %s (holds so far: %d%s); a tool seen again re-engages where its arm holds",
            self._source,
            tools,
            holds,
            self.onsets,
            unlogged,
        )
        self.lines += 1
        self._last_line_s = now_s
        self._unlogged = 0
