"""LeRobot's "control loop is running slower" warning, said once for a simulated robot.

LeRobot's loops (`lerobot.utils.cycle_timer.CycleTimer`) warn on every group of ticks whose
work exceeds ``1/fps``: on real arms a late tick is a late command and a dropped frame. The
follower's ``sim`` backend runs on simulated time instead: each ``send_action`` advances the
simulation by exactly one frame, so a slow tick (CPU contention, video encoding on the other
core) only costs wall-clock time; no frame is lost and the control is unchanged. While a sim
follower is connected, `SlowLoopNotice` turns the per-tick warning into one explanation and
a count at the end.
"""

from __future__ import annotations

import logging
import re

CYCLE_TIMER_LOGGER = "lerobot.utils.cycle_timer"
SLOW_LOOP_MESSAGE = "Control loop is running slower"
_ACHIEVED_RATE = re.compile(r"\(([\d.]+ Hz)\)")

logger = logging.getLogger(__name__)


class SlowLoopNotice(logging.Filter):
    """A filter on LeRobot's cycle-timer logger: the first slow-loop warning becomes one
    explanatory line, the rest are counted (`suppressed`)."""

    def __init__(self) -> None:
        super().__init__()
        self.suppressed = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if SLOW_LOOP_MESSAGE not in record.getMessage():
            return True
        if self.suppressed == 0:
            logger.info(
                "LeRobot's loop ran slower than its fps (%s). On the sim backend each "
                "send_action is one frame of simulated time: no frame is dropped and the "
                "control is unaffected, only the wall clock runs longer. Further slow-loop "
                "warnings are counted, not printed; for real-time pace free a core "
                "(OMP_NUM_THREADS=1, no other heavy process).",
                rate.group(1) if (rate := _ACHIEVED_RATE.search(record.getMessage())) else "?",
            )
        self.suppressed += 1
        return False

    def install(self) -> SlowLoopNotice:
        logging.getLogger(CYCLE_TIMER_LOGGER).addFilter(self)
        return self

    def remove(self) -> None:
        """Take the filter off and say how many warnings it held back."""
        logging.getLogger(CYCLE_TIMER_LOGGER).removeFilter(self)
        if self.suppressed:
            logger.info("%d slow-loop warnings were not printed (sim time)", self.suppressed)
