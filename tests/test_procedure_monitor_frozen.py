"""ProcedureMonitor on a frozen ultrasound image: the phase never advances on it and the
planner takes no sighting from it.

Before `perception.frozen_image`, the same frame repeated looked like the most stable view
there is (the lesion centred, no jitter) and advanced the phase within a few frames."""

from __future__ import annotations

import draccus
import numpy as np

from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.phases import Phase
from lerobot_daiss.procedure_monitor import MonitorConfig, ProcedureMonitor
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator

BEAM_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Probe pointing straight down (as in tests/perception/bmode_images.py)."""
PHANTOM = PhantomSpec.from_seed(0)
SIMULATOR = UltrasoundSimulator(PHANTOM, seed=0)
PROBE_Q = quaternion.from_matrix(BEAM_DOWN)
NEEDLE = Pose(np.array([0.1, 0.0, 0.1]), PROBE_Q)
"""Far from the plan: the needle never converges, so the phase stops at alignment."""
JOINTS = np.zeros(7)
DT = 1 / 15


def monitor() -> ProcedureMonitor:
    m = ProcedureMonitor(SIMULATOR.geometry)
    m.reset(PHANTOM.target_centre + [0.004, 0.0, 0.0], 0.0, np.eye(4))
    return m


def probe_at(k: int) -> np.ndarray:
    """A probe on the surface over the lesion (10 µm of drift per frame: a stable view)."""
    centre = PHANTOM.target_centre
    return np.array([centre[0] + 1e-5 * k, centre[1], 0.0])


def update(m: ProcedureMonitor, image: np.ndarray, position: np.ndarray):
    return m.update(image, Pose(position, PROBE_Q), NEEDLE, JOINTS, JOINTS, DT)


def test_live_frames_of_a_held_view_advance_the_phase():
    m = monitor()
    phases = [
        update(m, SIMULATOR.render(BEAM_DOWN, probe_at(k), True), probe_at(k)).phase
        for k in range(12)
    ]
    assert phases[-1] == Phase.NEEDLE_ALIGNMENT and not m.image_frozen


def test_the_same_frame_repeated_never_advances_the_phase():
    m = monitor()
    frame = SIMULATOR.render(BEAM_DOWN, probe_at(0), True)
    phases = [update(m, frame, probe_at(0)).phase for _ in range(30)]
    assert set(phases) == {Phase.PROBE_POSITIONING}  # before: scanning at 3, aligning at 8
    assert m.image_frozen  # nothing moved: frozen after frozen_frames_still (15) repeats


def test_a_freeze_mid_scan_holds_the_phase_then_the_view_must_be_seen_anew():
    m = monitor()
    k = 0
    while update(m, SIMULATOR.render(BEAM_DOWN, probe_at(k), True), probe_at(k)).phase == 0:
        k += 1
    k += 1
    for _ in range(3):  # three stable frames counted towards alignment (of 5)
        update(m, SIMULATOR.render(BEAM_DOWN, probe_at(k), True), probe_at(k))
        k += 1
    frozen = SIMULATOR.render(BEAM_DOWN, probe_at(k), True)
    states = [update(m, frozen, probe_at(k)) for _ in range(20)]
    assert {s.phase for s in states} == {Phase.ANATOMICAL_SCANNING} and m.image_frozen
    live = []
    for j in range(1, 8):
        live.append(update(m, SIMULATOR.render(BEAM_DOWN, probe_at(k + j), True), probe_at(k + j)))
    assert not m.image_frozen
    # the three frames before the freeze no longer count: five new stable ones are needed
    phases = [s.phase for s in live]
    assert phases[:4] == [Phase.ANATOMICAL_SCANNING] * 4
    assert phases[4] == Phase.NEEDLE_ALIGNMENT


def test_the_plan_takes_no_sighting_from_a_frozen_image():
    m = monitor()
    for k in range(2):
        update(m, SIMULATOR.render(BEAM_DOWN, probe_at(k), True), probe_at(k))
    frozen = SIMULATOR.render(BEAM_DOWN, probe_at(2), True)
    before = update(m, frozen, probe_at(2)).plan.target
    # the probe moves 8 mm while the image stays: every sighting would be 8 mm off
    for j in range(1, 10):
        plan = update(m, frozen, probe_at(2) + [0.0, 0.0, 0.0008 * j]).plan
    np.testing.assert_array_equal(plan.target, before)


def test_frozen_image_settings_parse_into_the_monitor_config():
    config = draccus.parse(MonitorConfig, args=["--frozen_image.frozen_frames=5"])
    assert config.frozen_image.frozen_frames == 5
    assert ProcedureMonitor(SIMULATOR.geometry, config).frozen_image.config.frozen_frames == 5


def test_the_tracker_is_given_the_time_since_its_last_observation(monkeypatch):
    """A repeated frame is no observation, but its time passes: the next live frame's
    tracker update gets both frames' time, so a probe speed over it is not doubled."""
    m = monitor()
    given = []
    update_tracker = m.tracker.update
    monkeypatch.setattr(
        m.tracker, "update", lambda *args: given.append(args[-1]) or update_tracker(*args)
    )
    live = SIMULATOR.render(BEAM_DOWN, probe_at(0), True)
    update(m, live, probe_at(0))
    update(m, live, probe_at(1))  # the same frame again: not passed to the tracker
    update(m, SIMULATOR.render(BEAM_DOWN, probe_at(2), True), probe_at(2))
    assert given == [DT, 2 * DT]
