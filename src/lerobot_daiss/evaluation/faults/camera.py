"""A camera lost mid-episode in the simulation: its read raises from one frame on.

`FailingCamera` wraps the simulation's render call of one camera — `DaissScene.render` for
a wrist or the overhead camera, `DaissSimulation.render_ultrasound` for the ultrasound —
and raises, as a LeRobot camera's read does when its device stops delivering, once
`lose` has been called. Each trial loses one camera while the clinician moves the probe.

The follower must keep the loop going (complete observations, the failed camera's last
image repeated), hold both arms — every command refused — from the failing frame on, and
log one error line.
"""

from __future__ import annotations

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.evaluation.faults.outcome import LogLines, TrialOutcome, motion_mm
from lerobot_daiss.evaluation.faults.sim_devices import ARMS, SimDevices

FOLLOWER_LOGGER = "lerobot_daiss.robots.daiss_follower"
CAMERA_LINE = r"camera fault #\d+"
AFTER_FRAMES = 20
"""Frames run after the camera is lost."""


class CameraLost(TimeoutError):
    """What the wrapped camera raises: no frame within its timeout."""


class FailingCamera:
    """A render callable that raises `CameraLost` for ``camera`` once `lose` is called.

    ``render`` is `DaissScene.render` (``camera`` one of its names: called with it) or, for
    ``camera == "ultrasound"``, `DaissSimulation.render_ultrasound` (called without)."""

    def __init__(self, render, camera: str):
        self._render = render
        self.camera = camera
        self.lost = False

    def lose(self) -> None:
        self.lost = True

    def __call__(self, *args, **kwargs) -> np.ndarray:
        name = self.camera if self.camera == "ultrasound" else (args[0] if args else None)
        if self.lost and name == self.camera:
            raise CameraLost(f"camera {self.camera!r}: no frame within 200 ms (device gone)")
        return self._render(*args, **kwargs)


def camera_trial(seed: int, camera: str | None = None) -> TrialOutcome:
    """Lose ``camera`` (by default the seed's turn of the four) 5–25 frames after docking."""
    camera = camera or features.IMAGE_KEYS[seed % len(features.IMAGE_KEYS)]
    rng = np.random.default_rng((seed, 3))
    outcome = TrialOutcome("camera_lost", seed, 1, 0, expected_log_lines=1, note=camera)
    with LogLines(FOLLOWER_LOGGER, CAMERA_LINE) as lines, SimDevices(seed) as devices:
        sim = devices.sim
        if camera == "ultrasound":
            failing = sim.render_ultrasound = FailingCamera(sim.render_ultrasound, camera)
        else:
            failing = sim.scene.render = FailingCamera(sim.scene.render, camera)
        steps = devices.run_until(lambda s: devices.engaged, 120)
        steps += devices.run_until(lambda s: False, int(rng.integers(5, 25)))
        onset = devices.frames
        failing.lose()
        try:
            steps += devices.run_until(lambda s: False, AFTER_FRAMES)
        except Exception as exc:  # the old follower: the loop ends, the episode is lost
            outcome.episode_kept = False
            outcome.note += f": the loop raised {exc!r}"
        held = [s for s in steps if s.frame >= onset and s.both_held]
        if held:
            outcome.detect_frames.append(held[0].frame - onset)
            for arm in ARMS:
                outcome.max_motion_mm = max(
                    outcome.max_motion_mm, motion_mm([s.measured[arm] for s in held])
                )
                first = held[0].queued[arm]
                outcome.commands_after_detection += sum(
                    not np.allclose(s.queued[arm], first, atol=1e-9) for s in held
                )
        after = [s for s in steps if s.frame >= onset]
        outcome.episode_kept &= len(after) == AFTER_FRAMES and all(
            devices.complete(s.observation) for s in steps
        )
        outcome.frames = len(steps)
    outcome.log_lines = lines.count
    return outcome
