import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lerobot_daiss.clinician.scripted_clinician import nominal_fr3_T_panda
from lerobot_daiss.control import (
    CollisionGate,
    CommandPathConfig,
    DualArmCommandPipeline,
    TargetQueue,
    UnsafeStartError,
    WorkspaceLimits,
)
from lerobot_daiss.geometry import Pose, make_transform, quaternion, segment_distance, slerp
from lerobot_daiss.geometry.segments import segment_distances

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool z axis pointing down (180° about x)
TOOL = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.15]])  # tip, then 15 cm back along the tool
# Panda base 1 m along FR3 x, facing the FR3 (180° about z).
FR3_T_PANDA = make_transform(quaternion.to_matrix([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])


def make_gate(radius=0.03, clearance=0.01):
    return CollisionGate(TOOL, TOOL, radius, clearance, FR3_T_PANDA)


def needle_at_fr3(position_fr3, quat=DOWN):
    """A needle pose in the Panda base frame for a tip given in the FR3 frame."""
    p = np.asarray(position_fr3, float)
    return Pose(np.array([1.0 - p[0], -p[1], p[2]]), quat)


def test_distance_uses_the_common_frame():
    gate = make_gate()
    probe = Pose(np.array([0.4, 0.0, 0.2]), DOWN)
    needle = needle_at_fr3([0.6, 0.0, 0.2])
    # Both tools vertical, 0.2 m apart in FR3 x.
    assert gate.distance(probe, needle) == pytest.approx(0.2, abs=1e-12)
    probe_pts, needle_pts = gate.segments(probe, needle)
    np.testing.assert_allclose(needle_pts[0], [0.6, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(needle_pts[1], [0.6, 0.0, 0.35], atol=1e-12)  # tool goes up
    np.testing.assert_allclose(probe_pts[1], [0.4, 0.0, 0.35], atol=1e-12)


def test_violating_command_is_blocked_and_the_arm_holds_its_last_safe_target():
    gate = make_gate()
    probe = Pose(np.array([0.4, 0.0, 0.2]), DOWN)
    needle = needle_at_fr3([0.6, 0.0, 0.2])
    gate.reset(probe, needle)
    intruding = needle_at_fr3([0.45, 0.0, 0.2])  # 5 cm from the probe < 2r + c = 7 cm
    result = gate.filter(probe, intruding)
    assert result.needle_blocked and not result.probe_blocked
    assert result.needle is needle
    assert result.d_min == pytest.approx(0.2)
    assert gate.blocked_count == 1
    # The probe may still move while the needle holds …
    nudged = Pose(np.array([0.42, 0.0, 0.2]), DOWN)
    result = gate.filter(nudged, intruding)
    assert not result.probe_blocked and result.needle_blocked
    assert result.probe is nudged
    # … and once the probe has moved clear, the same needle command passes.
    clear = Pose(np.array([0.3, 0.0, 0.2]), DOWN)
    result = gate.filter(clear, intruding)
    assert not result.probe_blocked and not result.needle_blocked
    assert result.d_min == pytest.approx(0.15)


def test_both_hold_when_neither_alone_is_safe():
    gate = make_gate()
    probe = Pose(np.array([0.4, 0.0, 0.2]), DOWN)
    needle = needle_at_fr3([0.48, 0.0, 0.2])  # 8 cm apart: safe
    gate.reset(probe, needle)
    # Each new target is unsafe against the other's held one, and against the other's new.
    result = gate.filter(Pose(np.array([0.45, 0.0, 0.2]), DOWN), needle_at_fr3([0.43, 0.0, 0.2]))
    assert result.probe_blocked and result.needle_blocked
    assert result.probe is probe and result.needle is needle


def test_unsafe_start_is_refused():
    gate = make_gate()
    with pytest.raises(UnsafeStartError, match=r"arm cylinder.*below 2r"):
        gate.reset(Pose(np.array([0.5, 0.0, 0.2]), DOWN), needle_at_fr3([0.52, 0.0, 0.2]))
    with pytest.raises(RuntimeError, match="reset"):
        gate.filter(Pose(np.array([0.5, 0.0, 0.2]), DOWN), needle_at_fr3([0.9, 0.0, 0.2]))


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="radius"):
        CollisionGate(TOOL, TOOL, -0.01, 0.01, FR3_T_PANDA)
    with pytest.raises(ValueError, match="needle_segment"):
        CollisionGate(TOOL, TOOL[:1], 0.03, 0.01, FR3_T_PANDA)
    with pytest.raises(ValueError, match="fr3_T_panda"):
        CollisionGate(TOOL, TOOL, 0.03, 0.01, np.diag([1.0, 1.0, 2.0, 1.0]))


step = arrays(float, 3, elements=st.floats(-0.05, 0.05))
tilt = arrays(float, 3, elements=st.floats(-0.4, 0.4))


@given(st.lists(st.tuples(step, tilt, step, tilt), min_size=1, max_size=60))
def test_never_passes_a_pair_closer_than_2r_plus_c(moves):
    gate = make_gate()
    probe_p, needle_p = np.array([0.4, 0.0, 0.2]), np.array([0.6, 0.0, 0.2])
    gate.reset(Pose(probe_p, DOWN), needle_at_fr3(needle_p))
    for dp, dr, dn, ds in moves:  # random walks of both tools towards and past each other
        probe_p = probe_p + dp + np.array([0.01, 0.0, 0.0])
        needle_p = needle_p + dn - np.array([0.01, 0.0, 0.0])
        probe = Pose(probe_p, quaternion.multiply(quaternion.as_unit_quaternion([1.0, *dr]), DOWN))
        needle = needle_at_fr3(
            needle_p, quaternion.multiply(quaternion.as_unit_quaternion([1.0, *ds]), DOWN)
        )
        result = gate.filter(probe, needle)
        (a0, a1), (b0, b1) = gate.segments(result.probe, result.needle)
        d = segment_distance(a0, a1, b0, b1)[0]
        assert d >= gate.threshold
        assert d >= result.d_min - 1e-12  # exact, or the coarse check's lower bound
        assert result.d_min >= gate.threshold


# -- the tools' capsules ---------------------------------------------------------------
#
# The default command path on the simulated scene's base-to-base transform. The probe tip
# frame with the probe pointing down (DOWN): x = FR3 x, y = −FR3 y, z = −FR3 z.

PATH = CommandPathConfig()
SCENE_T = nominal_fr3_T_panda()
PROBE = Pose(np.array([0.5, 0.0, 0.17]), DOWN)
"""Probe face 10 cm above the nominal phantom (FR3 base frame)."""


def needle_pointing(tip_fr3, direction_fr3) -> Pose:
    """A needle pose (Panda base frame) with its point at ``tip_fr3`` and its +z (towards
    the point) along ``direction_fr3``, both in the FR3 base frame."""
    z = np.asarray(direction_fr3, float) / np.linalg.norm(direction_fr3)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    rot = np.column_stack((x, np.cross(z, x), z))
    panda_T_fr3 = np.linalg.inv(SCENE_T)
    return Pose(
        panda_T_fr3[:3, :3] @ np.asarray(tip_fr3, float) + panda_T_fr3[:3, 3],
        quaternion.from_matrix(panda_T_fr3[:3, :3] @ rot),
    )


def gates():
    """The default gate, and the one of the arm cylinders alone as before (the needle's
    from 13 cm above its point, the probe's from 2 cm above its face)."""
    old = CollisionGate(
        ((0.0, 0.0, -0.02), (0.0, 0.0, -0.2)), PATH.needle_segment, 0.02, 0.01, SCENE_T
    )
    return PATH.gate(SCENE_T), old


def insertion_needle(offset_m: float = 0.0) -> Pose:
    """The needle of an in-plane insertion beside the probe, as the scripted clinician
    holds it (seed 0, simulated: its point 17 mm under the probe face, 32° below
    horizontal, its shaft passing 1.1 mm under the face's edge), moved ``offset_m`` towards
    the probe's face edge (negative: away)."""
    direction = np.array([-0.85, 0.0, -0.53])
    toward_edge = np.array([-0.53, 0.0, 0.85])  # ⊥ the shaft, in the imaging plane, up
    tip = np.array([0.4999, 0.0014, 0.1529]) + (0.00066 + offset_m) * toward_edge
    return needle_pointing(tip, direction)


def edge_gap(needle: Pose) -> float:
    """Distance (m) from the needle shaft to the probe face's edge on the needle side."""
    tip_fr3 = needle.in_frame(SCENE_T)
    axis = quaternion.to_matrix(tip_fr3.quat)[:, 2]
    edge = np.array([[0.524, -0.009, 0.17], [0.524, 0.009, 0.17]])
    return segment_distance(tip_fr3.position, tip_fr3.position - 0.12 * axis, *edge)[0]


def test_a_needle_shaft_crossing_the_probe_body_is_blocked():
    """The needle tilted 45° towards the probe, its shaft through the probe body 3 cm above
    the face: the arm cylinders stay 6 cm apart (the old model let it pass)."""
    gate, old = gates()
    start = needle_pointing([0.62, 0.0, 0.25], [0.0, 0.0, -1.0])
    crossing = needle_pointing([0.47, 0.0, 0.17], [-1.0, 0.0, -1.0])
    for g in (gate, old):
        g.reset(PROBE, start)
    passed = old.filter(PROBE, crossing)
    assert (passed.probe, passed.needle, passed.probe_blocked, passed.needle_blocked) == (
        PROBE,
        crossing,
        False,
        False,
    )
    assert passed.d_min == pytest.approx(0.0626, abs=1e-3)
    result = gate.filter(PROBE, crossing)
    assert result.needle_blocked and not result.probe_blocked
    assert result.needle is start
    assert gate.gaps(PROBE, crossing)[0, 1] < 0.0  # the shaft inside the probe's cylinder


def test_a_needle_shaft_into_the_probe_head_is_blocked_beside_it_not():
    """In-plane insertion geometry: the shaft 1 mm into the face's edge is blocked by the
    head's capsules (tool against tool: the arm cylinders are clear); the clinician's pose,
    1.1 mm outside the edge, passes, as does the same with the arms lagging their targets as
    they do while inserting (the probe pressed 0.7 mm short of its target, the needle
    0.3 mm behind along its axis)."""
    gate, old = gates()
    beside, into = insertion_needle(), insertion_needle(0.0021)
    assert edge_gap(beside) == pytest.approx(0.0011, abs=2e-4)
    assert gate.gaps(PROBE, into)[1:, 1:].min() < 0.0  # the shaft inside a head capsule
    assert (gate.gaps(PROBE, into)[0] >= PATH.collision_clearance).all()  # arm cylinders clear
    assert (gate.gaps(PROBE, into)[:, 0] >= PATH.collision_clearance).all()
    away = needle_pointing([0.60, 0.0, 0.25], [-0.85, 0.0, -0.53])
    gate.reset(PROBE, away)
    assert gate.filter(PROBE, into).needle_blocked
    assert not gate.filter(PROBE, beside).needle_blocked
    probe_measured = Pose(PROBE.position + [0.0, 0.0, 0.0007], PROBE.quat)
    axis = quaternion.to_matrix(beside.quat)[:, 2]  # Panda base frame
    needle_measured = Pose(beside.position - 0.0003 * axis, beside.quat)
    result = gate.filter(PROBE, beside, probe_measured, needle_measured)
    assert not result.probe_blocked and not result.needle_blocked
    assert old.reset(PROBE, into) > 0.0  # the old model did not see the head


def test_the_default_capsules_hold_the_simulated_tools():
    """Every colliding geom of the probe (fr3.xml) and the needle (panda.xml) lies inside
    its arm's capsules: sampled on their surfaces, in the tool-tip frames."""
    mujoco = pytest.importorskip("mujoco")
    from lerobot_daiss.sim.scene import DaissScene

    scene = DaissScene()
    model, data = scene.model, scene.data
    mujoco.mj_forward(model, data)
    gate = PATH.gate(np.eye(4))
    tools = {"probe": (2, gate._probe), "needle": (4, gate._needle)}  # contype, capsules
    for arm, (contype, capsules) in tools.items():
        tip_p, tip_q = scene.tool_pose(arm, "world")
        tip_rot = quaternion.to_matrix(tip_q)
        local = np.stack((capsules._a0, capsules._a1), axis=1)
        geoms = [g for g in range(model.ngeom) if model.geom_contype[g] == contype]
        assert geoms
        for g in geoms:
            points = _surface_points(model.geom_type[g], model.geom_size[g], mujoco)
            world = points @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            in_tip = (world - tip_p) @ tip_rot
            d = segment_distances(
                in_tip[:, None], in_tip[:, None], local[None, :, 0], local[None, :, 1]
            )
            outside = (d - capsules.radii[None, :]).min(axis=1)
            assert outside.max() <= 1e-9, f"{arm} geom {g} sticks out by {outside.max():.2e} m"


def _surface_points(geom_type, size, mujoco) -> np.ndarray:
    """Points on a box's, capsule's or cylinder's surface (its corners and edges too)."""
    t = np.linspace(-1.0, 1.0, 9)
    if geom_type == mujoco.mjtGeom.mjGEOM_BOX:
        grid = np.array(np.meshgrid(t, t, t)).reshape(3, -1).T
        grid = grid[(np.abs(grid) == 1.0).any(axis=1)]  # the surface
        return grid * size
    angles = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    ring = np.column_stack((np.cos(angles), np.sin(angles), np.zeros_like(angles))) * size[0]
    half = size[1]
    points = [ring + [0.0, 0.0, z] for z in np.linspace(-half, half, 9)]
    if geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE:
        points += [np.array([[0.0, 0.0, half + size[0]], [0.0, 0.0, -half - size[0]]])]
    else:  # cylinder: its end discs
        points += [ring * f + [0.0, 0.0, z] for f in (0.0, 0.5) for z in (-half, half)]
    return np.concatenate(points)


# -- the lag: the measured arms, not only their targets -------------------------------------


def lagging_arms(gate_measured: bool, ticks: int = 360):
    """The probe holds at (0.5, 0, 0.2); the needle's command spirals in from 12 cm to
    7.15 cm around it (centre segments; 2r + c = 7 cm with r = 3 cm), 0.75 turn/s. Each arm's
    tip moves a fifth of the way to its executed target per 60 Hz tick: a first-order
    tracker, on the straight line to its target (the gate's assumption), orientation fixed.
    Returns the smallest gap between the measured cylinders, and the gate's blocked count."""
    gate = make_gate()
    probe = Pose(np.array([0.5, 0.0, 0.2]), DOWN)
    start = needle_at_fr3([0.62, 0.0, 0.2])
    box = WorkspaceLimits([-2, -2, -2], [2, 2, 2])
    pipeline = DualArmCommandPipeline(
        TargetQueue(probe, 1 / 60, 1 / 60), TargetQueue(start, 1 / 60, 1 / 60), box, box, gate
    )
    measured = {"probe": probe.position.copy(), "needle": start.position.copy()}
    smallest = np.inf
    for k in range(ticks):
        angle = 2.0 * np.pi * 0.75 * k / 60.0
        radius = max(0.0715, 0.12 - 0.05 * k / 60.0)
        circling = [0.5 + radius * np.cos(angle), radius * np.sin(angle), 0.2]
        pipeline.submit(probe, needle_at_fr3(circling))
        poses = (Pose(measured["probe"], DOWN), Pose(measured["needle"], DOWN))
        result = pipeline.tick(*poses) if gate_measured else pipeline.tick()
        for arm, target in (("probe", result.probe), ("needle", result.needle)):
            measured[arm] = measured[arm] + 0.2 * (target.position - measured[arm])
        gaps = gate.gaps(Pose(measured["probe"], DOWN), Pose(measured["needle"], DOWN))
        smallest = min(smallest, float(gaps.min()))
    return smallest, gate.blocked_count


def test_a_lagging_arm_keeps_the_clearance_measured():
    """Without the measured poses the gate passes the targets on the spiral, and the
    lagging needle cuts inside it, below c (7.5 mm); with them it holds the targets whose
    way there, lag allowed for, would come too close, and the measured arms keep c."""
    unswept, _ = lagging_arms(gate_measured=False)
    swept, blocked = lagging_arms(gate_measured=True)
    assert unswept < 0.01 - 2e-3
    assert swept >= 0.01 - 1e-12
    assert blocked > 0


step3 = arrays(float, 3, elements=st.floats(-0.004, 0.004))
turn3 = arrays(float, 3, elements=st.floats(-0.05, 0.05))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(step3, turn3, step3, turn3, st.floats(0, 1), st.floats(0, 1)),
        min_size=1,
        max_size=25,
    )
)
def test_the_way_to_every_executed_pair_keeps_the_clearances(moves):
    """The default capsules, random commands near each other and measured poses lagging
    them: on the straight way from each measured pose to its executed target (sampled, any
    pace of each arm), every capsule pair keeps its clearance."""
    gate = PATH.gate(SCENE_T)
    probe = PROBE
    needle = insertion_needle(-0.004)
    gate.reset(probe, needle)
    probe_m, needle_m = probe, needle
    for dp, rp, dn, rn, fp, fn in moves:
        probe_cmd = Pose(
            probe.position + dp,
            quaternion.multiply(quaternion.as_unit_quaternion([1.0, *rp]), probe.quat),
        )
        needle_cmd = Pose(
            needle.position + dn,
            quaternion.multiply(quaternion.as_unit_quaternion([1.0, *rn]), needle.quat),
        )
        result = gate.filter(probe_cmd, needle_cmd, probe_m, needle_m)
        if not (result.probe_blocked and result.needle_blocked):
            for s, t in itertools.product((0.0, 0.3, 0.7, 1.0), repeat=2):
                gaps = gate.gaps(
                    _between(probe_m, result.probe, s), _between(needle_m, result.needle, t)
                )
                assert (gaps >= gate.pair_clearance - 1e-12).all()
        probe, needle = result.probe, result.needle
        probe_m, needle_m = _between(probe_m, probe, fp), _between(needle_m, needle, fn)


