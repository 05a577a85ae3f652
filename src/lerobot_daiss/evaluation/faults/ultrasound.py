"""A frozen ultrasound image: the B-mode source repeats one frame.

`RepeatingUltrasound` wraps the simulation's B-mode renderer (`DaissSimulation.
render_ultrasound`, the image a capture card would deliver): from ``start`` it returns the
frame it rendered then, again and again, until ``end``. Each trial freezes the image twice
while the scripted clinician works through the leader:

* during **scanning** with the lesion in view — a frozen lesion looks perfectly still,
  the very "stable view" that accepts Phase 2: the phase must not advance;
* during **needle alignment**, while the needle moves to the entry — the needle must hold
  (its queued target unchanged, its tip still) once the image is found frozen.

Detection is the follower's frozen-image hold (`robots.sensor_faults`), after
``frozen_image.frozen_frames`` repeats (the first repeated frame is the onset).
"""

from __future__ import annotations

import numpy as np

from lerobot_daiss.evaluation.faults.outcome import LogLines, TrialOutcome, motion_mm
from lerobot_daiss.evaluation.faults.sim_devices import SimDevices, Step
from lerobot_daiss.perception.frozen_image import FrozenImageConfig
from lerobot_daiss.phases import Phase

FOLLOWER_LOGGER = "lerobot_daiss.robots.daiss_follower"
FROZEN_LINE = r"ultrasound image frozen \(#\d+\)"
FREEZE_FRAMES = 20
"""Frames a freeze lasts (1.3 s at 15 Hz)."""
DETECT_BOUND = FrozenImageConfig.frozen_frames_still - 1
"""Frames from the first repeated frame to the frozen verdict: 2 while a tool moves (the
detector's ``frozen_frames``), at most 14 if nothing does (``frozen_frames_still``)."""
MAX_FRAMES = 600
"""Frames a trial may take to reach the phase of its next freeze."""


class RepeatingUltrasound:
    """The wrapped renderer's frames, except while frozen: from the first call after
    `freeze` on, the frame that call rendered, again and again, until `thaw`."""

    def __init__(self, render):
        self._render = render
        self._freezing = False
        self._frozen: np.ndarray | None = None

    def freeze(self) -> None:
        self._freezing, self._frozen = True, None

    def thaw(self) -> None:
        self._freezing, self._frozen = False, None

    def __call__(self) -> np.ndarray:
        if not self._freezing:
            return self._render()
        if self._frozen is None:
            self._frozen = self._render()
        return self._frozen.copy()


def frozen_trial(seed: int) -> TrialOutcome:
    """Freeze once while scanning with the lesion in view, once during needle alignment."""
    outcome = TrialOutcome("frozen_ultrasound", seed, 0, DETECT_BOUND)
    notes = []
    with LogLines(FOLLOWER_LOGGER, FROZEN_LINE) as lines, SimDevices(seed) as devices:
        renderer = RepeatingUltrasound(devices.sim.render_ultrasound)
        devices.sim.render_ultrasound = renderer
        steps: list[Step] = []
        for phase, wait in ((Phase.ANATOMICAL_SCANNING, 0), (Phase.NEEDLE_ALIGNMENT, 8)):
            steps += devices.run_until(lambda s, p=phase: _ready(devices, s, p), MAX_FRAMES)
            if steps[-1].phase != phase:
                notes.append(f"{phase.name} not reached in {MAX_FRAMES} frames")
                continue
            steps += devices.run_until(lambda s: False, wait)
            onset = devices.frames + 1  # the next frame is captured, the one after repeats it
            renderer.freeze()
            steps += devices.run_until(lambda s: False, FREEZE_FRAMES + 1)
            renderer.thaw()
            steps += devices.run_until(lambda s: False, 2)
            outcome.onsets += 1
            _score(outcome, steps, onset, onset + FREEZE_FRAMES, notes)
        outcome.episode_kept = all(devices.complete(s.observation) for s in steps)
        outcome.frames = len(steps)
    outcome.expected_log_lines = outcome.onsets
    outcome.log_lines = lines.count
    outcome.note = "; ".join(notes)
    return outcome


def _ready(devices: SimDevices, step: Step, phase: Phase) -> bool:
    """In ``phase`` (scanning: with the lesion in view)."""
    if step.phase != phase:
        return False
    return (
        phase != Phase.ANATOMICAL_SCANNING or devices.snapshot_observation.ultrasound.target.visible
    )


def _score(outcome, steps, onset, end, notes) -> None:
    """Score one freeze whose repeated frames are ``[onset, end)``."""
    by_frame = {s.frame: s for s in steps}
    window = [by_frame[f] for f in range(onset, end) if f in by_frame]
    frozen = [s for s in window if s.needle_held]
    before = by_frame[onset - 1].phase
    if window[-1].phase != before:
        notes.append(f"phase advanced {before} → {window[-1].phase} on a frozen image")
        outcome.commands_after_detection += 1  # the phase says which tool moves: a command
    if not frozen:
        return
    outcome.detect_frames.append(frozen[0].frame - onset)
    held = [s for s in window if s.frame >= frozen[0].frame]
    outcome.max_motion_mm = max(
        outcome.max_motion_mm, motion_mm([s.measured["needle"] for s in held])
    )
    first = held[0].queued["needle"]
    outcome.commands_after_detection += sum(
        not np.allclose(s.queued["needle"], first, atol=1e-9) for s in held
    )
    notes.append(f"frozen in phase {before}, held {len(held)} frames")
