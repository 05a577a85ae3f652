"""The MuJoCo work cell: kinematics vs Franka's DH table, limits, layout, randomisation,
contact force, cameras."""

import mujoco
import numpy as np
import pytest

from lerobot_daiss.sim.cartesian_controller import CartesianController
from lerobot_daiss.sim.scene import (
    ARM_SPECS,
    ASSETS_ENV_VAR,
    CAMERA_NAMES,
    DaissScene,
    sim_assets_dir,
)

DH_A = (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088)
DH_D = (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0)
DH_ALPHA = (0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2)
FLANGE_D = 0.107

PUBLISHED_LIMITS = {
    "fr3": (
        (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
        (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
    ),
    "panda": (
        (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    ),
}


def _rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _translation(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def dh_flange_pose(q):
    """Base → flange by Craig's modified DH: RotX(alpha) TransX(a) RotZ(q) TransZ(d)."""
    pose = np.eye(4)
    for a, d, alpha, qi in zip(DH_A, DH_D, DH_ALPHA, q, strict=True):
        pose = pose @ _rot_x(alpha) @ _translation(a, 0, 0) @ _rot_z(qi) @ _translation(0, 0, d)
    return pose @ _translation(0, 0, FLANGE_D)


def site_pose(data, site_id):
    pose = np.eye(4)
    pose[:3, :3] = data.site_xmat[site_id].reshape(3, 3)
    pose[:3, 3] = data.site_xpos[site_id]
    return pose


@pytest.fixture
def scene():
    s = DaissScene()
    yield s
    s.close()


@pytest.mark.parametrize("arm", ["probe", "needle"])
def test_mjcf_forward_kinematics_matches_dh_chain(scene, arm):
    spec = ARM_SPECS[arm]
    flange = scene.model.site(f"{spec.prefix}flange").id
    low, high = scene.joint_limits(arm)
    rng = np.random.default_rng(7)
    for _ in range(50):
        q = rng.uniform(low, high)
        scene.set_joint_positions(arm, q)
        measured = np.linalg.inv(scene.world_T_base(arm)) @ site_pose(scene.data, flange)
        expected = dh_flange_pose(q)
        np.testing.assert_allclose(measured[:3, 3], expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(measured[:3, :3], expected[:3, :3], atol=1e-6)


@pytest.mark.parametrize("robot", ["fr3", "panda"])
def test_standalone_arm_file_matches_dh_chain(robot):
    model = mujoco.MjModel.from_xml_path(str(sim_assets_dir() / f"{robot}.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(11)
    for _ in range(20):
        data.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_kinematics(model, data)
        expected = dh_flange_pose(data.qpos)
        measured = site_pose(data, model.site("flange").id)
        np.testing.assert_allclose(measured, expected, atol=1e-6)


@pytest.mark.parametrize("arm", ["probe", "needle"])
def test_joint_limits_are_franka_published_limits(scene, arm):
    low, high = scene.joint_limits(arm)
    published_low, published_high = PUBLISHED_LIMITS[ARM_SPECS[arm].robot]
    np.testing.assert_array_equal(low, published_low)
    np.testing.assert_array_equal(high, published_high)
    prefix = ARM_SPECS[arm].prefix
    ctrl_range = np.array(
        [scene.model.actuator(f"{prefix}actuator{i}").ctrlrange for i in range(1, 8)]
    )
    np.testing.assert_allclose(ctrl_range[:, 0], published_low, atol=1e-12)
    np.testing.assert_allclose(ctrl_range[:, 1], published_high, atol=1e-12)


def test_arms_hold_still_at_the_ready_pose(scene):
    scene.step(600)
    for arm, spec in ARM_SPECS.items():
        np.testing.assert_allclose(scene.joint_positions(arm), spec.ready_q, atol=1e-5)


def test_ready_pose_keeps_both_tools_about_10_cm_above_the_phantom(scene):
    for arm in ARM_SPECS:
        position, quaternion = scene.tool_pose(arm, frame="phantom")
        assert 0.09 < position[2] < 0.11, arm
        tool_z = np.empty(9)
        mujoco.mju_quat2Mat(tool_z, quaternion)
        np.testing.assert_allclose(tool_z.reshape(3, 3)[:, 2], [0, 0, -1], atol=1e-3)


def test_frames_world_is_fr3_base_and_panda_base_is_across_the_table(scene):
    np.testing.assert_allclose(scene.world_T_base("probe"), np.eye(4), atol=1e-12)
    fr3_T_panda = scene.fr3_T_panda()
    yaw = np.deg2rad(-140.0)
    expected = _translation(1.0, 0.4, 0.0) @ _rot_z(yaw)
    np.testing.assert_allclose(fr3_T_panda, expected, atol=1e-9)


def test_tool_pose_frames_are_consistent(scene):
    p_world, q_world = scene.tool_pose("needle", frame="world")
    p_base, q_base = scene.tool_pose("needle", frame="base")
    p_phantom, _ = scene.tool_pose("needle", frame="phantom")
    base = scene.world_T_base("needle")
    np.testing.assert_allclose(base[:3, :3] @ p_base + base[:3, 3], p_world, atol=1e-12)
    phantom = scene.world_T_phantom()
    np.testing.assert_allclose(phantom[:3, :3] @ p_phantom + phantom[:3, 3], p_world, atol=1e-12)
    for q in (q_world, q_base):
        assert np.isclose(np.linalg.norm(q), 1.0)
    with pytest.raises(ValueError, match="frame"):
        scene.tool_pose("needle", frame="camera")


def test_phantom_frame_is_the_top_face_centre(scene):
    world_T_phantom = scene.world_T_phantom()
    np.testing.assert_allclose(world_T_phantom[:3, 2], [0, 0, 1], atol=1e-12)
    gel = scene.model.geom("phantom").id
    centre = scene.data.geom_xpos[gel]
    np.testing.assert_allclose(
        world_T_phantom[:3, 3] - centre, [0, 0, scene.phantom_size[2] / 2], atol=1e-12
    )
    np.testing.assert_allclose(scene.phantom_size, [0.12, 0.10, 0.07])


def test_phantom_can_be_resized_and_still_sits_on_the_table():
    scene = DaissScene(phantom_size=(0.14, 0.09, 0.05))
    np.testing.assert_allclose(scene.phantom_size, [0.14, 0.09, 0.05])
    assert np.isclose(scene.world_T_phantom()[2, 3], 0.05)
    scene.reset(seed=4)
    np.testing.assert_allclose(scene.phantom_size, [0.14, 0.09, 0.05])
    assert np.isclose(scene.world_T_phantom()[2, 3], 0.05)


def _episode_state(scene):
    return np.concatenate(
        [
            scene.world_T_phantom().ravel(),
            scene.joint_positions("probe"),
            scene.joint_positions("needle"),
            scene.model.light_diffuse.ravel(),
            scene.model.light_dir.ravel(),
        ]
    )


def test_randomisation_is_reproducible_and_seed_dependent(scene):
    scene.reset(seed=5)
    first = _episode_state(scene)
    scene.reset(seed=6)
    other = _episode_state(scene)
    scene.reset(seed=5)
    again = _episode_state(scene)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)


def test_randomised_phantom_stays_within_a_few_mm_and_degrees(scene):
    scene.reset()
    nominal = scene.world_T_phantom()
    for seed in range(10):
        scene.reset(seed=seed)
        pose = scene.world_T_phantom()
        assert np.linalg.norm(pose[:3, 3] - nominal[:3, 3]) < 0.005
        cos_angle = np.clip(np.dot(pose[:3, 0], nominal[:3, 0]), -1.0, 1.0)
        assert np.degrees(np.arccos(cos_angle)) < 3.5
        assert pose[2, 3] == nominal[2, 3]


def _press_probe(scene, controller, depth_below_surface):
    """Hold the probe face ``depth_below_surface`` (m) into the phantom; return the force."""
    phantom = scene.world_T_phantom()
    _, quaternion = scene.tool_pose("probe")
    target = (phantom[:3, 3] - depth_below_surface * phantom[:3, 2], quaternion)
    for _ in range(60):
        controller.step({"probe": target})
    return scene.probe_contact_force()


def test_probe_contact_force_rises_when_pressed_and_is_zero_above(scene):
    scene.reset(seed=2)
    controller = CartesianController(scene)
    above = _press_probe(scene, controller, -0.002)
    one_mm = _press_probe(scene, controller, 0.001)
    two_mm = _press_probe(scene, controller, 0.002)
    assert above == 0.0
    assert 1.0 < one_mm < two_mm
    assert 4.0 < two_mm < 15.0
    indentation = -scene.tool_pose("probe", frame="phantom")[0][2]
    assert 0.001 < indentation < 0.002


def test_unknown_camera_raises_with_the_valid_names(scene):
    with pytest.raises(ValueError, match="overhead"):
        scene.render("side", 96, 128)


@pytest.mark.parametrize("camera", CAMERA_NAMES)
def test_rendered_images_are_rgb_and_not_constant(scene, camera):
    image = scene.render(camera, 96, 128)
    assert image.shape == (96, 128, 3)
    assert image.dtype == np.uint8
    assert image.std() > 5.0


def test_renders_at_several_resolutions_follow_the_state(scene):
    before = scene.render("overhead", 96, 128)
    assert scene.render("overhead", 48, 64).shape == (48, 64, 3)
    scene.set_joint_positions("probe", np.array([1.0, 0, 0, -1.0, 0, 1.5, 0]))
    assert not np.array_equal(scene.render("overhead", 96, 128), before)


def test_sim_assets_dir_honours_the_environment_variable(tmp_path, monkeypatch):
    (tmp_path / "scene.xml").write_text("<mujoco/>")
    monkeypatch.setenv(ASSETS_ENV_VAR, str(tmp_path))
    assert sim_assets_dir() == tmp_path


def test_a_rendered_frame_then_torch_policies_import_in_one_process():
    """Mesa's llvmpipe and Triton each bring an LLVM: Triton imported after the first
    frame used to segfault the process (`load_triton_before_mesa`)."""
    import subprocess
    import sys

    code = (
        "from lerobot_daiss.sim.scene import DaissScene\n"
        "scene = DaissScene()\n"
        "scene.reset(0)\n"
        "scene.render('overhead', 48, 64)\n"
        "import lerobot.policies\n"
        "print('imported')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "imported" in proc.stdout
