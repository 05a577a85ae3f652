"""Static geometry of the DAISS work cell as the view draws it (FR3 base frame, metres).

MuJoCo-free: a recorded dataset is viewed without the simulator. The pieces come from the
package's own definitions: the workspace boxes and the collision gate from the command path
(`CommandPathConfig.build`, or the pipeline a running follower or simulation holds), the
image span from `ImagingGeometry`, the gel block from `PhantomSpec`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lerobot_daiss.clinician.scripted_clinician import nominal_fr3_T_panda
from lerobot_daiss.control import CollisionGate, DualArmCommandPipeline, WorkspaceLimits
from lerobot_daiss.geometry import Pose, check_rigid_transform, make_transform, segment_distance
from lerobot_daiss.perception import ImagingGeometry
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.phantom import PhantomSpec

if TYPE_CHECKING:
    from lerobot_daiss.sim.simulation import DaissSimulation

NEEDLE_LENGTH_M = 0.12
"""Free needle length beyond the hub (``needle_shaft`` in sim_assets/panda.xml)."""
NOMINAL_PHANTOM_XY = (0.5, 0.0)
"""Centre of the gel block's top face in the FR3 base frame (m), as sim_assets/scene.xml
places it; the block stands on the table (z = 0), so its top is at its height."""


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """What the 3-D view draws besides the per-frame data.

    ``fr3_T_panda``: 4×4 pose of the Panda base in the FR3 base; ``gate`` and the two
    workspaces: the command path's (each workspace in its arm's base frame); ``imaging``:
    the B-mode image's pixel ↔ metre mapping; ``world_T_phantom``: the phantom's top-surface
    frame in the FR3 base, ``phantom_size`` its length, width, height (m).
    """

    fr3_T_panda: np.ndarray
    gate: CollisionGate
    probe_workspace: WorkspaceLimits
    needle_workspace: WorkspaceLimits
    imaging: ImagingGeometry
    world_T_phantom: np.ndarray
    phantom_size: np.ndarray
    needle_length: float = NEEDLE_LENGTH_M

    @classmethod
    def from_pipeline(
        cls,
        pipeline: DualArmCommandPipeline,
        fr3_T_panda: np.ndarray,
        imaging: ImagingGeometry,
        phantom: PhantomSpec | None = None,
    ) -> SceneGeometry:
        """The geometry of a command pipeline in use (e.g. a follower's), with the phantom
        at its nominal place."""
        size = np.asarray((phantom or PhantomSpec()).size, dtype=float)
        world_T_phantom = make_transform(np.eye(3), (*NOMINAL_PHANTOM_XY, size[2]))
        return cls(
            check_rigid_transform(fr3_T_panda, "fr3_T_panda"),
            pipeline.gate,
            pipeline.probe_workspace,
            pipeline.needle_workspace,
            imaging,
            world_T_phantom,
            size,
        )

    @classmethod
    def from_simulation(cls, simulation: DaissSimulation) -> SceneGeometry:
        """The geometry of a `DaissSimulation` episode (after its `reset`): its command
        pipeline and ``fr3_T_panda``, its B-mode image's geometry and this episode's phantom
        (pose and size drawn from the seed). Read through attributes: no MuJoCo import."""
        pipeline = simulation.pipeline
        return cls(
            check_rigid_transform(simulation.fr3_T_panda, "fr3_T_panda"),
            pipeline.gate,
            pipeline.probe_workspace,
            pipeline.needle_workspace,
            simulation.ultrasound.geometry,
            simulation.scene.world_T_phantom(),
            np.asarray(simulation.phantom.size, dtype=float),
        )

    @classmethod
    def for_recording(
        cls,
        probe: Pose,
        needle: Pose,
        ultrasound_shape: tuple[int, int],
        fr3_T_panda: np.ndarray | None = None,
        simulation: SimulationConfig | None = None,
    ) -> SceneGeometry:
        """The geometry of a recorded episode: the command path of ``simulation`` (default
        `SimulationConfig`) built on the episode's first measured poses (``probe`` FR3 base,
        ``needle`` Panda base), as the follower built it when the episode started.

        ``fr3_T_panda``: the base-to-base calibration the episode was recorded with; None
        (a dataset does not store it) takes the simulated scene's nominal transform,
        `nominal_fr3_T_panda` (Panda base at (1, 0.4, 0) m, yawed −140°). The image spans
        `ImagingGeometry`'s default width and depth, the simulated and the real scanner's
        default; ``ultrasound_shape`` is its ``(height, width)`` in pixels.
        """
        simulation = simulation or SimulationConfig()
        fr3_T_panda = nominal_fr3_T_panda() if fr3_T_panda is None else fr3_T_panda
        rate = simulation.policy_rate_hz
        pipeline = simulation.command_path.build(
            probe, needle, fr3_T_panda, simulation.control_rate_hz, rate
        )
        imaging = ImagingGeometry(int(ultrasound_shape[0]), int(ultrasound_shape[1]))
        return cls.from_pipeline(pipeline, fr3_T_panda, imaging)

    def needle_in_fr3(self, needle: Pose) -> Pose:
        """A needle pose given in the Panda base, expressed in the FR3 base."""
        return needle.in_frame(self.fr3_T_panda)

    def imaging_quad(self) -> tuple[np.ndarray, np.ndarray]:
        """Corners (4, 3) of the B-mode image in the probe tool-tip frame and their texture
        coordinates (4, 2), in the order top-left, top-right, bottom-right, bottom-left.

        The corners are the centres of the corner pixels: columns run along the probe's +x
        (lateral, −width/2 at column 0), rows along +z (depth, 0 at the face), y = 0 (the
        imaging plane); the texture coordinates point at those same pixel centres.
        """
        g = self.imaging
        lateral, depth = g.laterals()[[0, -1]], g.depths()[[0, -1]]
        corners = np.array(
            [
                [lateral[0], 0.0, depth[0]],
                [lateral[1], 0.0, depth[0]],
                [lateral[1], 0.0, depth[1]],
                [lateral[0], 0.0, depth[1]],
            ]
        )
        u = np.array([0.5, g.width_px - 0.5]) / g.width_px
        v = np.array([0.5, g.height_px - 0.5]) / g.height_px
        texcoords = np.array([[u[0], v[0]], [u[1], v[0]], [u[1], v[1]], [u[0], v[1]]])
        return corners, texcoords

    def collision_cylinders(self, probe: Pose, needle: Pose) -> tuple[np.ndarray, float]:
        """The gate's two arm cylinders' centre segments (2, 2, 3) in the FR3 base and their
        clearance ``d_min − (2r + c)`` (m; negative: the gate would block this pair). ``probe``
        in the FR3 base, ``needle`` in the Panda base, as the gate takes them. The tools'
        capsules: `collision_capsules`."""
        probe_segment, needle_segment = self.gate.segments(probe, needle)
        d_min = segment_distance(*probe_segment, *needle_segment)[0]
        return np.stack((probe_segment, needle_segment)), d_min - self.gate.threshold

    def collision_capsules(self, probe: Pose, needle: Pose) -> tuple[np.ndarray, np.ndarray, float]:
        """All the gate's capsules: segments (n, 2, 3) in the FR3 base (the probe's arm
        cylinder, its tool capsules, then the needle's), their radii (n,), and the pair's
        margin: the smallest ``gap − clearance`` over the (probe, needle) capsule pairs (m;
        negative: the gate would block this pair, lag aside). Poses as in
        `collision_cylinders`."""
        probe_capsules, needle_capsules = self.gate.capsules(probe, needle)
        radii = np.concatenate((self.gate.probe_radii, self.gate.needle_radii))
        margin = float((self.gate.gaps(probe, needle) - self.gate.pair_clearance).min())
        return np.concatenate((probe_capsules, needle_capsules)), radii, margin


def capsule_poses(segments: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start points (n, 3), scalar-first quaternions (n, 4) turning +z onto each segment,
    and lengths (n,) of segments (n, 2, 3): the pose of a capsule along its local +z."""
    start, axis = segments[:, 0], segments[:, 1] - segments[:, 0]
    lengths = np.linalg.norm(axis, axis=1)
    direction = axis / lengths[:, None]
    # Half-way vector between +z and the direction: q = (1 + z·d, z × d), normalised.
    z_cross_d = np.stack([-direction[:, 1], direction[:, 0], np.zeros(len(direction))], axis=1)
    quats = np.concatenate([1.0 + direction[:, 2:3], z_cross_d], axis=1)
    opposite = quats[:, 0] < 1e-9  # d = −z: half a turn about x
    quats[opposite] = (0.0, 1.0, 0.0, 0.0)
    return start, quats / np.linalg.norm(quats, axis=1, keepdims=True), lengths
