"""A screenshot of a ``.rrd`` file in Rerun's own viewer, headless, at a chosen frame.

    python -m lerobot_daiss.viz.screenshot episode_0.rrd docs/viz/daiss_view.png \\
        --frame-index 450

Starts Rerun's viewer headless (`viewer.start_viewer`: no X server needed, software Vulkan
works), opens the file, puts the time cursor on ``--frame-index`` (paused) and saves the
whole viewer window as PNG.
"""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

from rerun.experimental import ViewerClient

from lerobot_daiss.viz import entities
from lerobot_daiss.viz.viewer import start_viewer, stop_viewer

START_TIMEOUT_S = 30.0
SETTLE_S = 3.0
"""Time the viewer gets to fetch and draw the frame before the screenshot."""


def _connect(url: str, viewer: subprocess.Popen) -> ViewerClient:
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        try:
            client = ViewerClient.connect(url)
            client.get_logs()  # answers once the viewer is up
            return client
        except Exception as error:
            if viewer.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(
                    f"the Rerun viewer did not start (exit code {viewer.poll()})"
                ) from error
            time.sleep(0.5)


def screenshot(
    rrd: Path, png: Path, frame_index: int, window_size: tuple[int, int] = (1600, 1000)
) -> Path:
    """Save the viewer showing ``rrd`` at ``frame_index`` to ``png``; returns ``png``."""
    viewer, url = start_viewer(
        "--headless", "--hide-welcome-screen", f"--window-size={window_size[0]}x{window_size[1]}"
    )
    try:
        client = _connect(url, viewer)
        client.open(str(Path(rrd).resolve()))
        client.set_time(entities.TIMELINES[0], sequence=int(frame_index), play_state="paused")
        time.sleep(SETTLE_S)
        png = Path(png).resolve()
        png.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(png))
    finally:
        stop_viewer(viewer)
    return png


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd", type=Path)
    parser.add_argument("png", type=Path)
    parser.add_argument("--frame-index", type=int, required=True)
    parser.add_argument("--window-size", default="1600x1000", help="WIDTHxHEIGHT (points)")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.window_size.split("x"))
    print(screenshot(args.rrd, args.png, args.frame_index, (width, height)))


if __name__ == "__main__":
    main()
