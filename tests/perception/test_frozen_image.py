"""`FrozenImageDetector`: a repeated B-mode frame is no new observation; K repeats freeze."""

from __future__ import annotations

import numpy as np
import pytest
from bmode_images import BEAM_DOWN, probe_over, textured

from lerobot_daiss.geometry import Pose
from lerobot_daiss.perception.frozen_image import (
    Freshness,
    FrozenImageConfig,
    FrozenImageDetector,
)
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator


def tissue(seed: int = 0) -> np.ndarray:
    return np.clip(textured(np.random.default_rng(seed)), 0, 255).astype(np.uint8)


def tool(x: float) -> Pose:
    return Pose(np.array([x, 0.0, 0.1]), np.array([0.0, 1.0, 0.0, 0.0]))


def test_a_frame_repeated_while_a_tool_moves_freezes_after_frozen_frames():
    detector = FrozenImageDetector(FrozenImageConfig(frozen_frames=3))
    frame = tissue()
    states = [detector.update(frame, (tool(0.001 * k),)) for k in range(6)]
    assert states == [Freshness.LIVE] + [Freshness.REPEATED] * 2 + [Freshness.FROZEN] * 3
    assert detector.frozen and not detector.new_observation and detector.onsets == 1
    assert detector.update(tissue(1), (tool(0.0),)) is Freshness.LIVE
    assert detector.new_observation
    for k in range(4):
        detector.update(tissue(1), (tool(0.001 * k),))
    assert detector.frozen and detector.onsets == 2


def test_a_frame_repeated_while_nothing_moves_freezes_only_after_frozen_frames_still():
    """A still simulated scene may repeat a frame; a second without change is a fault."""
    detector = FrozenImageDetector()
    frame = tissue()
    states = [detector.update(frame, (tool(0.0),)) for _ in range(16)]
    assert states[:15] == [Freshness.LIVE] + [Freshness.REPEATED] * 14
    assert states[15] is Freshness.FROZEN
    # a turn of the tool counts as motion: the next repeat is frozen at once
    detector.reset()
    for _ in range(3):
        detector.update(frame, (tool(0.0),))
    turned = Pose(tool(0.0).position, np.array([0.0, np.cos(0.01), np.sin(0.01), 0.0]))
    assert detector.update(frame, (turned,)) is Freshness.FROZEN


def test_a_frozen_picture_with_capture_noise_is_still_a_repeat():
    detector = FrozenImageDetector()
    frame = tissue()
    rng = np.random.default_rng(5)
    for k in range(4):  # ±1 grey level on 10 % of the pixels: mean change ≤ 0.2
        noise = (rng.random(frame.shape) < 0.1) * rng.choice([-1, 1], frame.shape)
        state = detector.update(np.clip(frame + noise, 0, 255).astype(np.uint8), (tool(k),))
    assert state is Freshness.FROZEN


def test_live_simulated_frames_of_a_moving_probe_are_never_repeats():
    phantom = PhantomSpec.from_seed(0)
    simulator = UltrasoundSimulator(phantom, seed=0)
    detector = FrozenImageDetector()
    for k in range(20):  # a slow sweep: 0.1 mm per frame (1.5 mm/s)
        p = probe_over(phantom.target_centre) + [1e-4 * k, 0.0, 0.0]
        image = simulator.render(BEAM_DOWN, p, True)
        assert detector.update(image, (tool(p[0]),)) is Freshness.LIVE


def test_blank_frames_never_freeze():
    detector = FrozenImageDetector()
    dark = np.zeros((128, 128), np.uint8)
    assert all(detector.update(dark, (tool(0.01 * k),)) is Freshness.LIVE for k in range(20))


def test_three_channel_frames_and_a_new_size_are_read():
    detector = FrozenImageDetector()
    frame = np.repeat(tissue()[:, :, None], 3, axis=2)
    detector.update(frame)
    assert detector.update(frame) is Freshness.REPEATED
    assert detector.update(frame[:64]) is Freshness.LIVE  # another size is no repeat
    detector.reset()
    assert detector.update(frame) is Freshness.LIVE and detector.onsets == 0


@pytest.mark.parametrize(
    "settings",
    [
        {"frozen_frames": 0},
        {"max_mean_change": -0.1},
        {"max_mean_change": float("nan")},
        {"min_mean_grey": float("inf")},
        {"frozen_frames": 5, "frozen_frames_still": 4},
    ],
)
def test_bad_settings_are_refused(settings):
    with pytest.raises(ValueError):
        FrozenImageConfig(**settings)
