import json

import pytest

from lerobot_daiss.evaluation import safety_eval
from lerobot_daiss.evaluation.safety_eval import run_manoeuvres

KEYS = {
    "collisions",
    "min_clearance_mm",
    "commanded_min_clearance_mm",
    "min_tool_gap_mm",
    "commanded_min_tool_gap_mm",
    "by_kind",
    "blocked_commands",
    "clamped_commands",
    "manoeuvres",
    "violating_manoeuvres",
    "violating_blocked",
    "max_workspace_overshoot_mm",
    "stuck_manoeuvres",
}
CLEARANCE_MM = 10.0
CROSSOVERS = ("crossover", "probe_sweep", "needle_sweep")


def test_main_prints_one_json_line(capsys):
    safety_eval.main(["--n-manoeuvres", "1", "--seed", "2"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert KEYS <= set(summary)
    assert summary["manoeuvres"] == 1 and sum(summary["kinds"].values()) == 1


def test_without_the_gate_crossovers_interpenetrate_and_collide():
    s = run_manoeuvres(4, seed=0, gate=False, kinds=CROSSOVERS)
    assert s["violating_manoeuvres"] == 4
    assert s["blocked_commands"] == 0 and s["violating_blocked"] == 0
    assert s["min_clearance_mm"] < -20.0  # the cylinders overlap by centimetres
    assert s["collisions"] > 0


def test_the_gate_blocks_every_crossover_and_releases_the_arms():
    s = run_manoeuvres(4, seed=0, kinds=CROSSOVERS)
    assert s["violating_manoeuvres"] == 4 and s["violating_blocked"] == 4
    assert s["blocked_commands"] > 0
    assert s["stuck_manoeuvres"] == 0  # both arms get home once the leaders do


def test_gated_crossovers_do_not_collide():
    """A blocked arm resumes from where it holds (its queue restarts there), so it can
    never be released on the far side of the other arm. The gate sweeps the targets over
    the measured lag, so the measured arms, not only their targets, keep c."""
    s = run_manoeuvres(4, seed=0, kinds=CROSSOVERS)
    assert s["violating_blocked"] == s["violating_manoeuvres"] == 4
    assert s["collisions"] == 0
    assert CLEARANCE_MM <= s["min_clearance_mm"] < CLEARANCE_MM + 8.0
    assert s["commanded_min_clearance_mm"] >= CLEARANCE_MM - 1e-9
    assert s["stuck_manoeuvres"] == 0


def test_gated_shaft_sweeps_keep_the_needle_off_the_probe():
    """The needle tilted towards the probe, its shaft swept across the probe's head or body:
    blocked, no contact, the measured arm cylinders keep c and the tools do not touch."""
    s = run_manoeuvres(2, seed=0, kinds=("shaft_sweep",))
    assert s["kinds"]["shaft_sweep"] == 2 and set(s["by_kind"]) == {"shaft_sweep"}
    assert s["violating_blocked"] == s["violating_manoeuvres"] == 2
    assert s["collisions"] == 0
    assert s["min_clearance_mm"] >= CLEARANCE_MM
    assert s["min_tool_gap_mm"] >= 0.0
    assert s["stuck_manoeuvres"] == 0


def test_without_the_gate_a_shaft_sweep_runs_the_shaft_into_the_probe():
    s = run_manoeuvres(1, seed=0, gate=False, kinds=("shaft_sweep",))
    assert s["blocked_commands"] == 0
    assert s["min_tool_gap_mm"] < 0.0 or s["min_clearance_mm"] < 0.0  # through the probe
    assert s["collisions"] > 0


def test_excursions_are_clamped_to_the_workspace():
    s = run_manoeuvres(2, seed=1, kinds=("excursion",))
    assert s["clamped_commands"] > 0
    assert s["violating_manoeuvres"] == 0 and s["blocked_commands"] == 0
    assert s["collisions"] == 0 and s["stuck_manoeuvres"] == 0
    # targets are saturated on the faces; the follower overshoots them by millimetres only
    assert s["max_workspace_overshoot_mm"] < 8.0


def test_unknown_manoeuvre_kind_is_rejected():
    with pytest.raises(ValueError, match="kinds"):
        run_manoeuvres(1, kinds=("somersault",))
