"""A tool sent at full speed through a face of its workspace box stops at the face: the
measured tool tip gets at most 0.5 mm beyond it (issue #13, item 4).

Through the Robot's sim backend at the teleoperation rate (commands and control at 60 Hz,
as `daiss-safety-eval` drives it): the tool starts 12 cm inside the box, is commanded
10 cm beyond the face (the workspace clamp puts the target on the face), and its tip is
read after every physics step.

Where the overshoot came from. The clamped target is on the face, so the overshoot is the
arm's: the target queue used to arrive at the face at its speed cap and stop dead, a step
of the velocity from 0.25 m/s to 0, and the simulated arm (mink IK, then joint position
servos) overshot it by 2.1–3.8 mm. Franka's Cartesian acceleration limits (Panda 13, FR3
9 m/s²) would not help: at 60 Hz they allow a stop within one or two ticks, and measured
that overshoots as much. Now the queue brakes for the face at ``FACE_DECELERATION``
(`target_queue.braking_speed`) and arrives at rest.

Why at most 0.5 mm (the bound). The tool follows its target like a stable linear servo
(locally, the IK and the joint servos), so its error is a sum of responses to the target's
velocity and acceleration changes. Stopped dead from speed ``v`` it overshoots by
``K_v·v``: measured above, K_v ≤ 3.8 mm / 0.25 m/s ≈ 15 ms. Braked at a constant ``a`` for
``v/a`` = 0.42 s, long against the servo's settling (≈ 0.1 s, read off the stop
responses), the tool trails the ramp with an error proportional to ``a``; the end of the
braking is a step of the acceleration from −a to 0, which the servo overshoots by
``K_a·a``; and the braking's last step (speed below ``a·Δt``) adds at most ``K_v·a·Δt``. So
the overshoot is at most ``a·(K_a + K_v·Δt)``, linear in ``a``. With the queue braking at
1 m/s², the worst face overshot by 0.64 mm (needle, top face): ``K_a + K_v·Δt`` ≤ 0.64 mm
per m/s². At ``FACE_DECELERATION`` = 0.6 m/s²: 0.6 × 0.64 ≈ 0.39 mm ≤ 0.5 mm, which is what
the test asserts face by face (measured: at most 0.38 mm).

The box's far face (`CommandPathConfig.workspace_world`, x = 0.7 m). At x = 0.8 m, as it
was, the probe's +x face was at the FR3's reach with the tool pointing down, where its
servos trail the IK by 12 mm in height while it moves, and it swung 2 mm past the face
when it stopped, braking or not; the same face is the needle box's −x face, then 22 cm in
front of the Panda's base, where its elbow reaches its joint limit and it overshot by
about 2 mm too. At 0.7 m both stop within the bound (measured 0.17 and 0.21 mm); the
procedure's tools stay below x = 0.67 m (the demonstrations' needle tips, FR3 frame).
Left out: the needle's +x face (0.95 m out along the Panda's x), beyond its reach with
the tool pointing down, so the arm never gets to it. Every episode is seed 0's.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.target_queue import FACE_DECELERATION
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.sim_follower_backend import SimFollowerBackend
from lerobot_daiss.sim.config_simulation import SimulationConfig

pytestmark = pytest.mark.timeout(300)

RATE_HZ = 60.0
APPROACH_M = 0.12
"""The tool starts this far inside the face: enough to reach the speed cap."""
BEYOND_M = 0.10
"""It is commanded this far beyond the face."""
MAX_OVERSHOOT_M = 0.5e-3

# (arm, axis, side: -1 lower face / +1 upper face, start (x, y) or None: the tool's home)
FACES = [
    ("probe", 0, -1, None),
    ("probe", 0, +1, (0.0, -0.2)),  # beside the needle arm's home (else the gate holds it)
    ("needle", 0, -1, None),
    ("probe", 1, -1, None),
    ("probe", 1, +1, None),
    ("probe", 2, -1, (0.35, -0.2)),  # beside the phantom, down to 2 cm above the table
    ("probe", 2, +1, None),
    ("needle", 1, -1, None),
    ("needle", 1, +1, None),
    ("needle", 2, -1, None),
    ("needle", 2, +1, None),
]


@pytest.fixture(scope="module")
def backend():
    simulation = SimulationConfig(policy_rate_hz=RATE_HZ, control_rate_hz=RATE_HZ)
    backend = SimFollowerBackend(SimFollowerConfig(simulation=simulation))
    backend.connect()
    yield backend
    backend.disconnect()


def overshoot_at_face(backend, arm, axis, side, start_xy, turn=None) -> float:
    """Drive ``arm``'s tool at full speed from `APPROACH_M` inside a face to `BEYOND_M`
    beyond it, turning by the quaternion ``turn`` (base frame; None: not turning) on the
    way; returns how far (m) its measured tip got beyond the face."""
    backend.start_episode(0)  # seed 0 from its start (a no-op right after connecting)
    sim = backend.sim
    probe, needle = sim.measured_tool_poses()
    box = sim.pipeline.probe_workspace if arm == "probe" else sim.pipeline.needle_workspace
    face = float(box.upper[axis] if side > 0 else box.lower[axis])
    targets = {"probe": probe, "needle": needle}
    tool = targets[arm]
    start = tool.position.copy()
    if start_xy is not None:
        start[:2] = start_xy
    start[axis] = face - side * APPROACH_M
    beyond = start.copy()
    beyond[axis] = face + side * BEYOND_M
    turned = tool.quat if turn is None else quaternion.multiply(turn, tool.quat)

    tip, emitted = [], []
    step = sim.scene.step

    def recording_step():
        step()
        tip.append(sim.scene.tool_pose(arm, "base")[0][axis])

    def send(position, quat):
        targets[arm] = Pose(position, quat)
        backend.send(targets["probe"], targets["needle"])
        queue = sim.pipeline.probe_queue if arm == "probe" else sim.pipeline.needle_queue
        emitted.append(queue.current.position[axis])

    for _ in range(round(2.5 * RATE_HZ)):  # to the start, and settle
        send(start, tool.quat)
    measured = sim.measured_tool_poses()[0 if arm == "probe" else 1]
    inside = side * (face - measured.position[axis])
    assert inside == pytest.approx(APPROACH_M, abs=2e-3)
    sim.scene.step = recording_step
    try:
        del emitted[:]
        for _ in range(round(1.5 * RATE_HZ)):  # through the face
            send(beyond, turned)
    finally:
        sim.scene.step = step

    cap = sim.pipeline.probe_queue.max_linear_speed
    speeds = np.abs(np.diff(emitted)) * RATE_HZ
    assert speeds.max() == pytest.approx(cap, rel=1e-6)  # it did come at full speed
    assert speeds[-1] == 0.0 and emitted[-1] == pytest.approx(face, abs=1e-12)  # at the face
    return float(np.max(side * (np.array(tip) - face)))


@pytest.mark.parametrize(
    ("arm", "axis", "side", "start_xy"),
    FACES,
    ids=[f"{arm}-{'xyz'[axis]}{'+' if side > 0 else '-'}" for arm, axis, side, *_ in FACES],
)
def test_a_full_speed_stop_at_a_face_overshoots_it_by_at_most_half_a_millimetre(
    backend, arm, axis, side, start_xy
):
    overshoot = overshoot_at_face(backend, arm, axis, side, start_xy)
    print(
        f"{arm} {'xyz'[axis]}{'+' if side > 0 else '-'} face: overshoot {overshoot * 1e3:.3f} mm"
        f" (braking at {FACE_DECELERATION} m/s²)"
    )
    assert overshoot <= MAX_OVERSHOOT_M


TILT_RAD = np.radians(10.0)
TURNS = [(0.0, 1.0), (1.0, 0.0), (-0.7, 0.7), (0.7, 0.7)]
"""Horizontal axes (x, y) of the base frame the tool turns about, by `TILT_RAD`."""


@pytest.mark.parametrize("axis_xy", TURNS, ids=[f"about({x:g},{y:g})" for x, y in TURNS])
@pytest.mark.parametrize(
    ("arm", "axis", "side", "start_xy"),
    [("needle", 2, +1, None), ("probe", 2, +1, None), ("probe", 1, +1, None)],
    ids=["needle-z+", "probe-z+", "probe-y+"],
)
def test_a_tool_turning_on_its_way_to_a_face_stops_there_too(
    backend, arm, axis, side, start_xy, axis_xy
):
    """The excursions of ``daiss-safety-eval`` tilt the tool by up to 10° on the way out.
    Turning, the joints move along a curved path; when the servos lagged by different times
    (12–35 ms, before `sim.scene.servo_lead`), the tool left its straight path: here it
    went 0.70–1.05 mm through the needle's top face turning about three of these axes (and
    1.84 mm in the eval's excursions). Every joint now lags by the same time and the
    straight stops' bound holds (measured: at most 0.32 mm)."""
    rotvec = TILT_RAD * np.array([*axis_xy, 0.0]) / np.hypot(*axis_xy)
    turn = quaternion.from_rotation(Rotation.from_rotvec(rotvec))
    overshoot = overshoot_at_face(backend, arm, axis, side, start_xy, turn)
    print(f"{arm} {'xyz'[axis]}+ face turning about {axis_xy}: overshoot {overshoot * 1e3:.3f} mm")
    assert overshoot <= MAX_OVERSHOOT_M
