"""The simulated DAISS work cell: both arms, the gel phantom, the cameras (MuJoCo).

Frames (metres; quaternions scalar-first ``(qw, qx, qy, qz)``):

* **world** = the FR3 base frame, the system's common frame (docs/architecture.md). +x points from
  the FR3 towards the phantom, +z up, z = 0 is the table top.
* **base**: each arm's own base frame. The FR3 base is the world origin; the Panda base is
  at (1, 0.4, 0), turned -140 deg about z (facing the phantom diagonally), and
  ``FR3_T_Panda`` is that pose.
* **phantom**: the gel block's top-surface frame, origin at the centre of the top face
  (at rest), +z up (out of the gel), +x along the block's length (world +x). Nominally
  at (0.5, 0, 0.07) in the world (a 120 x 100 x 70 mm block on the table), randomised
  per episode by a few mm / degrees.
  The frame does not move when the probe presses: the gel gives about 1 mm per 4 N, so a
  pressed probe's tip has z < 0 (the indentation) in this frame.
* tool-tip frames (sites ``probe_tip``, ``needle_tip``): probe — origin at the transducer
  face centre, +z along the beam, +x along the array, +y the elevation axis; needle —
  origin at the point, +z along the shaft in the insertion direction.
* **flange** (site ``flange`` of each arm): Franka's flange frame, link 7 + 107 mm; the
  pose the robot's forward kinematics reports. **camera**: a camera's OpenCV optical frame
  (x right, y down, z along the view), see :meth:`DaissScene.world_T_camera`.
* **board**: the calibration chessboard lying on the table beside the phantom (world -y
  side, centre at (0.7, -0.22)), :data:`CALIBRATION_BOARD`: origin at its first inner
  corner, +x = world +x, +y = world -y, +z into the board (world -z).

Arms are addressed by their tool, ``"probe"`` (FR3) or ``"needle"`` (Panda), as in the
feature names.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import mujoco
import numpy as np

from lerobot_daiss.control.calibration import ChessboardTarget
from lerobot_daiss.sim.needle_tissue import NeedleTissue

ASSETS_ENV_VAR = "DAISS_SIM_ASSETS"


def sim_assets_dir() -> Path:
    """The directory holding ``scene.xml``, ``fr3.xml``, ``panda.xml`` and
    ``calibration_board.xml``.

    Looked up in this order: the ``DAISS_SIM_ASSETS`` environment variable; the repository
    checkout this module lives in (editable installs); ``<prefix>/share/lerobot_daiss/
    sim_assets`` (where a wheel's ``data-files`` put them).
    """
    candidates = []
    if os.environ.get(ASSETS_ENV_VAR):
        candidates.append(Path(os.environ[ASSETS_ENV_VAR]))
    candidates.append(Path(__file__).resolve().parents[3] / "sim_assets")
    candidates.append(Path(sys.prefix) / "share" / "lerobot_daiss" / "sim_assets")
    for directory in candidates:
        if (directory / "scene.xml").is_file():
            return directory
    raise FileNotFoundError(
        "DAISS sim assets (scene.xml) not found in any of: "
        + ", ".join(str(c) for c in candidates)
        + f"; set {ASSETS_ENV_VAR} to the sim_assets directory"
    )


@dataclass(frozen=True)
class ArmSpec:
    """How one arm appears in the MJCF."""

    robot: str
    """Robot model, also the MJCF file stem and the name prefix in the scene."""
    tip_site: str
    """Tool-tip site, unprefixed."""
    wrist_camera: str
    """Wrist camera, unprefixed (also its public camera name)."""
    ready_q: tuple[float, ...]
    """Nominal "ready" joint pose (rad): tool ~10 cm above the phantom."""

    @property
    def prefix(self) -> str:
        return f"{self.robot}/"

    @property
    def mjcf_file(self) -> str:
        return f"{self.robot}.xml"


ARM_SPECS: dict[str, ArmSpec] = {
    # Probe face 10 cm above the nominal phantom top centre (world (0.5, 0, 0.17)), beam
    # straight down, array along world +x.
    "probe": ArmSpec(
        robot="fr3",
        tip_site="probe_tip",
        wrist_camera="probe_wrist",
        ready_q=(0.0, 0.0258, 0.0, -2.3691, 0.0, 2.3948, 0.7854),
    ),
    # Needle point 10 cm above the gel, 12 cm from the phantom centre towards the Panda
    # (world (0.62, 0, 0.17)), pointing straight down.
    "needle": ArmSpec(
        robot="panda",
        tip_site="needle_tip",
        wrist_camera="needle_wrist",
        ready_q=(0.0625, 0.092, 0.0512, -2.1469, -0.006, 2.2388, 0.9026),
    ),
}
N_ARM_JOINTS = 7

FLANGE_SITE = "flange"
"""Each arm's flange site, unprefixed: Franka's flange frame (link 7 + 107 mm), the frame
whose base pose the robot's forward kinematics reports and hand-eye calibration uses."""

CALIBRATION_BOARD = ChessboardTarget(inner_corners=(8, 5), square_size=0.025)
"""The chessboard plate lying on the table (``sim_assets/calibration_board.xml``): 8 x 5
inner corners, 25 mm squares. Its MJCF body ``board/board`` IS the board frame of
``CALIBRATION_BOARD.object_points`` (origin at inner corner (0, 0), +z into the board)."""
_BOARD_BODY = "board/board"

_MUJOCO_FROM_OPENCV_CAMERA = np.diag([1.0, -1.0, -1.0])
"""Rotation of the OpenCV optical frame (x right, y down, z forward) in MuJoCo's camera
frame (x right, y up, looking along -z)."""

CAMERA_NAMES = ("probe_wrist", "needle_wrist", "overhead")
_MODEL_CAMERA = {
    "probe_wrist": ARM_SPECS["probe"].prefix + ARM_SPECS["probe"].wrist_camera,
    "needle_wrist": ARM_SPECS["needle"].prefix + ARM_SPECS["needle"].wrist_camera,
    "overhead": "overhead",
}

PHANTOM_SHIFT_M = 0.003
"""Per-episode phantom displacement range in x and y (± m)."""
PHANTOM_YAW_RAD = np.deg2rad(3.0)
"""Per-episode phantom yaw range (± rad)."""
START_JOINT_NOISE_RAD = 0.03
"""Per-episode start joint offset range around the ready pose (± rad)."""
LIGHT_GAIN_RANGE = (0.7, 1.15)
LIGHT_TILT_STD = 0.15


def _pose_matrix(position: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, quaternion)
    pose = np.eye(4)
    pose[:3, :3] = rotation.reshape(3, 3)
    pose[:3, 3] = position
    return pose


def _matrix_quaternion(rotation: np.ndarray) -> np.ndarray:
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(rotation).reshape(9))
    return quaternion