def _between(a: Pose, b: Pose, s: float) -> Pose:
    return Pose(a.position + s * (b.position - a.position), slerp(a.quat, b.quat, s))


def test_a_nan_measured_pose_holds_both_arms():
    gate = make_gate()
    probe = Pose(np.array([0.4, 0.0, 0.2]), DOWN)
    needle = needle_at_fr3([0.6, 0.0, 0.2])
    gate.reset(probe, needle)
    nan = Pose(np.full(3, np.nan), DOWN)
    result = gate.filter(Pose(np.array([0.38, 0.0, 0.2]), DOWN), needle, nan, needle)
    assert result.probe_blocked and result.needle_blocked and result.probe is probe


# -- configuration ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        (
            {"probe_tool": ((0, 0, 0, 0, 0, -0.01, 0.0),)},
            r"probe_tool\[0\] radius must be positive",
        ),
        (
            {"needle_tool": ((0, 0, 0, 0, 0, -0.1, 0.001), (0, 0, -0.1, 0, 0, -0.2, -1.0))},
            r"needle_tool\[1\] radius",
        ),
        (
            {"probe_tool": ((0, 0, -0.01, 0, 0, -0.01, 0.01),)},
            r"probe_tool\[0\] is a degenerate segment",
        ),
        ({"needle_tool": ((0, 0, 0, 0, 0, -0.1),)}, r"needle_tool must be rows of 7 numbers"),
        ({"needle_segment": ((0, 0, -0.1), (0, 0, -0.1))}, "needle_segment has zero length"),
        ({"probe_segment": ((0, 0, 0),)}, r"probe_segment must be two finite 3-D points"),
        ({"tool_clearance": -0.001}, "tool_clearance must be a non-negative length"),
        ({"collision_radius": float("nan")}, "collision_radius must be a non-negative length"),
    ],
)
def test_bad_collision_fields_are_rejected_naming_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        CommandPathConfig(**fields)


