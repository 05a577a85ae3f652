"""What a policy learns from: the probe force stays on while the expert scans, and a joint
that reaches its limit mid-turn does not make the other joints swing."""

import numpy as np
import pytest

from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician, Step
from lerobot_daiss.geometry import quaternion, slerp
from lerobot_daiss.sim.cartesian_controller import IK_JOINT_SPEED, CartesianController
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.scene import DaissScene
from lerobot_daiss.sim.simulation import DaissSimulation

SCANNING = (Step.SWEEP_START, Step.SWEEP, Step.RETURN, Step.CENTRE, Step.HOLD_VIEW)
"""The clinician's steps after the press: the probe is pressed on the gel by design."""

SCAN_FRAMES = 45
"""Frames (3 s at 15 Hz) of the scan checked per seed."""

FRAME_S = 1.0 / 15.0
TICKS_PER_FRAME = 4

SERVO_ALLOWANCE = 1.05
"""A measured joint can exceed its command's step by a few % as its servo lag changes."""


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_probe_force_never_drops_while_the_expert_scans(seed, monkeypatch):
    """Every physics step of the sweep presses the probe on the gel: no 0 N step, and no
    step below the force at which the ultrasound couples (the image never goes dark).

    With a frictional probe-gel contact the face stuck and slipped, and the contact let go
    for a physics step every few steps (0 N on ~10 % of these frames)."""
    config = SimulationConfig(camera_height=16, camera_width=16)
    sim = DaissSimulation(config)
    forces: list[float] = []
    recording = False
    physics_step = sim.scene.step

    def step_and_read(n: int = 1) -> None:
        for _ in range(n):
            physics_step()
            if recording:
                forces.append(sim.scene.probe_contact_force())

    monkeypatch.setattr(sim.scene, "step", step_and_read)
    obs = sim.reset(seed)
    expert = ScriptedClinician(seed, sim.fr3_T_panda)
    expert.reset(obs)
    frames = 0
    for _ in range(config.episode_steps):
        action = expert.act(obs)
        recording = expert.step in SCANNING
        sim.apply_action(action)
        obs = sim.observe()
        frames += recording
        if frames == SCAN_FRAMES:
            break
    sim.scene.close()
    assert frames == SCAN_FRAMES
    forces = np.array(forces)
    assert forces.size == SCAN_FRAMES * config.ticks_per_step * 10
    coupling_n = config.contact_force_n
    assert forces.min() >= coupling_n


def _needle_target(scene: DaissScene, angle_to_surface_deg: float):
    """Needle pose (Panda base) 30 mm back along its axis from the phantom's top centre,
    pointing at it from the Panda side (world −x) at ``angle_to_surface_deg``, its +x
    axis as close to world +y as the axis allows. From the ready pose, this roll turns
    Panda joint 6 into its upper limit on the way."""
    tilt = np.deg2rad(angle_to_surface_deg)
    z = np.array([-np.cos(tilt), 0.0, -np.sin(tilt)])
    x = np.array([0.0, 1.0, 0.0])
    rotation = np.column_stack((x, np.cross(z, x), z))
    position = scene.world_T_phantom()[:3, 3] - 0.03 * z
    base_T_world = np.linalg.inv(scene.world_T_base("needle"))
    return (
        base_T_world[:3, :3] @ position + base_T_world[:3, 3],
        quaternion.from_matrix(base_T_world[:3, :3] @ rotation),
    )


def test_a_joint_at_its_limit_mid_turn_does_not_make_the_others_swing():
    """The needle turns from pointing down to 30 deg from the Panda side at the clinician's
    top speeds (75 mm/s, 0.75 rad/s) while Panda joint 6 runs into its limit. No joint
    moves more than `IK_JOINT_SPEED` × 1/15 s = 0.1 rad in a frame (the IK's command
    exactly; the measured joints within their servo's few %) and the target is reached.

    At Franka's full joint speeds joints 1, 3 and 7 took over joint 6's share of the turn
    at up to 0.144 rad a frame, 0.40 rad in three frames (now 0.102 and 0.30)."""
    scene = DaissScene()
    scene.reset()
    controller = CartesianController(scene)
    goal_p, goal_q = _needle_target(scene, 30.0)
    p, q = scene.tool_pose("needle")
    measured = [scene.joint_positions("needle")]
    commanded = [scene.joint_targets("needle")]
    for _ in range(90):
        offset = goal_p - p
        distance = np.linalg.norm(offset)
        p = goal_p if distance <= 0.075 * FRAME_S else p + offset * 0.075 * FRAME_S / distance
        angle = quaternion.angle_between(q, goal_q)
        q = goal_q if angle <= 0.75 * FRAME_S else slerp(q, goal_q, 0.75 * FRAME_S / angle)
        for _ in range(TICKS_PER_FRAME):
            controller.step({"needle": (p, q)})
        measured.append(scene.joint_positions("needle"))
        commanded.append(scene.joint_targets("needle"))
    _, high = scene.joint_limits("needle")
    measured, commanded = np.array(measured), np.array(commanded)
    assert high[5] - measured[:, 5].max() < 0.01  # the manoeuvre meets joint 6's limit
    bound = IK_JOINT_SPEED * FRAME_S
    assert np.abs(np.diff(commanded, axis=0)).max() <= bound + 1e-9
    assert np.abs(np.diff(measured, axis=0)).max() <= SERVO_ALLOWANCE * bound
    position, orientation = scene.tool_pose("needle")
    assert np.linalg.norm(position - goal_p) < 1e-3
    assert np.degrees(quaternion.angle_between(orientation, goal_q)) < 0.5
    scene.close()
