import numpy as np
import pytest

from gcs_planner.geometry import (
    point_zone_distance,
    segment_zone_closest,
    segment_zone_distance,
    segments_clear_of_zones,
    vertical_weight,
)


def test_the_distance_to_a_ball_is_the_exact_point_to_segment_distance_in_3d() -> None:
    a, b = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.0, 0.0]])
    centres = np.array([[1.0, 1.0, 0.0], [3.0, 0.0, 0.0], [1.0, 0.0, 2.0]])
    d, t = segment_zone_closest(a, b, centres, np.ones(3))
    np.testing.assert_allclose(d, [[1.0, 1.0, 2.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(t, [[0.5, 1.0, 0.5]], rtol=0, atol=1e-15)


def test_the_distance_to_a_cylinder_ignores_altitude() -> None:
    a, b = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.0, 0.0]])
    d = segment_zone_distance(a, b, np.array([[1.0, 1.0, 5.0], [1.0, 0.0, 9.0]]), np.zeros(2))
    np.testing.assert_allclose(d, [[1.0, 0.0]], rtol=0, atol=1e-15)


def test_a_vertical_segment_is_a_point_for_a_cylinder() -> None:
    a, b = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    d, t = segment_zone_closest(a, b, np.array([[3.0, 4.0, 0.5]]), np.zeros(1))
    assert d.tolist() == [5.0] and t.tolist() == [0.0]


def test_a_point_is_a_segment_of_no_length() -> None:
    d = point_zone_distance(np.array([[1.0, 2.0, 2.0]]), np.zeros((2, 3)), [1.0, 0.0])
    np.testing.assert_allclose(d, [[3.0, 5.0 ** 0.5]], rtol=1e-15)


def test_the_shapes_have_their_weights() -> None:
    assert (vertical_weight("ball"), vertical_weight("cylinder")) == (1.0, 0.0)


@pytest.mark.parametrize(("reach", "clear"), [(0.99, True), (1.0, False), (1.01, False)])
def test_a_segment_is_clear_only_beyond_the_reach(reach: float, clear: bool) -> None:
    a, b = np.array([[0.0, 0.0, 0.0]]), np.array([[2.0, 0.0, 0.0]])
    assert segments_clear_of_zones(a, b, [[1.0, 1.0, 0.0]], [1.0], [reach]).tolist() == [clear]


def test_zones_far_from_every_segment_are_skipped_and_agree_with_the_distance() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 10, (50, 3)), rng.uniform(0, 10, (50, 3))
    centre, weight = rng.uniform(0, 10, (30, 3)), rng.integers(0, 2, 30).astype(float)
    reach = rng.uniform(0.1, 1.0, 30)
    expected = np.all(segment_zone_distance(a, b, centre, weight) > reach, axis=1)
    assert segments_clear_of_zones(a, b, centre, weight, reach).tolist() == expected.tolist()
    assert segments_clear_of_zones(a[:0], b[:0], centre, weight, reach).shape == (0,)
