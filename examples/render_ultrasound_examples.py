"""Render the example ultrasound images of docs/ultrasound/ from the simulator.

    python examples/render_ultrasound_examples.py [--out docs/ultrasound]

Every image is shown at its physical aspect (40 mm wide, 60 mm deep; the simulator's
pixels are not square). Writes:

* ``scan_lesion_vessel.png`` — the plane through the lesion (dark, bright rim), the vessel
  (anechoic, bright wall) and the echogenic layer 1 cm under the surface.
* ``needle_in_plane.png`` — a needle in the plane approaching the lesion: bright line,
  reverberation echoes below it, acoustic shadow.
* ``needle_crossing.png`` — a needle crossing the plane steeply: a bright dot.
* ``elevation_sweep.png`` — the probe stepping across the lesion (128×128, as the policy
  sees it), with what :mod:`lerobot_daiss.perception` detects in each frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from lerobot_daiss.perception import ImagingGeometry, extract_features
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator

BEAM_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Probe pointing straight down: array along +x, elevation along -y, beam along -z."""
DISPLAY_PX_PER_MM = 6
PNG_SMALLEST = [cv2.IMWRITE_PNG_COMPRESSION, 9]


def to_display(image: np.ndarray, geometry: ImagingGeometry) -> np.ndarray:
    """The image resized to its physical aspect (``DISPLAY_PX_PER_MM``), as BGR."""
    size = (
        round(geometry.lateral_width * 1e3 * DISPLAY_PX_PER_MM),
        round(geometry.max_depth * 1e3 * DISPLAY_PX_PER_MM),
    )
    return cv2.cvtColor(cv2.resize(image, size, interpolation=cv2.INTER_LINEAR), cv2.COLOR_GRAY2BGR)


def display_point(geometry: ImagingGeometry, lateral: float, depth: float) -> tuple[int, int]:
    """(x, y) display pixel of an image point (metres)."""
    x = (lateral + geometry.lateral_width / 2) * 1e3 * DISPLAY_PX_PER_MM
    return round(x), round(depth * 1e3 * DISPLAY_PX_PER_MM)


def annotate(frame: np.ndarray, image: np.ndarray, geometry: ImagingGeometry) -> np.ndarray:
    """Draw the detected target (green circle) and needle (red line to its tip, red dot)."""
    features = extract_features(image, geometry)
    if features.target.visible:
        radius = round(features.target.radius * 1e3 * DISPLAY_PX_PER_MM)
        centre = display_point(geometry, *features.target.centroid)
        cv2.circle(frame, centre, radius, (0, 200, 0), 2)
    if features.needle.visible:
        tip = np.array(features.needle.tip)
        direction = np.array([np.cos(features.needle.angle), np.sin(features.needle.angle)])
        start = tip - features.needle.length * direction
        cv2.line(frame, display_point(geometry, *start), display_point(geometry, *tip), (0, 0, 255))
        cv2.circle(frame, display_point(geometry, *tip), 5, (0, 0, 255), -1)
    status = (
        f"contact {features.contact.in_contact:d} target {features.target.confidence:.2f}"
        f" needle {features.needle.visible:d}"
    )
    cv2.putText(frame, status, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 255, 255), 1)
    return frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_out = Path(__file__).resolve().parents[1] / "docs" / "ultrasound"
    parser.add_argument("--out", type=Path, default=default_out, help="output directory")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    phantom = PhantomSpec()  # lesion 30 mm under the origin; vessel along y at x = 14 mm
    centre = phantom.target_centre
    probe = np.array([centre[0] + 0.002, centre[1], 0.0])
    tip = centre + np.array([-0.006, 0.0, 0.006])
    needle = (tip, tip + 0.12 * np.array([-np.cos(0.55), 0.0, np.sin(0.55)]))
    through = probe + np.array([-0.008, 0.0, -0.022])  # where it pierces the plane
    upwards = np.array([0.2, -0.8, 0.55]) / np.linalg.norm([0.2, -0.8, 0.55])
    crossing = (through - 0.01 * upwards, through + 0.11 * upwards)

    fine = UltrasoundSimulator(phantom, 256, 256, seed=0)
    scenes = {
        "scan_lesion_vessel.png": None,
        "needle_in_plane.png": needle,
        "needle_crossing.png": crossing,
    }
    for name, needle_segment in scenes.items():
        image = fine.render(BEAM_DOWN, probe, True, needle_segment)
        cv2.imwrite(str(args.out / name), to_display(image, fine.geometry), PNG_SMALLEST)

    coarse = UltrasoundSimulator(phantom, 128, 128, seed=0)
    frames = []
    for elevation in (-0.006, -0.004, -0.002, 0.0):
        p = probe + [0.0, elevation, 0.0]
        image = coarse.render(BEAM_DOWN, p, True, needle if elevation == 0.0 else None)
        frames.append(annotate(to_display(image, coarse.geometry), image, coarse.geometry))
    gap = np.full((frames[0].shape[0], 8, 3), 255, np.uint8)
    montage = np.hstack([part for frame in frames for part in (frame, gap)][:-1])
    cv2.imwrite(str(args.out / "elevation_sweep.png"), montage, PNG_SMALLEST)
    print(f"wrote {len(scenes) + 1} images to {args.out}")


if __name__ == "__main__":
    main()
