"""`EpisodeAnnouncements`: lerobot-record's "Recording episode N" line, and nothing else."""

import logging

from lerobot_daiss.robots.episode_announcements import EpisodeAnnouncements


def record(msg, *args, name="root") -> logging.LogRecord:
    return logging.LogRecord(name, logging.INFO, __file__, 1, msg, args, None)


def test_only_the_announcement_line_is_taken_and_only_once():
    announcements = EpisodeAnnouncements()
    assert announcements.take() is None
    for line in ("Recording episode", "Recording episode 3 of 5", "Re-record episode"):
        assert announcements.filter(record(line))
    assert announcements.take() is None
    assert announcements.filter(record("Recording episode 3"))
    assert announcements.filter(record("Recording episode %d", 4))
    assert announcements.take() == 4, "the latest announcement"
    assert announcements.take() is None


def test_a_malformed_record_passes_through_without_raising():
    announcements = EpisodeAnnouncements()
    assert announcements.filter(record("Recording episode %d", "four", "five"))
    assert announcements.take() is None


def test_installed_it_hears_the_root_logger_while_connected(caplog):
    caplog.set_level(logging.INFO)
    announcements = EpisodeAnnouncements().install()
    logging.info("Recording episode 7")  # what LeRobot's log_say does
    announcements.remove()
    logging.info("Recording episode 8")
    assert announcements.take() == 7
    assert "Recording episode 8" in caplog.text, "records pass through unchanged"
