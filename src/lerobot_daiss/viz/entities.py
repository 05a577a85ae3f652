"""The Rerun entity tree of the DAISS view: one definition of the paths the frame logger
writes and the blueprint lays out (and the tests read back).

``world`` is the FR3 (probe arm) base frame, +z up, metres. Entities under ``world/probe``
and ``world/needle`` are given in that tool-tip frame (their parent's `Transform3D`);
those under ``world/panda_base`` in the Panda (needle arm) base frame; the rest of
``world`` in the FR3 base frame. ``plots/<arm>`` holds each arm's tool-tip position in its
own base frame, as the dataset stores it.
"""

from lerobot_daiss.features import ARMS, IMAGE_KEYS

TIMELINES = ("frame_index", "timestamp")
"""The dataset's frame index (a sequence) and its timestamp (a duration, s from the start of
the episode)."""

WORLD = "world"
PHANTOM = "world/phantom"
"""The phantom's top-surface frame; its gel block is ``PHANTOM/gel``."""
PHANTOM_GEL = "world/phantom/gel"
PANDA_BASE = "world/panda_base"
TOOL = {arm: f"world/{arm}" for arm in ARMS}
"""Tool-tip frames: the probe's transducer face centre, the needle's point."""
IMAGING_PLANE = "world/probe/imaging_plane"
"""The B-mode image as a textured quad in the probe tool-tip frame's x–z plane."""
NEEDLE_SHAFT = "world/needle/shaft"
NEEDLE_TIP = "world/needle/tip"
WORKSPACE = {"probe": "world/workspace_probe", "needle": "world/panda_base/workspace_needle"}
"""Each arm's workspace box, axis-aligned in that arm's base frame."""
PATH = {arm: f"world/path_{arm}" for arm in ARMS}
"""One segment per frame, previous to current tool tip; the blueprint shows all up to the
time cursor, so together they draw the path travelled so far."""
COMMANDS = "world/commands"
"""Commanded (action) tool-tip positions, FR3 base frame."""
COLLISION_CYLINDERS = "world/collision_cylinders"
"""The gate's two arm cylinders (radius r), coloured by their clearance."""
COLLISION_TOOLS = "world/collision_tools"
"""The gate's tool capsules (probe head, needle shaft) with their own radii, coloured by the
pair's whole margin (`TOOL_MARGIN`)."""
PLAN_POINTS = "world/plan/points"
PLAN_LINE = "world/plan/line"

PHASE = "phase"
"""A `StateChange` at each phase switch (the phase's name)."""
PHASE_ID = "plots/phase/id"
LOSS_WEIGHT = "plots/phase/loss_weight"
SAFETY_PLOTS = "plots/safety"
CLEARANCE = f"{SAFETY_PLOTS}/clearance"
"""Collision-cylinder distance minus ``2r + c`` (m): the gate blocks below zero."""
TOOL_MARGIN = f"{SAFETY_PLOTS}/margin"
"""The smallest ``gap − clearance`` over every (probe capsule, needle capsule) pair, tools
included (m, no lag): the gate blocks below zero."""
TIP_MEASURED = {arm: f"plots/{arm}/measured" for arm in ARMS}
TIP_COMMANDED = {arm: f"plots/{arm}/commanded" for arm in ARMS}
CAMERA = {camera: f"cameras/{camera}" for camera in IMAGE_KEYS}
CHUNK = {arm: f"world/chunk_{arm}" for arm in ARMS}
"""The policy's predicted action chunk: the commanded tool-tip position of each of its steps
(FR3 base frame), as points and the line through them, logged at the frame it was predicted."""

EVENTS = "events"
"""Text logs: `SAFETY_EVENTS`, `OUTCOME` and `NOTES`."""
SAFETY_EVENTS = "events/safety"
"""A line whenever a safety counter (`SAFETY_COUNTERS`) rose since the previous frame."""
OUTCOME = "events/outcome"
"""How the episode ended (e.g. ``timeout in phase 1 (ANATOMICAL_SCANNING)``), at its last frame."""
NOTES = "events/notes"
"""What the view cannot show, e.g. a policy that predicts no chunk."""
SAFETY_COUNTERS = ("commands_blocked", "commands_clamped", "actions_rejected", "collisions")
"""The command path's counters, as the env reports them in ``info["metrics"]``: control ticks
the collision gate held an arm, arm commands the workspace box clamped, actions refused (NaN,
inf, zero quaternion), policy steps that ended with the arms in contact."""
SAFETY_COUNT = {name: f"plots/events/{name}" for name in SAFETY_COUNTERS}
"""Each counter's value since the episode's start."""
