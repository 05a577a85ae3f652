import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from lerobot_daiss.geometry import quaternion

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
raw_quats = arrays(float, 4, elements=finite).filter(lambda q: np.linalg.norm(q) > 1e-3)


@given(raw_quats)
def test_matrix_matches_scipy_with_scalar_first_convention(q):
    q = quaternion.as_unit_quaternion(q)
    expected = Rotation.from_quat(np.roll(q, -1)).as_matrix()  # SciPy: scalar last
    np.testing.assert_allclose(quaternion.to_matrix(q), expected, atol=1e-12)
    np.testing.assert_allclose(quaternion.to_matrix(q[None])[0], expected, atol=1e-12)


@given(raw_quats)
def test_matrix_round_trip_is_same_rotation(q):
    q = quaternion.as_unit_quaternion(q)
    back = quaternion.from_matrix(quaternion.to_matrix(q))
    assert back[0] >= 0.0
    assert quaternion.angle_between(q, back) < 1e-6


def test_boundary_to_scipy_keeps_scalar_first():
    # 90° about z: scalar-first (cos 45°, 0, 0, sin 45°).
    q = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])
    rot = quaternion.to_rotation(q)
    np.testing.assert_allclose(rot.apply([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(quaternion.from_rotation(rot), q, atol=1e-12)


@given(raw_quats, raw_quats)
def test_multiply_composes_rotations(a, b):
    a, b = quaternion.as_unit_quaternion(a), quaternion.as_unit_quaternion(b)
    np.testing.assert_allclose(
        quaternion.to_matrix(quaternion.multiply(a, b)),
        quaternion.to_matrix(a) @ quaternion.to_matrix(b),
        atol=1e-12,
    )
    identity = quaternion.multiply(a, quaternion.conjugate(a))
    np.testing.assert_allclose(identity, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_angle_between_ignores_sign_and_measures_rotation_angle():
    q = np.array([1.0, 0.0, 0.0, 0.0])
    half_turn_x = np.array([0.0, 1.0, 0.0, 0.0])
    assert quaternion.angle_between(q, -q) == pytest.approx(0.0, abs=1e-7)
    assert quaternion.angle_between(q, half_turn_x) == pytest.approx(np.pi)


def test_same_hemisphere_flips_only_when_needed():
    ref = np.array([1.0, 0.0, 0.0, 0.0])
    q = np.array([-0.9, 0.1, 0.0, 0.0])
    assert quaternion.same_hemisphere(ref, q) @ ref > 0
    np.testing.assert_array_equal(quaternion.same_hemisphere(ref, -q), -q)


def test_non_unit_quaternion_is_normalised():
    np.testing.assert_allclose(quaternion.as_unit_quaternion([2.0, 0, 0, 0]), [1.0, 0, 0, 0])


@pytest.mark.parametrize(
    ("q", "message"),
    [
        ([0.0, 0.0, 0.0, 0.0], "zero length"),
        ([np.nan, 0.0, 0.0, 1.0], "non-finite"),
        ([np.inf, 0.0, 0.0, 1.0], "non-finite"),
        ([1.0, 0.0, 0.0], "4 components"),
        ([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], "zero length"),
    ],
)
def test_bad_quaternions_raise_naming_the_value(q, message):
    with pytest.raises(ValueError, match=message) as err:
        quaternion.as_unit_quaternion(q, name="probe.quat")
    assert "probe.quat" in str(err.value)


# -- any finite magnitude -----------------------------------------------------------------

unit_quats = raw_quats.map(quaternion.as_unit_quaternion)
magnitudes = st.floats(-300, 300).map(lambda k: 10.0**k)
"""Every decade of float64's finite range: q·q overflows above ~1e154 and underflows
below ~1e-154, so a plain norm turns 1e200 into inf (and q/inf into a zero quaternion)."""


@given(unit_quats, magnitudes, st.booleans())
def test_any_finite_magnitude_normalises_exactly_or_is_refused(q, magnitude, stacked):
    scaled = q * magnitude
    assume(abs(magnitude / quaternion.MIN_NORM - 1.0) > 1e-6)  # not on the threshold itself
    if stacked:  # the (..., 4) branch
        scaled = np.stack([scaled, q])
    if magnitude > quaternion.MIN_NORM:
        out = quaternion.as_unit_quaternion(scaled)
        np.testing.assert_allclose(out if not stacked else out[0], q, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-15)
    else:
        with pytest.raises(ValueError, match=r"q\.test has length .* below") as err:
            quaternion.as_unit_quaternion(scaled, name="q.test")
        assert f"{magnitude:.3g}" in str(err.value)  # says how short it is


@pytest.mark.parametrize(
    ("q", "expected"),
    [
        ([1e308, 1e308, 1e308, 1e308], [0.5, 0.5, 0.5, 0.5]),  # ‖q‖ itself overflows
        ([-1e200, 0.0, 0.0, 1e200], [-np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)]),
        ([1e200, 1.0, 0.0, 0.0], [1.0, 1e-200, 0.0, 0.0]),  # mixed magnitudes
        ([0.0, 3e-9, 4e-9, 0.0], [0.0, 0.6, 0.8, 0.0]),  # just above MIN_NORM
    ],
)
def test_extreme_components_give_the_right_direction(q, expected):
    np.testing.assert_allclose(quaternion.as_unit_quaternion(q), expected, rtol=1e-15)
    np.testing.assert_allclose(quaternion.as_unit_quaternion([q])[0], expected, rtol=1e-15)


@given(raw_quats, st.sampled_from([1.0, 1e-3, 1e200]))
def test_the_float_form_normalises_like_the_array_form(q, scale):
    q = q * scale
    floats = quaternion.unit_quaternion_floats(q)
    np.testing.assert_array_equal(floats, quaternion.as_unit_quaternion(q))
    assert quaternion.unit_quaternion_floats(q.tolist()) == floats  # any sequence of 4


@pytest.mark.parametrize(
    ("q", "message"),
    [
        ([np.nan, 0.0, 0.0, 1.0], "non-finite"),
        ([0.0, 0.0, 0.0, 0.0], "zero length"),
        ([1e-10, 0.0, 0.0, 0.0], "has length 1e-10"),
        ([1.0, 0.0, 0.0], "4 components"),
    ],
)
def test_the_float_form_refuses_what_the_array_form_refuses(q, message):
    for form in (quaternion.unit_quaternion_floats, quaternion.as_unit_quaternion):
        with pytest.raises(ValueError, match=message):
            form(np.array(q), "q")
        with pytest.raises(ValueError, match=r"^q "):
            form(np.array(q), "q")
