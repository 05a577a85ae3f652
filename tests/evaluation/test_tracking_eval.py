import json
import math

import numpy as np
import pytest

from lerobot_daiss.evaluation import tracking_eval
from lerobot_daiss.evaluation.tracking_eval import crossing_time

KEYS = {
    "position_error_mm_mean",
    "position_error_mm_std",
    "orientation_error_deg_mean",
    "orientation_error_deg_std",
    "latency_s_mean",
    "latency_s_std",
    "command_jitter_mm",
    "per_arm",
    "n_trials",
    "samples",
    "blocked_commands",
    "collisions",
}


@pytest.fixture(scope="module")
def default_run():
    return tracking_eval.evaluate(["--n-trials", "2", "--seed", "3"])


def test_main_prints_one_json_line(capsys):
    tracking_eval.main(["--n-trials", "1"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert KEYS <= set(summary)
    assert set(summary["per_arm"]) == {"probe", "needle"}
    assert summary["n_trials"] == 1 and summary["samples"] == 2


def test_default_tracking_is_sub_millimetre_with_a_positive_latency(default_run):
    s = default_run
    assert s["samples"] == 4 and s["collisions"] == 0 and s["blocked_commands"] == 0
    assert s["clamped_commands"] == 0
    # the 0.25 mm RMS tracker jitter reaches the command (no filter) ...
    assert 0.18 < s["command_jitter_mm"] < 0.32
    # ... and the follower lags it: a real, but sub-millimetre, error
    assert 0.05 < s["position_error_mm_mean"] < 0.6
    assert 0.0 < s["orientation_error_deg_mean"] < 0.2
    # tracker frame + target queue + IK/servo: tens of milliseconds, not zero
    assert 0.02 < s["latency_s_mean"] < 0.15
    for arm in ("probe", "needle"):
        assert math.isfinite(s["per_arm"][arm]["latency_s_mean"])


def test_without_jitter_the_follower_reaches_the_command_exactly():
    quiet = tracking_eval.evaluate(["--n-trials", "1", "--position-noise-mm", "0"])
    # orientation jitter remains: it moves the tip a little while the arm turns
    assert quiet["position_error_mm_mean"] < 0.15
    assert quiet["command_jitter_mm"] < 1e-9


def test_latency_measures_the_tracker_latency(default_run):
    slow = tracking_eval.evaluate(["--n-trials", "2", "--seed", "3", "--tracker-latency-s", "0.1"])
    # 0.015 s arrives one 60 Hz frame later, 0.1 s six frames later: +5/60 s
    added = slow["latency_s_mean"] - default_run["latency_s_mean"]
    assert added == pytest.approx(5 / 60, abs=0.02)


def test_filter_trades_jitter_for_latency(default_run):
    filtered = tracking_eval.evaluate(["--n-trials", "2", "--seed", "3", "--filter-hz", "3"])
    assert filtered["command_jitter_mm"] < 0.6 * default_run["command_jitter_mm"]
    assert filtered["position_error_mm_mean"] < default_run["position_error_mm_mean"]
    assert filtered["latency_s_mean"] > default_run["latency_s_mean"] + 0.02


def test_crossing_time_interpolates_and_reports_never():
    times = np.arange(5) * 0.1
    assert crossing_time(times, np.array([5.0, 3.0, 2.0, 0.0, 0.0])) == pytest.approx(0.25)
    assert crossing_time(times, np.array([0.5, 3.0, 2.0, 0.0, 0.0])) == 0.0
    assert math.isnan(crossing_time(times, np.full(5, 2.0)))


def test_bad_trial_count_is_a_usage_error():
    with pytest.raises(SystemExit):
        tracking_eval.evaluate(["--n-trials", "0"])
