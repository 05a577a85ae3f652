"""The Rerun layout of the DAISS view: nothing to click before it shows the procedure.

Left: the 3-D work cell in the FR3 base frame (tool paths drawn up to the time cursor)
above the phase timeline, the phase's loss weight, the arm cylinders' clearance and the
whole margin (tool capsules included). Right: the ultrasound, wrist and overhead images
above each arm's commanded vs measured tool tip. With ``events`` (rollouts, live
followers): the safety counters beside the clearance and the text log of safety events,
notes and the outcome under the tool tips.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from lerobot_daiss import features
from lerobot_daiss.viz import entities

EYE_POSITION = (0.47, -0.24, 0.17)
"""Default camera of the 3-D view (FR3 base, m): beside the phantom on the −y side, above
it, facing the imaging plane (the probe's array runs along +x)."""
EYE_TARGET = (0.52, 0.0, 0.06)


def _up_to_cursor() -> rrb.VisibleTimeRanges:
    """Everything from the start of each timeline up to the time cursor."""
    return rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                timeline,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            for timeline in entities.TIMELINES
        ]
    )


def daiss_blueprint(
    cameras: Sequence[str] = features.IMAGE_KEYS, fps: float | None = None, events: bool = False
) -> rrb.Blueprint:
    """The DAISS layout, with an image view for each of ``cameras``; ``fps``: the frame
    rate the viewer plays ``frame_index`` at (the dataset's); ``events``: with the views of
    `entities.EVENTS` and `entities.SAFETY_COUNT`."""
    scene = rrb.Spatial3DView(
        origin=entities.WORLD,
        name="work cell (FR3 base frame, m)",
        overrides={entities.PATH[arm]: _up_to_cursor() for arm in features.ARMS},
        eye_controls=rrb.EyeControls3D(
            position=EYE_POSITION, look_target=EYE_TARGET, eye_up=(0.0, 0.0, 1.0)
        ),
    )
    series = [
        rrb.TimeSeriesView(origin="plots/phase", name="phase id and loss weight"),
        rrb.TimeSeriesView(
            origin=entities.SAFETY_PLOTS, name="arm-cylinder clearance, whole margin (m)"
        ),
    ]
    if events:
        series.append(rrb.TimeSeriesView(origin="plots/events", name="safety counters"))
    phase = rrb.Vertical(
        rrb.StateTimelineView(origin=entities.PHASE, name="phase"),
        rrb.Horizontal(*series),
        row_shares=[1, 1],
    )
    images = rrb.Grid(
        *(rrb.Spatial2DView(origin=entities.CAMERA[camera], name=camera) for camera in cameras)
    )
    tips = [
        rrb.TimeSeriesView(
            origin=f"plots/{arm}", name=f"{arm} tip, {arm} arm base (m): measured — commanded ×"
        )
        for arm in features.ARMS
    ]
    under_images = tips
    if events:
        under_images = [*tips, rrb.TextLogView(origin=entities.EVENTS, name="events and outcome")]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, phase, row_shares=[5, 2]),
            rrb.Vertical(images, *under_images, row_shares=[2, *([1] * len(under_images))]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=entities.TIMELINES[0], fps=fps),
    )
