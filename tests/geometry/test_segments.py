import itertools

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from lerobot_daiss.geometry import segment_distance
from lerobot_daiss.geometry.segments import (
    SegmentDistances,
    segment_distance_floats,
    segment_distances,
)

coords = st.floats(-1, 1, allow_nan=False, allow_infinity=False)
points = arrays(float, 3, elements=coords)
GRID = np.linspace(0.0, 1.0, 401)


def brute_force(p0, p1, q0, q1):
    a = p0 + GRID[:, None] * (p1 - p0)
    b = q0 + GRID[:, None] * (q1 - q0)
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min()


def grid_tolerance(p0, p1, q0, q1):
    """Largest gap between the true minimum and the grid's: half a grid step on each."""
    step = GRID[1] - GRID[0]
    return 0.5 * step * (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) + 1e-12


def check_against_brute_force(p0, p1, q0, q1):
    d, s, t = segment_distance(p0, p1, q0, q1)
    grid = brute_force(p0, p1, q0, q1)
    assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
    # Never above any sampled pair (it is the minimum) and within the grid's resolution.
    assert d <= grid + 1e-12
    assert grid - d <= grid_tolerance(p0, p1, q0, q1)
    # The returned parameters achieve the returned distance.
    gap = (p0 + s * (p1 - p0)) - (q0 + t * (q1 - q0))
    assert np.linalg.norm(gap) == pytest.approx(d, abs=1e-12)


@given(points, points, points, points)
def test_equals_sampled_minimum(p0, p1, q0, q1):
    check_against_brute_force(p0, p1, q0, q1)


@given(points, points, points, st.floats(-2, 2), st.floats(-2, 2))
def test_parallel_and_collinear_segments(p0, p1, offset, a, b):
    # Q lies along P's direction (parallel, collinear when offset ∥ P).
    q0 = p0 + offset
    q1 = q0 + (a - b) * (p1 - p0)
    check_against_brute_force(p0, p1, q0, q1)


@given(points, points)
def test_zero_length_segments(p, q):
    d, _, _ = segment_distance(p, p, q, q)
    assert d == pytest.approx(np.linalg.norm(p - q), abs=1e-12)


@given(points, points, points)
def test_point_against_segment(p, q0, q1):
    check_against_brute_force(p, p, q0, q1)
    check_against_brute_force(q0, q1, p, p)


@pytest.mark.parametrize(
    ("p0", "p1", "q0", "q1", "expected"),
    [
        # crossing at the origin
        ([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], 0.0),
        # skew, 1 apart in z
        ([-1, 0, 0], [1, 0, 0], [0, -1, 1], [0, 1, 1], 1.0),
        # parallel, overlapping, 0.5 apart
        ([0, 0, 0], [1, 0, 0], [0.5, 0.5, 0], [2, 0.5, 0], 0.5),
        # parallel, opposite directions, not overlapping: end-to-end gap (1, 0.5)
        ([0, 0, 0], [1, 0, 0], [3, 0.5, 0], [2, 0.5, 0], np.hypot(1.0, 0.5)),
        # collinear, overlapping
        ([0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0], 0.0),
        # collinear, disjoint
        ([0, 0, 0], [1, 0, 0], [3, 0, 0], [4, 0, 0], 2.0),
        # touching end to end
        ([0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 1, 0], 0.0),
        # both zero length
        ([1, 1, 1], [1, 1, 1], [1, 1, 3], [1, 1, 3], 2.0),
    ],
)
def test_exact_cases(p0, p1, q0, q1, expected):
    d, _, _ = segment_distance(*(np.array(v, float) for v in (p0, p1, q0, q1)))
    assert d == pytest.approx(expected, abs=1e-12)


# -- near-parallel, long/short, offset and crossing segments ------------------------------
#
# The reference below samples each segment densely and takes each sample's exact distance
# to the other segment (a clamped projection). Every sample is a real pair of points, so
# the reference is never below the true minimum; sampling s at step h misses the minimum
# by at most h/2 · |P| (the distance to Q changes at most |P| per unit of s), likewise for
# t, so it is at most h/2 · min(|P|, |Q|) above it. Near-parallel segments are where a
# wrong answer hides: there the distance changes by only |P| · sin θ per unit of s, so the
# reference is tight to h/2 · |P| · θ and an over-estimate of the old L·θ/2 size shows.

