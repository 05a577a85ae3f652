import numpy as np
import pytest

from lerobot_daiss.control import WorkspaceLimits

BOX = WorkspaceLimits([0.2, -0.3, 0.0], [0.7, 0.3, 0.5])


def test_inside_passes_unchanged():
    result = BOX.clamp([0.4, 0.0, 0.2])
    np.testing.assert_array_equal(result.position, [0.4, 0.0, 0.2])
    assert not result.clamped


def test_far_outside_is_saturated_to_the_box_and_reported():
    result = BOX.clamp([50.0, -50.0, 0.25])
    np.testing.assert_array_equal(result.position, [0.7, -0.3, 0.25])
    assert result.clamped
    assert BOX.contains(result.position)


def test_non_finite_commands_raise_rather_than_clamp():
    with pytest.raises(ValueError, match="non-finite"):
        BOX.clamp([np.nan, 0.0, 0.2])
    with pytest.raises(ValueError, match="non-finite"):
        BOX.clamp([np.inf, 0.0, 0.2])


def test_inverted_box_is_rejected():
    with pytest.raises(ValueError, match="below the upper"):
        WorkspaceLimits([0.0, 0.0, 0.5], [1.0, 1.0, 0.4])


def test_the_float_clamp_is_the_array_clamp():
    for position in ([0.4, 0.0, 0.2], [50.0, -50.0, 0.25], [0.2, 0.3, -1.0]):
        expected = BOX.clamp(position)
        clamped, was_clamped = BOX.clamp_floats(tuple(position))
        assert clamped == tuple(expected.position.tolist())
        assert was_clamped == expected.clamped


def test_the_bounds_are_the_corners_per_axis():
    assert BOX.bounds == ((0.2, 0.7), (-0.3, 0.3), (0.0, 0.5))
