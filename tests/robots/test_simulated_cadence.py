import logging

from lerobot_daiss.robots.simulated_cadence import CYCLE_TIMER_LOGGER, SlowLoopNotice

SLOW = (
    "Control loop is running slower (11.8 Hz) than the target FPS (15 Hz). Dataset frames "
    "might be dropped and robot control might be unstable."
)


def test_slow_loop_warnings_become_one_explanation_and_a_count(caplog):
    timer_logger = logging.getLogger(CYCLE_TIMER_LOGGER)
    caplog.set_level(logging.INFO)
    notice = SlowLoopNotice().install()
    try:
        for _ in range(5):
            timer_logger.warning(SLOW)
        timer_logger.warning("Cadence summary")  # other cycle-timer lines pass
    finally:
        notice.remove()
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert [r.getMessage() for r in warnings] == ["Cadence summary"]
    explained = [r.getMessage() for r in caplog.records if "simulated time" in r.getMessage()]
    assert len(explained) == 1 and "11.8 Hz" in explained[0]
    assert notice.suppressed == 5
    assert any("5 slow-loop warnings" in r.getMessage() for r in caplog.records)

    caplog.clear()
    timer_logger.warning(SLOW)  # removed: LeRobot's warning is back for other robots
    assert [r.getMessage() for r in caplog.records] == [SLOW]


def test_a_reworded_warning_is_still_held_back_without_an_error(caplog):
    caplog.set_level(logging.INFO)
    notice = SlowLoopNotice().install()
    try:
        logging.getLogger(CYCLE_TIMER_LOGGER).warning("Control loop is running slower than fps")
    finally:
        notice.remove()
    assert notice.suppressed == 1
    assert not [r for r in caplog.records if r.levelno == logging.WARNING]


def test_the_sim_follower_installs_the_notice_only_while_connected():
    from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
    from lerobot_daiss.robots.daiss_follower import DaissFollower

    timer_logger = logging.getLogger(CYCLE_TIMER_LOGGER)
    robot = DaissFollower(DaissFollowerConfig(id="cadence_test"))
    robot.connect(calibrate=False)
    try:
        assert any(isinstance(f, SlowLoopNotice) for f in timer_logger.filters)
    finally:
        robot.disconnect()
    assert not any(isinstance(f, SlowLoopNotice) for f in timer_logger.filters)
