"""examples/paper_figures.py draws Figs. 6-7 from the traces it measures, and its CSV holds
exactly the plotted data."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_daiss.evaluation.tracking_eval import DWELL_S, MOVE_S

SCRIPT = Path(__file__).parents[2] / "examples" / "paper_figures.py"


@pytest.fixture(scope="module")
def figures():
    spec = importlib.util.spec_from_file_location("paper_figures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_one_trial_gives_both_figures_and_the_csv_of_what_they_show(figures, tmp_path, monkeypatch):
    monkeypatch.setattr(
        sys, "argv", ["paper_figures.py", "--out", str(tmp_path), "--n-trials", "1"]
    )
    figures.main()
    for name in ("fig6_translation.png", "fig7_rotation.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with (tmp_path / "tracking_traces.csv").open() as f:
        rows = list(csv.DictReader(f))
    ticks = round((MOVE_S + DWELL_S) * 60)  # one row per 60 Hz tick of the move and dwell
    assert [r["arm"] for r in rows] == ["probe"] * ticks + ["needle"] * ticks
    probe = np.array(
        [
            [float(r[f"{k}_{a}_mm"]) for a in "xyz"]
            for k in ("command", "measured")
            for r in rows[:ticks]
        ]
    ).reshape(2, ticks, 3)
    # Both start at the first command (the reference), the trial moves 10-30 mm, and the
    # measured arm ends on its command (steady-state error ~0.1 mm; 1 mm is 10x that).
    assert np.allclose(probe[0, 0], 0.0, atol=1e-9)
    assert 10.0 - 1.0 <= np.linalg.norm(probe[0, -1]) <= 30.0 + 1.0
    assert np.linalg.norm(probe[1, -1] - probe[0, -1]) < 1.0
