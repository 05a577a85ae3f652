import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lerobot_daiss.geometry import SlerpArc, quaternion, slerp

finite = st.floats(-1, 1, allow_nan=False, allow_infinity=False)
unit_quats = (
    arrays(float, 4, elements=finite)
    .filter(lambda q: np.linalg.norm(q) > 1e-2)
    .map(quaternion.as_unit_quaternion)
)
ALPHAS = np.linspace(0.0, 1.0, 21)


@given(unit_quats, unit_quats)
def test_output_is_unit_norm(q0, q1):
    out = slerp(q0, q1, ALPHAS)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-12)


@given(unit_quats, unit_quats)
def test_endpoints_are_the_inputs_as_rotations(q0, q1):
    assert quaternion.angle_between(slerp(q0, q1, 0.0), q0) < 1e-6
    assert quaternion.angle_between(slerp(q0, q1, 1.0), q1) < 1e-6


@given(unit_quats, unit_quats)
def test_stays_on_the_shorter_arc(q0, q1):
    total = quaternion.angle_between(q0, q1)  # ≤ π: the short way round
    out = slerp(q0, q1, ALPHAS)
    from_start = quaternion.angle_between(out, q0)
    to_end = quaternion.angle_between(out, q1)
    np.testing.assert_allclose(from_start + to_end, total, atol=1e-6)
    # Negating the target (same rotation) changes nothing: hemisphere rule. At exactly
    # 180° apart (q0 · q1 = 0) both arcs are equally short and the rule cannot choose.
    assume(abs(float(q0 @ q1)) > 1e-6)
    np.testing.assert_allclose(
        quaternion.angle_between(slerp(q0, -q1, ALPHAS), out), 0.0, atol=1e-6
    )


@given(unit_quats, unit_quats)
def test_constant_angular_velocity(q0, q1):
    total = quaternion.angle_between(q0, q1)
    assume(total > 1e-3)
    out = slerp(q0, q1, ALPHAS)
    steps = quaternion.angle_between(out[1:], out[:-1])
    np.testing.assert_allclose(steps, total / (len(ALPHAS) - 1), atol=1e-6)


def test_nearly_identical_inputs_take_the_linear_branch_without_nan():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = quaternion.as_unit_quaternion([1.0, 1e-9, 0.0, 0.0])
    out = slerp(q0, q1, ALPHAS)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0)


def test_half_way_between_identity_and_half_turn():
    out = slerp([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0.5)
    np.testing.assert_allclose(out, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], atol=1e-12)


@given(unit_quats, unit_quats)
def test_the_arc_is_the_shorter_one_and_half_the_rotation_angle(q0, q1):
    arc = SlerpArc(q0, -q1)
    assert float(arc.end @ q0) >= 0.0
    assert np.array_equal(arc.end, q1) or np.array_equal(arc.end, -q1)  # q1's rotation
    np.testing.assert_allclose(2.0 * arc.theta, quaternion.angle_between(q0, q1), atol=1e-6)


def test_an_array_of_alphas_gives_one_quaternion_each_in_its_shape():
    q0, q1 = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0])
    alphas = np.array([[0.0, 0.25], [0.5, 1.0]])
    out = slerp(q0, q1, alphas)
    assert out.shape == (2, 2, 4)
    np.testing.assert_array_equal(out[1, 0], slerp(q0, q1, 0.5))
    np.testing.assert_allclose(out[0, 1], [np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8)])


scales = st.tuples(st.floats(-8, 300), st.booleans()).map(lambda ks: (-1) ** ks[1] * 10.0 ** ks[0])
"""Any finite magnitude from 1e-8 (above `quaternion.MIN_NORM`) up, either sign (−q is the
same rotation as q)."""


@given(unit_quats, unit_quats, scales, scales)
def test_scaled_inputs_give_the_same_arc(q0, q1, k0, k1):
    """slerp normalises its inputs: a scaled quaternion is the same rotation, so the same
    arc (the angle of the unnormalised dot product would be wrong)."""
    assume(abs(float(q0 @ q1)) > 1e-6)  # the hemisphere is decided (see above)
    expected = slerp(q0, q1, ALPHAS)
    out = slerp(k0 * q0, k1 * q1, ALPHAS)
    np.testing.assert_allclose(quaternion.angle_between(out, expected), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    ("argument", "value", "message"),
    [
        ("q_prev", [0.0, 0.0, 0.0, 0.0], "zero length"),
        ("q_target", [0.0, 0.0, 0.0, 0.0], "zero length"),
        ("q_prev", [np.nan, 1.0, 0.0, 0.0], "non-finite"),
        ("q_target", [1.0, np.inf, 0.0, 0.0], "non-finite"),
        ("q_target", [1.0, 0.0, 0.0], "4 components"),
        ("q_prev", [[1.0, 0.0, 0.0, 0.0]], r"shape \(4,\)"),
        ("alpha", np.nan, "finite"),
        ("alpha", [0.0, np.inf], "finite"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(argument, value, message):
    inputs = {"q_prev": [1.0, 0.0, 0.0, 0.0], "q_target": [0.0, 0.0, 0.0, 1.0], "alpha": 0.5}
    inputs[argument] = value
    with pytest.raises(ValueError, match=message) as err:
        slerp(**inputs)
    assert str(err.value).startswith(argument)


@given(unit_quats, unit_quats, unit_quats)
def test_an_arc_re_aimed_in_place_is_the_new_arc(q0, q1, q2):
    arc = SlerpArc(q0, q1)
    arc.aim(tuple(q1.tolist()), tuple(q2.tolist()))
    fresh = SlerpArc(q1, q2)
    assert arc.theta == fresh.theta and arc.end_wxyz == fresh.end_wxyz
    for alpha in (0.0, 0.3, 1.0):
        assert arc.wxyz_at(alpha) == fresh.wxyz_at(alpha)
        np.testing.assert_allclose(arc.at(alpha), slerp(q1, q2, alpha), rtol=0, atol=1e-15)
