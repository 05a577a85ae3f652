"""Rerun views of DAISS data: the 3-D work cell in the FR3 base frame, the phase, the time
series. Modules: `entities` (the entity tree), `scene` (static geometry, MuJoCo-free),
`frame_logger` (one frame of state, action and images), `blueprint` (the layout) and
`dataset_viz` (``daiss-viz`` on a LeRobot dataset)."""

from lerobot_daiss.viz.blueprint import daiss_blueprint
from lerobot_daiss.viz.frame_logger import DaissFrameLogger, tool_poses
from lerobot_daiss.viz.scene import SceneGeometry

__all__ = ["DaissFrameLogger", "SceneGeometry", "daiss_blueprint", "tool_poses"]
