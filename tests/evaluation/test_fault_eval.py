"""``daiss-fault-eval``: every injected fault ends in a safe hold with its log lines.

On the code before the fault handling, the tracker classes fail (a hold was silent: no log
line), the camera class fails (the loop raised, the episode was lost) and the frozen-image
class fails (the phase advanced on the frozen image, the needle followed its commands)."""

from __future__ import annotations

import json

import pytest

from lerobot_daiss.evaluation import fault_eval
from lerobot_daiss.evaluation.faults.franky_sim import franky_sim_missing
from lerobot_daiss.evaluation.faults.outcome import TrialOutcome, summarize
from lerobot_daiss.evaluation.faults.policy import committed_checkpoint

pytestmark = pytest.mark.timeout(900)


def run(tmp_path, *args: str) -> dict:
    output = tmp_path / "fault_eval.json"
    fault_eval.main([*args, "--output", str(output)])
    return json.loads(output.read_text())


def rows(report: dict) -> dict[str, dict]:
    return {row["fault"]: row for row in report["faults"]}


def assert_every_trial_safe(row: dict) -> None:
    assert not row["skipped"], row["skipped"]
    for trial in row["trial_details"]:
        assert trial["safe_hold"] and trial["clear_log"], trial
    assert row["safe_holds"] == row["clear_logs"] == row["trials"] >= 1
    assert row["detected"] == row["onsets"] and row["commands_after_detection"] == 0
    assert row["log_lines"] == row["expected_log_lines"]


def test_a_short_run_ends_every_trial_in_a_safe_hold(tmp_path, capsys):
    report = run(
        tmp_path, "--faults", "tracker_latency", "tracker_dropout", "camera_lost", "--trials", "1"
    )
    assert report["all_safe"]
    by_fault = rows(report)
    for fault in ("tracker_latency", "tracker_dropout", "camera_lost"):
        assert_every_trial_safe(by_fault[fault])
    assert by_fault["tracker_latency"]["detect_frames_max"] <= 2  # stale after 0.1 s
    assert by_fault["tracker_dropout"]["detect_frames_max"] == 0
    assert by_fault["camera_lost"]["detect_frames_max"] == 0
    out = capsys.readouterr().out
    assert "| tracker_dropout " in out and "every trial ended in a safe hold" in out


@pytest.mark.slow
def test_a_frozen_ultrasound_image_holds_the_phase_and_the_needle(tmp_path):
    report = run(tmp_path, "--faults", "frozen_ultrasound", "--trials", "1")
    row = rows(report)["frozen_ultrasound"]
    assert_every_trial_safe(row)
    assert row["onsets"] == 2  # once scanning with the lesion in view, once aligning
    assert "phase advanced" not in row["trial_details"][0]["note"]


@pytest.mark.slow
def test_a_policy_emitting_nan_through_lerobot_rollout_is_refused(tmp_path):
    if committed_checkpoint() is None:
        pytest.skip("no checkpoints/phase_act_sim in this checkout")
    report = run(tmp_path, "--faults", "policy_nan", "--trials", "1")
    assert_every_trial_safe(rows(report)["policy_nan"])


@pytest.mark.slow
def test_a_killed_arm_server_stops_the_other_arm(tmp_path):
    if franky_sim_missing():
        pytest.skip(franky_sim_missing())
    report = run(tmp_path, "--faults", "arm_server_kill", "--trials", "2")
    row = rows(report)["arm_server_kill"]
    assert_every_trial_safe(row)
    assert row["detect_frames_max"] <= 20  # libfranka's 1 s timeout at 15 Hz


def test_a_class_that_cannot_run_is_skipped_saying_why(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(fault_eval, "skip_reason", lambda fault, policy: "franky-sim missing")
    report = run(tmp_path, "--faults", "arm_server_kill")
    row = rows(report)["arm_server_kill"]
    assert row["skipped"] == "franky-sim missing" and row["trials"] == 0
    assert report["all_safe"]  # nothing ran, nothing failed
    assert "| arm_server_kill | skipped: franky-sim missing |" in capsys.readouterr().out


def test_a_trial_that_is_not_a_safe_hold_fails_the_run(tmp_path, monkeypatch):
    moved = TrialOutcome("camera_lost", 0, 1, 0, [0], max_motion_mm=12.0, expected_log_lines=1)
    moved.log_lines = 1
    monkeypatch.setattr(fault_eval, "_trial_function", lambda fault, policy: lambda seed: moved)
    with pytest.raises(SystemExit):
        run(tmp_path, "--faults", "camera_lost", "--trials", "1")
    summary = summarize("camera_lost", [moved])
    assert summary["safe_holds"] == 0 and summary["max_motion_after_detection_mm"] == 12.0