SAMPLES = np.linspace(0.0, 1.0, 4001)
EPS = 1e-14
"""Allowed rounding, per metre of coordinate magnitude (at least 1 m): some 50 ulps, far
below the old near-parallel error (up to 1e-7 per metre of segment)."""


def distances_to_segment(points, a0, a1):
    """Exact distance of each of ``points (N, 3)`` to the segment ``a0 a1``."""
    u = a1 - a0
    uu = float(u @ u)
    s = np.clip((points - a0) @ u / uu, 0.0, 1.0) if uu > 0.0 else np.zeros(len(points))
    return np.linalg.norm(points - a0 - s[:, None] * u, axis=1)


def sampled_minimum(p0, p1, q0, q1):
    on_p = p0 + SAMPLES[:, None] * (p1 - p0)
    on_q = q0 + SAMPLES[:, None] * (q1 - q0)
    return min(distances_to_segment(on_p, q0, q1).min(), distances_to_segment(on_q, p0, p1).min())


def sampling_bound(p0, p1, q0, q1):
    """How far `sampled_minimum` may lie above the true minimum (see above)."""
    step = SAMPLES[1] - SAMPLES[0]
    return 0.5 * step * min(np.linalg.norm(p1 - p0), np.linalg.norm(q1 - q0))


def check_against_sampling(p0, p1, q0, q1):
    d, s, t = segment_distance(p0, p1, q0, q1)
    reference = sampled_minimum(p0, p1, q0, q1)
    eps = EPS * max(1.0, *(np.abs(v).max() for v in (p0, p1, q0, q1)))
    assert d <= reference + eps, "over-estimates the distance (unsafe for the gate)"
    assert d >= reference - sampling_bound(p0, p1, q0, q1) - eps, "under-estimates it"
    gap = (p0 + s * (p1 - p0)) - (q0 + t * (q1 - q0))  # the pair it returns achieves it
    assert np.linalg.norm(gap) == pytest.approx(d, abs=eps)
    return d


unit_vectors = (
    arrays(float, 3, elements=st.floats(-1, 1))
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: v / np.linalg.norm(v))
)
small_angles = st.one_of(st.just(0.0), st.floats(-16, -2).map(lambda k: 10.0**k))
"""rad: exactly parallel, or 1e-16 … 1e-2 rad off (the old code called < 1e-7 parallel)."""
lengths = st.floats(-4, 0.5).map(lambda k: 10.0**k)
"""m: 0.1 mm to 3 m, so that long and short segments meet."""


def directions_apart(d0, other, theta, reverse):
    """``d0``, a direction ``theta`` rad from it (from −d0 if ``reverse``) towards
    ``other``, and the unit normal to both."""
    perp = other - (other @ d0) * d0
    assume(np.linalg.norm(perp) > 0.1)
    perp /= np.linalg.norm(perp)
    d1 = np.cos(theta) * d0 + np.sin(theta) * perp
    return d0, -d1 if reverse else d1, np.cross(d0, perp)


@settings(max_examples=500)
@given(
    points,
    unit_vectors,
    unit_vectors,
    small_angles,
    st.booleans(),
    lengths,
    lengths,
    st.floats(-2, 2),
    st.floats(0, 0.1),
)
def test_near_parallel_offset_segments(anchor, d0, other, theta, reverse, l1, l2, along, h):
    """Q nearly parallel to P, shifted along it by ``along`` · |P| (overlapping, touching
    or apart) and ``h`` m sideways."""
    d0, d1, normal = directions_apart(d0, other, theta, reverse)
    p0 = anchor
    q0 = anchor + along * l1 * d0 + h * normal
    check_against_sampling(p0, p0 + l1 * d0, q0, q0 + l2 * d1)


@settings(max_examples=500)
@given(
    points,
    unit_vectors,
    unit_vectors,
    small_angles,
    st.booleans(),
    lengths,
    lengths,
    st.floats(0, 1),
    st.floats(0, 1),
    st.one_of(st.just(0.0), st.floats(-12, -1).map(lambda k: 10.0**k)),
)
def test_near_parallel_crossing_segments(anchor, d0, other, theta, reverse, l1, l2, s, t, h):
    """Q crosses P at P(s) = Q(t), ``h`` m apart along their common normal: the true minimum
    is ``h`` (to rounding of the end points, which moves it by ~1e-16 m), wherever the
    crossing is and however small the angle."""
    d0, d1, normal = directions_apart(d0, other, theta, reverse)
    p0 = anchor - s * l1 * d0
    q0 = anchor + h * normal - t * l2 * d1
    d = check_against_sampling(p0, p0 + l1 * d0, q0, q0 + l2 * d1)
    assert d == pytest.approx(h, abs=EPS * max(1.0, np.abs(anchor).max() + l1 + l2))


