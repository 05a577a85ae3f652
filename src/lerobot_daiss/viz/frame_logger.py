"""Logs DAISS frames to a Rerun recording: the 3-D work cell, the phase, the time series.

One `DaissFrameLogger.log_frame` per frame takes what every DAISS data source has: the
``observation.state`` vector (`features.state_names` order), the 14-D action and the camera
images. A recorded dataset (`viz.dataset_viz`), a rollout (`viz.rollout_recorder`) or a
live follower (`viz.live_view`) all feed it the same way; `log_static` draws what does not
change (phantom, workspace boxes, styles). Rollouts and live followers add, at the current
frame, the policy's predicted chunk (`log_chunk`), the safety counters (`log_safety_counts`)
and the episode's outcome (`log_outcome`). Entity paths and frames: `viz.entities`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import cv2
import numpy as np
import rerun as rr

from lerobot_daiss import features
from lerobot_daiss.geometry import Pose
from lerobot_daiss.phases import N_PHASES, Phase
from lerobot_daiss.viz import entities
from lerobot_daiss.viz.scene import SceneGeometry, capsule_poses

JPEG_QUALITY = 90
"""Camera images are stored JPEG-compressed (the recorded ones are video frames already)."""
AXIS_COLORS = np.array([[230, 60, 60], [60, 180, 75], [60, 110, 230]], dtype=np.uint8)
"""x, y, z."""
ARM_COLORS = {"probe": (40, 170, 200), "needle": (240, 150, 30)}
CHUNK_COLOR = (250, 235, 40)
"""The predicted chunk of either arm, distinct from the arm colours of the paths it runs over."""
PHASE_COLORS = ((150, 150, 150), (60, 140, 230), (240, 170, 40), (220, 60, 60))
PLAN_COLORS = ((60, 200, 90), (230, 50, 200))
"""Entry, target."""
BLOCKED_COLOR = np.array([230, 40, 40])
CLEAR_COLOR = np.array([60, 190, 80])
PHANTOM_COLOR = (205, 140, 128, 255)
CYLINDER_ALPHA = 90
NEEDLE_COLOR = (225, 225, 235)
TOOL_AXIS_LENGTH_M = 0.03
QUAD_TRIANGLES = np.array([[0, 2, 1], [0, 3, 2]])
"""The imaging quad's two triangles over `SceneGeometry.imaging_quad`'s corner order."""
QUAD_TEXTURE_MAX_PIXELS = 64 * 64
"""Texels of the imaging quad's texture at most (`quad_texture`): one grey byte each, 4 kB a
frame, stored raw (Rerun's Mesh3D takes no JPEG). A 128 × 128 B-mode image becomes 64 × 64
(0.6 mm × 0.9 mm a texel); the 2-D ultrasound view keeps every pixel."""
SAFETY_EVENT_TEXT = {
    "commands_blocked": "collision gate held an arm on {n} control tick(s)",
    "commands_clamped": "workspace box clamped {n} arm command(s)",
    "actions_rejected": "{n} action(s) rejected (NaN, inf or zero quaternion): the arms hold",
    "collisions": "the arms touched ({n} step(s))",
}
"""The `entities.SAFETY_EVENTS` line of a rise of ``n`` in each `entities.SAFETY_COUNTERS`."""

_STATE_INDEX = {name: i for i, name in enumerate(features.state_names())}
_PLAN_IN_STATE = [_STATE_INDEX[n] for n in features.PLAN_NAMES]


def tool_poses(
    vector: np.ndarray, names: Sequence[str] = features.state_names()
) -> dict[str, Pose]:
    """Both tool-tip poses (each in its arm's base frame) of a state or action vector in
    the order of ``names``."""
    index = {name: i for i, name in enumerate(names)}
    vector = np.asarray(vector, dtype=float)
    return {
        arm: Pose.from_vector(vector[[index[n] for n in features.pose_names(arm)]], arm)
        for arm in features.ARMS
    }


def xyzw(quat: np.ndarray) -> rr.Quaternion:
    """Rerun's quaternion of scalar-first ``(qw, qx, qy, qz)``."""
    return rr.Quaternion(xyzw=np.asarray(quat, dtype=float)[..., [1, 2, 3, 0]])


def quad_texture(image: np.ndarray, max_pixels: int = QUAD_TEXTURE_MAX_PIXELS) -> np.ndarray:
    """The imaging quad's texture of a B-mode image (uint8 ``(H, W, 3)``): its luminance,
    area-averaged to at most ``max_pixels`` texels with the image's aspect ratio, uint8
    ``(h, w)``. It spans the whole image, so `SceneGeometry.imaging_quad`'s texture
    coordinates hold at any size."""
    grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    scale = math.sqrt(max_pixels / grey.size)
    if scale >= 1.0:
        return grey
    size = (max(1, int(grey.shape[1] * scale)), max(1, int(grey.shape[0] * scale)))
    return cv2.resize(grey, size, interpolation=cv2.INTER_AREA)


def clearance_color(clearance: float, threshold: float) -> np.ndarray:
    """Red at or below zero clearance (the gate blocks), green from ``threshold`` (m) up."""
    t = float(np.clip(clearance / threshold, 0.0, 1.0)) if threshold > 0 else float(clearance > 0)
    return np.round((1.0 - t) * BLOCKED_COLOR + t * CLEAR_COLOR).astype(np.uint8)


class DaissFrameLogger:
    """Writes DAISS frames to ``recording``; `reset` between episodes of one recording.

    ``phase_loss_weights``: one weight per phase (a training config's
    ``policy.phase_loss_weights``), plotted against time; None: not plotted.
    """

    def __init__(
        self,
        recording: rr.RecordingStream,
        scene: SceneGeometry,
        phase_loss_weights: Sequence[float] | None = None,
    ):
        if phase_loss_weights is not None and len(phase_loss_weights) != N_PHASES:
            raise ValueError(
                f"phase_loss_weights needs one weight per phase ({N_PHASES}), "
                f"got {list(phase_loss_weights)}"
            )
        self.recording = recording
        self.scene = scene
        self.phase_loss_weights = phase_loss_weights
        self.reset()

    def reset(self) -> None:
        """A new episode: the paths restart, the first phase is logged as a switch and the
        safety counters count from zero."""
        self._last_tip: dict[str, np.ndarray] = {}
        self._last_phase: Phase | None = None
        self._counts: dict[str, float] = {}
        self._frame = (0, 0.0)

    def log_static(self) -> None:
        """The frames, the phantom, the workspace boxes, the needle and the plot styles."""
        log, scene = self.recording.log, self.scene
        log(entities.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for arm in features.ARMS:
            log(entities.TOOL[arm], rr.TransformAxes3D(TOOL_AXIS_LENGTH_M), static=True)
        for entity, pose in (
            (entities.PHANTOM, scene.world_T_phantom),
            (entities.PANDA_BASE, scene.fr3_T_panda),
        ):
            log(entity, rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]), static=True)
        size = scene.phantom_size
        log(
            entities.PHANTOM_GEL,
            rr.Boxes3D(
                centers=[(0.0, 0.0, -size[2] / 2)],
                sizes=[size],
                colors=[PHANTOM_COLOR],
                fill_mode="MajorWireframe",
                labels=["phantom"],
            ),
            static=True,
        )
        for arm, box in (("probe", scene.probe_workspace), ("needle", scene.needle_workspace)):
            log(
                entities.WORKSPACE[arm],
                rr.Boxes3D(
                    mins=[box.lower],
                    sizes=[box.upper - box.lower],
                    colors=[ARM_COLORS[arm]],
                    fill_mode="MajorWireframe",
                ),
                static=True,
            )
        log(
            entities.NEEDLE_SHAFT,
            rr.LineStrips3D(
                [[(0.0, 0.0, -scene.needle_length), (0.0, 0.0, 0.0)]],
                radii=8e-4,
                colors=NEEDLE_COLOR,
            ),
            static=True,
        )
        log(
            entities.NEEDLE_TIP,
            rr.Points3D([(0.0, 0.0, 0.0)], radii=1.5e-3, colors=ARM_COLORS["needle"]),
            static=True,
        )
        log(
            entities.PHASE,
            rr.StateConfiguration(
                values=[p.name for p in Phase],
                labels=[f"{p.value} {p.name}" for p in Phase],
                colors=PHASE_COLORS,
            ),
            static=True,
        )
        for arm in features.ARMS:
            names = features.pose_names(arm)[:3]
            log(
                entities.TIP_MEASURED[arm],
                rr.SeriesLines(colors=AXIS_COLORS, names=[f"{n} measured" for n in names]),
                static=True,
            )
            log(
                entities.TIP_COMMANDED[arm],
                rr.SeriesPoints(
                    colors=AXIS_COLORS,
                    names=[f"{n} commanded" for n in names],
                    markers="cross",
                    marker_sizes=1.5,
                ),
                static=True,
            )
        log(entities.PHASE_ID, rr.SeriesLines(names="phase id"), static=True)
        log(entities.LOSS_WEIGHT, rr.SeriesLines(names="phase loss weight"), static=True)
        log(entities.CLEARANCE, rr.SeriesLines(names="clearance to 2r + c (m)"), static=True)
        for name, entity in entities.SAFETY_COUNT.items():
            log(entity, rr.SeriesLines(names=name.replace("_", " ")), static=True)

    def log_frame(
        self,
        frame_index: int,
        timestamp: float,
        state: np.ndarray,
        action: np.ndarray | None = None,
        images: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """One frame at ``frame_index`` / ``timestamp`` (s since the episode's start).

        ``state``: ``observation.state`` in `features.state_names` order; ``action``: the
        14-D command in `features.action_names` order (each arm's base frame); ``images``:
        uint8 ``(H, W, 3)`` by camera name (`features.IMAGE_KEYS`), any subset. It becomes the
        current frame of the other ``log_*`` methods.
        """
        rec, scene = self.recording, self.scene
        self._frame = (int(frame_index), float(timestamp))
        self._set_time()
        state = np.asarray(state, dtype=float)
        measured = tool_poses(state)
        in_fr3 = {"probe": measured["probe"], "needle": scene.needle_in_fr3(measured["needle"])}
        for arm, pose in in_fr3.items():
            rec.log(
                entities.TOOL[arm],
                rr.Transform3D(translation=pose.position, rotation=xyzw(pose.quat)),
            )
            if arm in self._last_tip:
                rec.log(
                    entities.PATH[arm],
                    rr.LineStrips3D([[self._last_tip[arm], pose.position]], colors=ARM_COLORS[arm]),
                )
            self._last_tip[arm] = pose.position
            rec.log(entities.TIP_MEASURED[arm], rr.Scalars(measured[arm].position))

        segments, clearance = scene.collision_cylinders(measured["probe"], measured["needle"])
        starts, quats, lengths = capsule_poses(segments)
        rec.log(
            entities.COLLISION_CYLINDERS,
            rr.Capsules3D(
                lengths=lengths,
                radii=scene.gate.radius,
                translations=starts,
                quaternions=xyzw(quats),
                colors=[(*clearance_color(clearance, scene.gate.threshold), CYLINDER_ALPHA)],
                fill_mode="MajorWireframe",
                labels=[f"probe cylinder: clearance {clearance * 1e3:.0f} mm", "needle cylinder"],
            ),
        )
        rec.log(entities.CLEARANCE, rr.Scalars(clearance))
        self._log_tool_capsules(measured["probe"], measured["needle"])

        entry, target = state[_PLAN_IN_STATE].reshape(2, 3)
        rec.log(
            entities.PLAN_POINTS,
            rr.Points3D(
                [entry, target], colors=PLAN_COLORS, radii=2e-3, labels=["entry", "target"]
            ),
        )
        rec.log(entities.PLAN_LINE, rr.LineStrips3D([[entry, target]], colors=PLAN_COLORS[1]))
        self._log_phase(Phase(round(state[_STATE_INDEX[features.PHASE_NAME]])))
        if action is not None:
            self.log_action(action)
        if images:
            self._log_images(images)

    def _log_tool_capsules(self, probe: Pose, needle: Pose) -> None:
        """The gate's tool capsules at these measured poses (probe FR3 base, needle Panda
        base) and the pair's whole margin."""
        scene, rec = self.scene, self.recording
        segments, radii, margin = scene.collision_capsules(probe, needle)
        arm_cylinders = [0, len(scene.gate.probe_radii)]
        tools = np.delete(np.arange(len(radii)), arm_cylinders)
        if len(tools):
            starts, quats, lengths = capsule_poses(segments[tools])
            rec.log(
                entities.COLLISION_TOOLS,
                rr.Capsules3D(
                    lengths=lengths,
                    radii=radii[tools],
                    translations=starts,
                    quaternions=xyzw(quats),
                    colors=[(*clearance_color(margin, scene.gate.threshold), CYLINDER_ALPHA)],
                ),
            )
        rec.log(entities.TOOL_MARGIN, rr.Scalars(margin))

    def _set_time(self) -> None:
        """Both timelines at the current frame, in the calling thread (Rerun's time is
        per thread: a follower may be sent its action from another thread than observed)."""
        frame_index, timestamp = self._frame
        self.recording.set_time(entities.TIMELINES[0], sequence=frame_index)
        self.recording.set_time(entities.TIMELINES[1], duration=timestamp)

    def _log_phase(self, phase: Phase) -> None:
        rec = self.recording
        rec.log(entities.PHASE_ID, rr.Scalars(float(phase)))
        if self.phase_loss_weights is not None:
            rec.log(entities.LOSS_WEIGHT, rr.Scalars(float(self.phase_loss_weights[phase])))
        if phase != self._last_phase:
            rec.log(entities.PHASE, rr.StateChange(state=phase.name))
            self._last_phase = phase

    def log_action(self, action: np.ndarray) -> None:
        """The 14-D command of the current frame (`features.action_names` order, each arm's
        base frame): its tool tips as points in the work cell and in the tip plots."""
        self._set_time()
        rec = self.recording
        commanded = tool_poses(action, features.action_names())
        for arm, pose in commanded.items():
            rec.log(entities.TIP_COMMANDED[arm], rr.Scalars(pose.position))
        needle = self.scene.needle_in_fr3(commanded["needle"])
        rec.log(
            entities.COMMANDS,
            rr.Points3D(
                [commanded["probe"].position, needle.position],
                colors=[ARM_COLORS[arm] for arm in features.ARMS],
                radii=1.2e-3,
                labels=[f"{arm} command" for arm in features.ARMS],
                show_labels=False,
            ),
        )

    def log_chunk(self, chunk: np.ndarray) -> None:
        """A predicted action chunk ``(T, 14)`` (`features.action_names` order, each arm's
        base frame, as the env or the robot receives them) at the current frame: each arm's
        T commanded tool-tip positions in the FR3 base frame, points and the line through them
        in `CHUNK_COLOR`."""
        self._set_time()
        chunk = np.asarray(chunk, dtype=float)
        index = {name: i for i, name in enumerate(features.action_names())}
        rotation, translation = self.scene.fr3_T_panda[:3, :3], self.scene.fr3_T_panda[:3, 3]
        for arm in features.ARMS:
            tips = chunk[:, [index[n] for n in features.pose_names(arm)[:3]]]
            if arm == "needle":
                tips = tips @ rotation.T + translation
            self.recording.log(
                entities.CHUNK[arm],
                rr.Points3D(tips, colors=CHUNK_COLOR, radii=1e-3),
                rr.LineStrips3D([tips], colors=CHUNK_COLOR, radii=3e-4),
            )

    def log_safety_counts(self, counts: Mapping[str, float]) -> None:
        """The safety counters so far this episode (any of `entities.SAFETY_COUNTERS`) at the
        current frame: each as a series, and a `entities.SAFETY_EVENTS` line for each that
        rose since the previous call."""
        self._set_time()
        for name, count in counts.items():
            count = float(count)
            self.recording.log(entities.SAFETY_COUNT[name], rr.Scalars(count))
            rise = count - self._counts.get(name, 0.0)
            if rise > 0:
                self.recording.log(
                    entities.SAFETY_EVENTS,
                    rr.TextLog(
                        SAFETY_EVENT_TEXT[name].format(n=round(rise)), level=rr.TextLogLevel.WARN
                    ),
                )
            self._counts[name] = count

    def log_outcome(self, text: str, success: bool) -> None:
        """How the episode ended, at the current frame (its last)."""
        level = rr.TextLogLevel.INFO if success else rr.TextLogLevel.ERROR
        self._set_time()
        self.recording.log(entities.OUTCOME, rr.TextLog(text, level=level))

    def log_note(self, text: str) -> None:
        """A remark on what the view shows or lacks, at the current frame."""
        self._set_time()
        self.recording.log(entities.NOTES, rr.TextLog(text, level=rr.TextLogLevel.INFO))

    def _log_images(self, images: Mapping[str, np.ndarray]) -> None:
        rec = self.recording
        for camera, image in images.items():
            rec.log(entities.CAMERA[camera], rr.Image(image).compress(jpeg_quality=JPEG_QUALITY))
        if "ultrasound" in images:
            # Rerun's Mesh3D constructor takes RGB(A) textures only; its viewer (0.45) draws
            # a grey (L8) one, given as fields, as grey.
            texture = quad_texture(images["ultrasound"])
            corners, texcoords = self.scene.imaging_quad()
            rec.log(
                entities.IMAGING_PLANE,
                rr.Mesh3D.from_fields(
                    vertex_positions=corners,
                    triangle_indices=QUAD_TRIANGLES,
                    vertex_texcoords=texcoords,
                    albedo_texture_buffer=texture.tobytes(),
                    albedo_texture_format=rr.components.ImageFormat(
                        width=texture.shape[1],
                        height=texture.shape[0],
                        color_model="L",
                        channel_datatype="U8",
                    ),
                    face_rendering="DoubleSided",
                ),
            )