def test_without_gate_never_blocks():
    gate = PATH.without_gate().gate(SCENE_T)
    gate.reset(PROBE, insertion_needle(-0.004))
    assert not gate.filter(PROBE, insertion_needle(0.003)).needle_blocked


vector = arrays(float, 3, elements=st.floats(-1, 1))


@settings(max_examples=200, deadline=None)
@given(vector, vector, vector, vector, st.floats(0, 0.03), st.floats(0, 0.03), vector, vector)
def test_the_coarse_check_never_passes_what_the_exact_one_blocks(
    probe_offset, needle_offset, probe_lag, needle_lag, probe_lag_m, needle_lag_m, rp, rn
):
    """The coarse (hull) margin is a lower bound of the exact one, lags and turns included."""
    gate = PATH.gate(SCENE_T)
    probe = Pose(PROBE.position + 0.05 * probe_offset, PROBE.quat)
    needle_fr3 = np.array([0.56, 0.0, 0.2]) + 0.05 * needle_offset
    needle = needle_pointing(needle_fr3, [-0.85, 0.0, -0.53])
    gate.reset(PROBE, insertion_needle(-0.01))

    def lagging(pose: Pose, lag, size, turn) -> Pose:
        direction = lag / (np.linalg.norm(lag) + 1e-12)
        tilt = quaternion.as_unit_quaternion([1.0, *(0.02 * turn)])
        return Pose(pose.position - size * direction, quaternion.multiply(tilt, pose.quat))

    probe_m, needle_m = (
        lagging(probe, probe_lag, probe_lag_m, rp),
        lagging(needle, needle_lag, needle_lag_m, rn),
    )
    gate._place(0, probe, needle)
    gate._probe.measure(probe_m.quat, tuple(probe_m.position))
    gate._needle.measure(needle_m.quat, gate._in_fr3(needle_m.position))
    coarse = gate._probe.hull_distance(gate._needle) - gate._coarse_clearance
    exact = gate._exact_margins()[0, 0]
    assert coarse <= exact + 1e-12
