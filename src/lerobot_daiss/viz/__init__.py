"""Rerun views of DAISS data: the 3-D work cell in the FR3 base frame, the phase, the time
series. Modules: `entities` (the entity tree), `scene` (static geometry, MuJoCo-free),
`frame_logger` (one frame of state, action and images, and a rollout's chunk, events and
outcome), `blueprint` (the layout), `episode_recording` (one episode's recording),
`dataset_viz` (``daiss-viz`` on a LeRobot dataset), `rollout_recorder` (``daiss-eval
--daiss.rrd_dir``: one .rrd per evaluation episode), `live_view` (``--robot.live_view``),
`viewer` (Rerun's viewer on 127.0.0.1) and `screenshot` (a PNG of a .rrd at one frame)."""

from lerobot_daiss.viz.blueprint import daiss_blueprint
from lerobot_daiss.viz.frame_logger import DaissFrameLogger, tool_poses
from lerobot_daiss.viz.scene import SceneGeometry

__all__ = ["DaissFrameLogger", "SceneGeometry", "daiss_blueprint", "tool_poses"]