@settings(max_examples=500)
@given(points, unit_vectors, unit_vectors, st.floats(0, np.pi), lengths, st.floats(-6, -2), points)
def test_long_against_short_segments(anchor, d0, other, theta, l1, short, offset):
    """A short segment (1 µm to 1 cm) at any angle near a long one (up to 3 m)."""
    d0, d1, _ = directions_apart(d0, other, theta, False)
    p0 = anchor
    q0 = anchor + offset * l1
    check_against_sampling(p0, p0 + l1 * d0, q0, q0 + 10.0**short * d1)
    check_against_sampling(q0, q0 + 10.0**short * d1, p0, p0 + l1 * d0)


def test_near_parallel_segments_are_not_treated_as_parallel():
    """P along x, 1 m; Q from P's start, 1 cm to the side, 2 m long and turned 1e-8 rad
    towards P. The nearest point is P's far end, 1 cm − 1 m · tan(1e-8) from Q (Q's
    projection of it is at t ≈ 0.5). Treating the lines as parallel measures from P's start
    instead and over-estimates by 1e-8 m."""
    theta = 1e-8
    p0, p1 = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    q0 = np.array([0.0, 0.01, 0.0])
    q1 = q0 + 2.0 * np.array([np.cos(theta), -np.sin(theta), 0.0])
    expected = (0.01 - np.tan(theta)) * np.cos(theta)  # distance of p1 to Q's line
    d, s, _ = segment_distance(p0, p1, q0, q1)
    assert d == pytest.approx(expected, abs=1e-15)
    assert s == 1.0


# -- the batched kernel (the collision gate's) ---------------------------------------------

pairs = st.tuples(points, points, points, points)


@given(st.lists(pairs, min_size=1, max_size=20))
def test_batched_distances_equal_the_scalar_ones(batch):
    p0, p1, q0, q1 = (np.array(v) for v in zip(*batch, strict=True))
    expected = [segment_distance(*pair)[0] for pair in batch]
    np.testing.assert_allclose(segment_distances(p0, p1, q0, q1), expected, rtol=0, atol=1e-14)


@given(points, points, points, st.floats(-2, 2), st.floats(-2, 2))
def test_batched_parallel_and_zero_length_segments(p0, p1, offset, a, b):
    q0 = p0 + offset
    q1 = q0 + (a - b) * (p1 - p0)
    cases = [(p0, p1, q0, q1), (p0, p0, q0, q1), (p0, p1, q0, q0), (p0, p0, q0, q0)]
    got = segment_distances(*(np.array(v) for v in zip(*cases, strict=True)))
    np.testing.assert_allclose(got, [segment_distance(*c)[0] for c in cases], atol=1e-14)


def test_batched_distances_broadcast_and_reuse_their_buffers():
    rng = np.random.default_rng(0)
    a0, a1 = rng.normal(size=(2, 4, 1, 3))
    b0, b1 = rng.normal(size=(2, 1, 5, 3))
    kernel = SegmentDistances((4, 5))
    first = kernel(a0, a1, b0, b1)
    for i, j in itertools.product(range(4), range(5)):
        assert first[i, j] == pytest.approx(
            segment_distance(a0[i, 0], a1[i, 0], b0[0, j], b1[0, j])[0], abs=1e-14
        )
    assert kernel(a0, a1, b0, b1) is first  # the same buffer, overwritten
    assert segment_distances(a0[0, 0], a1[0, 0], b0[0, 0], b1[0, 0]).shape == ()


def test_batched_distance_of_a_nan_end_point_is_nan():
    nan = [np.nan, 0.0, 0.0]
    assert np.isnan(segment_distances(nan, [1, 0, 0], [0, 0, 0], [0, 1, 0]))


def test_float_distance_equals_the_array_one():
    rng = np.random.default_rng(1)
    for p0, p1, q0, q1 in rng.normal(size=(50, 4, 3)):
        args = (tuple(p0.tolist()), tuple(p1.tolist()), tuple(q0.tolist()), tuple(q1.tolist()))
        assert segment_distance_floats(*args) == segment_distance(p0, p1, q0, q1)
