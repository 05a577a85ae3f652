"""Run a CLI with one slow follower frame, as CPU contention or video encoding causes.

``python slow_frame.py CALL SLEEP_S MODULE:FUNCTION [ARGS...]`` makes the ``CALL``-th
`DaissFollower.get_observation` of the process wait ``SLEEP_S`` seconds (wall clock) before
it observes, then runs ``MODULE:FUNCTION`` with ``ARGS`` as its command line.
"""

from __future__ import annotations

import importlib
import sys
import time

from lerobot_daiss.robots.daiss_follower import DaissFollower


def slow_down(call: int, sleep_s: float) -> None:
    """Make the ``call``-th observation of any `DaissFollower` wait ``sleep_s`` (s)."""
    observe = DaissFollower.get_observation
    calls = 0

    def get_observation(self):
        nonlocal calls
        calls += 1
        if calls == call:
            time.sleep(sleep_s)
        return observe(self)

    DaissFollower.get_observation = get_observation


if __name__ == "__main__":
    call, sleep_s, entry, *args = sys.argv[1:]
    slow_down(int(call), float(sleep_s))
    module, function = entry.split(":")
    sys.argv = [entry, *args]
    getattr(importlib.import_module(module), function)()