def load_triton_before_mesa() -> None:
    """Import Triton, if installed, before the first offscreen renderer.

    On CPU, MuJoCo's EGL/OSMesa rendering runs on Mesa's llvmpipe, which loads its LLVM;
    Triton (which torch's CUDA builds bring) links its own, and importing it after Mesa's
    crashes the process (a segfault in ``import triton``, e.g. when a policy is imported
    after the first rendered frame). Imported first, both coexist. Costs ~0.1 s once.
    """
    if "triton" not in sys.modules and importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


def servo_lead(model: mujoco.MjModel, actuators: np.ndarray) -> np.ndarray:
    """Per joint of ``actuators`` (position servos on hinge joints), how long (s) the servo
    input leads a moving reference so that every joint lags it by the same time.

    A MuJoCo position servo with joint damping d applies ``kp (u − q) − (kv + d) q̇``; driven
    with ``u = q_ref`` along a ramp it lags by ``τ = (kv + d) / kp``: 12–35 ms for these
    arms, different per joint. Joints lagging by different times put the tool off its path
    (1.8 mm through a workspace face on a tilting approach, ``daiss-safety-eval``). With
    ``u = q_ref + (τ − τ_min) q̇_ref`` every joint lags by the fastest one's ``τ_min``: the
    arm follows its joint path ``τ_min`` late, on it (0.47 mm there).

    Not the full lead τ, which removes the lag: a critically damped servo then overshoots
    each stop by ``v / (e ω)`` (≈ 0.5 mm at 0.25 m/s), and an arm the collision gate halts
    ends up nearer the other arm than its held target. With it ``daiss-safety-eval`` kept
    149 of 200 manoeuvres held near the other arm (measured clearance 10.65 mm, c = 10 mm).
    ``kp`` and ``kv`` (from ``dampratio``) are read from the compiled model."""
    kp = model.actuator_gainprm[actuators, 0]
    kv = -model.actuator_biasprm[actuators, 2]
    damping = model.dof_damping[model.jnt_dofadr[model.actuator_trnid[actuators, 0]]]
    lag = (kv + damping) / kp
    return lag - lag.min()


class DaissScene:
    """The MuJoCo model and state of the work cell, with accessors in the system's frames.

    ``reset(seed)`` starts an episode; ``set_joint_targets`` + ``step`` drive the arms'
    position servos (the :class:`~lerobot_daiss.sim.cartesian_controller.CartesianController`
    does both from tool-tip pose targets); ``render`` draws a camera.
    """

    def __init__(self, phantom_size: tuple[float, float, float] | None = None) -> None:
        """Load the scene; ``phantom_size`` (length, width, height in m) resizes the gel
        block, which stays centred on its nominal spot and sits on the table."""
        self.model = mujoco.MjModel.from_xml_path(str(sim_assets_dir() / "scene.xml"))
        m = self.model
        if phantom_size is not None:
            half = np.asarray(phantom_size, dtype=float) / 2.0
            gel, top = m.geom("phantom").id, m.body("phantom").id
            m.geom_size[gel] = half
            m.geom_pos[gel] = (0.0, 0.0, -half[2])
            m.body_pos[top, 2] = 2.0 * half[2]  # the table top is z = 0
        self.data = mujoco.MjData(m)
        self.needle_tissue = NeedleTissue(m)
        self._joint: dict[str, np.ndarray] = {}
        self._qpos: dict[str, np.ndarray] = {}
        self._dof: dict[str, np.ndarray] = {}
        self._ctrl: dict[str, np.ndarray] = {}
        self._servo_lead: dict[str, np.ndarray] = {}
        self._reference: dict[str, np.ndarray] = {}
        self._base_body: dict[str, int] = {}
        self._tip_site: dict[str, int] = {}
        numbers = range(1, N_ARM_JOINTS + 1)
        for arm, spec in ARM_SPECS.items():
            self._joint[arm] = np.array([m.joint(f"{spec.prefix}joint{i}").id for i in numbers])
            self._qpos[arm] = m.jnt_qposadr[self._joint[arm]]
            self._dof[arm] = m.jnt_dofadr[self._joint[arm]]
            self._ctrl[arm] = np.array(
                [m.actuator(f"{spec.prefix}actuator{i}").id for i in numbers]
            )
            self._servo_lead[arm] = servo_lead(m, self._ctrl[arm])
            self._base_body[arm] = m.body(f"{spec.prefix}base").id
            self._tip_site[arm] = m.site(spec.prefix + spec.tip_site).id
        self._probe_geoms = frozenset(
            g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("fr3/probe_mount").id
        )
        self._phantom_geom = m.geom("phantom").id
        self._phantom_body = m.body("phantom").id
        self._target_site = m.site("target_marker").id
        self._flange_site = {
            arm: m.site(spec.prefix + FLANGE_SITE).id for arm, spec in ARM_SPECS.items()
        }
        self._board_body = m.body(_BOARD_BODY).id
        self._nominal_phantom_pos = m.body_pos[self._phantom_body].copy()
        self._nominal_phantom_quat = m.body_quat[self._phantom_body].copy()
        self._nominal_light_diffuse = m.light_diffuse.copy()
        self._nominal_light_dir = m.light_dir.copy()
        self._renderers: dict[tuple[int, ...], mujoco.Renderer] = {}
        self.reset()

    # -- episode -------------------------------------------------------------------------

    @property
    def timestep(self) -> float:
        """Physics timestep (s)."""
        return float(self.model.opt.timestep)

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: nominal layout if ``seed`` is None, else randomised from it.

        Randomised: phantom position (± 3 mm in x, y) and yaw (± 3 deg), the ceiling
        light's intensity and direction, and the start joint positions (± 0.03 rad around
        each arm's ready pose). The arms start at rest, servoing to their start pose.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        rng = None if seed is None else np.random.default_rng(seed)
        phantom_pos = self._nominal_phantom_pos.copy()
        phantom_quat = self._nominal_phantom_quat.copy()
        light_diffuse = self._nominal_light_diffuse.copy()
        light_dir = self._nominal_light_dir.copy()
        if rng is not None:
            phantom_pos[:2] += rng.uniform(-PHANTOM_SHIFT_M, PHANTOM_SHIFT_M, size=2)
            yaw = np.empty(4)
            mujoco.mju_axisAngle2Quat(
                yaw, np.array([0.0, 0.0, 1.0]), rng.uniform(-PHANTOM_YAW_RAD, PHANTOM_YAW_RAD)
            )
            mujoco.mju_mulQuat(phantom_quat, yaw, self._nominal_phantom_quat)
            light_diffuse *= rng.uniform(*LIGHT_GAIN_RANGE)
            light_dir[:, :2] += rng.normal(0.0, LIGHT_TILT_STD, size=(len(light_dir), 2))
            light_dir /= np.linalg.norm(light_dir, axis=1, keepdims=True)
        m.body_pos[self._phantom_body] = phantom_pos
        m.body_quat[self._phantom_body] = phantom_quat
        m.light_diffuse[:] = light_diffuse
        m.light_dir[:] = light_dir
        for arm, spec in ARM_SPECS.items():
            q = np.array(spec.ready_q)
            if rng is not None:
                q += rng.uniform(-START_JOINT_NOISE_RAD, START_JOINT_NOISE_RAD, N_ARM_JOINTS)
            q = np.clip(q, *self.joint_limits(arm))
            d.qpos[self._qpos[arm]] = q
            d.ctrl[self._ctrl[arm]] = q
            self._reference[arm] = q
        self.needle_tissue.reset(d)
        self.set_target_marker(None)
        mujoco.mj_forward(m, d)

    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` timesteps, with the needle–tissue model in the loop."""
        for _ in range(n):
            mujoco.mj_step1(self.model, self.data)
            self.needle_tissue.update(self.data)
            mujoco.mj_step2(self.model, self.data)

    # -- arms --------------------------------------------------------------------------

    def joint_positions(self, arm: str) -> np.ndarray:
        """Measured joint positions (rad) of the arm holding ``arm``'s tool."""
        return self.data.qpos[self._qpos[arm]].copy()

    def set_joint_positions(self, arm: str, q: np.ndarray) -> None:
        """Teleport the arm to ``q`` (rad), at rest, servoing to it; updates all poses."""
        self.data.qpos[self._qpos[arm]] = q
        self.data.qvel[self._dof[arm]] = 0.0
        self.data.ctrl[self._ctrl[arm]] = q
        self._reference[arm] = np.array(q, dtype=float)
        mujoco.mj_forward(self.model, self.data)

    def joint_targets(self, arm: str) -> np.ndarray:
        """Current joint position servo reference (rad), without the velocity lead."""
        return self._reference[arm].copy()

    def set_joint_targets(
        self, arm: str, q: np.ndarray, velocity: np.ndarray | None = None
    ) -> None:
        """Servo the arm to the reference ``q`` (rad) moving at ``velocity`` (rad/s; None: at
        rest). The servo input leads the reference by `servo_lead` · ``velocity``, so all
        joints lag a moving reference by the same time; MuJoCo clamps it to the joint
        limits."""
        self._reference[arm] = np.array(q, dtype=float)
        u = self._reference[arm] if velocity is None else q + self._servo_lead[arm] * velocity
        self.data.ctrl[self._ctrl[arm]] = u

    def joint_limits(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits (rad) as modelled."""
        limits = self.model.jnt_range[self._joint[arm]]
        return limits[:, 0].copy(), limits[:, 1].copy()

    def world_T_base(self, arm: str) -> np.ndarray:
        """4x4 pose of the arm's base frame in the world (= FR3 base) frame."""
        b = self._base_body[arm]
        return _pose_matrix(self.data.xpos[b], self.data.xquat[b])

    def fr3_T_panda(self) -> np.ndarray:
        """True 4x4 pose of the Panda base in the FR3 base frame (the calibration target)."""
        return np.linalg.inv(self.world_T_base("probe")) @ self.world_T_base("needle")

    def base_T_flange(self, arm: str) -> np.ndarray:
        """Measured 4x4 pose of the arm's flange frame in its base frame (the forward
        kinematics pose the real robot reports, ``O_T_F``; not the tool tip)."""
        f = self._flange_site[arm]
        world_T_flange = np.eye(4)
        world_T_flange[:3, :3] = self.data.site_xmat[f].reshape(3, 3)
        world_T_flange[:3, 3] = self.data.site_xpos[f]
        return np.linalg.inv(self.world_T_base(arm)) @ world_T_flange

    def tool_pose(self, arm: str, frame: str = "base") -> tuple[np.ndarray, np.ndarray]:
        """Measured tool-tip pose ``(position m, quaternion wxyz)`` in ``frame``.

        ``frame`` is ``"base"`` (that arm's base frame), ``"world"`` or ``"phantom"``.
        """
        s = self._tip_site[arm]
        world_T_tip = np.eye(4)
        world_T_tip[:3, :3] = self.data.site_xmat[s].reshape(3, 3)
        world_T_tip[:3, 3] = self.data.site_xpos[s]
        if frame == "world":
            pose = world_T_tip
        elif frame == "base":
            pose = np.linalg.inv(self.world_T_base(arm)) @ world_T_tip
        elif frame == "phantom":
            pose = np.linalg.inv(self.world_T_phantom()) @ world_T_tip
        else:
            raise ValueError(f"unknown frame {frame!r}; expected 'base', 'world' or 'phantom'")
        return pose[:3, 3].copy(), _matrix_quaternion(pose[:3, :3])

    # -- phantom -----------------------------------------------------------------------

    @property
    def phantom_size(self) -> np.ndarray:
        """Gel block extents (m): length (phantom x), width (y), height (z)."""
        return 2.0 * self.model.geom_size[self._phantom_geom].copy()

    def world_T_phantom(self) -> np.ndarray:
        """4x4 pose of the phantom top-surface frame in the world frame."""
        b = self._phantom_body
        return _pose_matrix(self.data.xpos[b], self.data.xquat[b])

    def probe_contact_force(self) -> float:
        """Normal force (N) the probe exerts on the phantom, summed over their contacts."""
        total = 0.0
        wrench = np.zeros(6)
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            pair = {int(contact.geom1), int(contact.geom2)}
            if self._phantom_geom in pair and pair & self._probe_geoms:
                mujoco.mj_contactForce(self.model, self.data, i, wrench)
                total += wrench[0]
        return total

    def set_target_marker(self, position: np.ndarray | None) -> None:
        """Place the debug target marker at ``position`` (phantom frame, m), or hide it.

        The marker is a site in group 5, which :meth:`render` never draws (the cameras
        must not see the target); it is for interactive viewers.
        """
        if position is None:
            self.model.site_rgba[self._target_site, 3] = 0.0
            return
        self.model.site_pos[self._target_site] = position
        self.model.site_rgba[self._target_site, 3] = 1.0

    # -- cameras -----------------------------------------------------------------------

    def render(self, camera_name: str, height: int, width: int) -> np.ndarray:
        """RGB image ``uint8 (height, width, 3)`` from camera ``camera_name``.

        One ``mujoco.Renderer`` per resolution is kept and reused.
        """
        if camera_name not in _MODEL_CAMERA:
            raise ValueError(f"unknown camera {camera_name!r}; valid names: {CAMERA_NAMES}")
        renderer = self._renderers.get((height, width))
        if renderer is None:
            load_triton_before_mesa()
            renderer = mujoco.Renderer(self.model, height, width)
            self._renderers[(height, width)] = renderer
        renderer.update_scene(self.data, camera=_MODEL_CAMERA[camera_name])
        return renderer.render()

    def render_antialiased(
        self, camera_name: str, height: int, width: int, supersample: int = 2, samples: int = 4
    ) -> np.ndarray:
        """Anti-aliased RGB image ``uint8 (height, width, 3)`` for calibration.

        Rendered ``supersample`` times larger with ``samples``-fold multisampling, then
        area-averaged down: chessboard corners to about 0.05 px instead of 0.2 px, as a
        real lens's blur would give. Same intrinsics as ``render(camera_name, height,
        width)`` (:meth:`camera_intrinsics`). Several times dearer than :meth:`render`
        (about 60 ms at 480 x 640 on CPU): not for the policy loop.
        """
        self._camera_id(camera_name)
        big = (height * supersample, width * supersample)
        limit = (self.model.vis.global_.offheight, self.model.vis.global_.offwidth)
        if big[0] > limit[0] or big[1] > limit[1]:
            raise ValueError(
                f"{supersample}x supersampling of {height}x{width} needs a {big[0]}x{big[1]} "
                f"offscreen buffer; the model's is {limit[0]}x{limit[1]}"
            )
        key = (*big, samples)  # 3-tuple keys: never a plain render() renderer
        renderer = self._renderers.get(key)
        if renderer is None:
            quality = self.model.vis.quality
            nominal, quality.offsamples = quality.offsamples, samples
            try:
                load_triton_before_mesa()
                renderer = mujoco.Renderer(self.model, *big)
            finally:
                quality.offsamples = nominal
            self._renderers[key] = renderer
        renderer.update_scene(self.data, camera=_MODEL_CAMERA[camera_name])
        image = renderer.render()
        if supersample == 1:
            return image
        return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)

    def camera_intrinsics(self, camera_name: str, height: int, width: int) -> np.ndarray:
        """3x3 pinhole camera matrix ``K`` (px) of ``render(camera_name, height, width)``.

        From the camera's vertical field of view ``fovy``: square pixels, ``f = (height /
        2) / tan(fovy / 2)``, principal point at the image centre in OpenCV's pixel
        convention (pixel centres at integers): ``((width - 1) / 2, (height - 1) / 2)``.
        No lens distortion. It maps the OpenCV optical frame of :meth:`world_T_camera`.
        """
        cam = self._camera_id(camera_name)
        if np.any(self.model.cam_sensorsize[cam] > 0):
            raise NotImplementedError(f"camera {camera_name!r} uses a sensor size, not fovy")
        focal = 0.5 * height / np.tan(0.5 * np.deg2rad(self.model.cam_fovy[cam]))
        return np.array(
            [[focal, 0.0, 0.5 * (width - 1)], [0.0, focal, 0.5 * (height - 1)], [0.0, 0.0, 1.0]]
        )

    def world_T_camera(self, camera_name: str) -> np.ndarray:
        """4x4 pose of the camera's OpenCV optical frame (x right, y down, z forward along
        the view) in the world frame."""
        cam = self._camera_id(camera_name)
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3) @ _MUJOCO_FROM_OPENCV_CAMERA
        pose[:3, 3] = self.data.cam_xpos[cam]
        return pose

    def flange_T_camera(self, arm: str) -> np.ndarray:
        """True 4x4 pose of the arm's wrist camera (OpenCV optical frame) in its flange
        frame: what hand-eye calibration estimates (ground truth for tests)."""
        world_T_flange = self.world_T_base(arm) @ self.base_T_flange(arm)
        camera = self.world_T_camera(ARM_SPECS[arm].wrist_camera)
        return np.linalg.inv(world_T_flange) @ camera

    def world_T_board(self) -> np.ndarray:
        """True 4x4 pose of the calibration board frame (:data:`CALIBRATION_BOARD`) in the
        world frame."""
        b = self._board_body
        return _pose_matrix(self.data.xpos[b], self.data.xquat[b])

    def _camera_id(self, camera_name: str) -> int:
        if camera_name not in _MODEL_CAMERA:
            raise ValueError(f"unknown camera {camera_name!r}; valid names: {CAMERA_NAMES}")
        return self.model.camera(_MODEL_CAMERA[camera_name]).id

    def close(self) -> None:
        """Free the renderers' GL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
