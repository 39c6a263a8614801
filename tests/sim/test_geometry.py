import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.sim.geometry import boxes_overlap, wrap_angle
from drivemrp.sim.frames import transform_points
from tests.shapely_footprints import footprints


def _random_box_pairs(seed: int, spread_m: float, n: int = 10_000):
    """Boxes a anywhere within +-spread_m of boxes b at the origin, and both as polygons shapely builds."""
    rng = np.random.default_rng(seed)
    a = np.stack([rng.uniform(-spread_m, spread_m, n), rng.uniform(-spread_m, spread_m, n),
                  rng.uniform(-np.pi, np.pi, n), rng.uniform(0.3, 12, n), rng.uniform(0.3, 3, n)], -1)
    b = np.stack([np.zeros(n), np.zeros(n), rng.uniform(-np.pi, np.pi, n),
                  rng.uniform(0.3, 12, n), rng.uniform(0.3, 3, n)], -1)
    polygons = [footprints(*np.moveaxis(boxes, -1, 0)) for boxes in (a, b)]
    return a, b, *polygons


def test_box_overlap_agrees_with_shapely_on_random_pairs():
    a, b, pa, pb = _random_box_pairs(0, 6.0)
    ours = boxes_overlap(a, b)
    theirs = shapely.area(shapely.intersection(pa, pb)) > 0
    assert 0.2 < ours.mean() < 0.8  # both outcomes well represented
    assert (ours == theirs).all()  # touching has probability 0 on random floats


def test_touching_boxes_do_not_overlap_and_margin_inflates():
    a = np.array([0.0, 0.0, 0.0, 4.0, 2.0])
    b = np.array([4.0, 0.0, 0.0, 4.0, 2.0])  # rear of b touches the front of a
    assert not boxes_overlap(a, b)
    assert boxes_overlap(a, b, margin_m=0.01)
    c = np.array([4.5, 0.0, 0.0, 4.0, 2.0])  # 0.5 m gap
    assert not boxes_overlap(a, c, margin_m=0.2)
    assert boxes_overlap(a, c, margin_m=0.3)


@settings(max_examples=200, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.1, 3.1), st.floats(-50, 50), st.floats(-50, 50))
def test_transform_preserves_distances_and_origin(x0, y0, heading, px, py):
    origin = np.array([x0, y0])
    points = np.array([[px, py], [x0, y0]])
    local = transform_points(points, origin, heading)
    np.testing.assert_allclose(local[1], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(local[0]), np.hypot(px - x0, py - y0), atol=1e-9)


@given(st.floats(-100, 100))
def test_wrap_angle_range(angle):
    wrapped = wrap_angle(np.float64(angle))
    assert -np.pi <= wrapped < np.pi
    assert np.isclose(np.cos(wrapped), np.cos(angle)) and np.isclose(np.sin(wrapped), np.sin(angle))


def test_box_distance_agrees_with_shapely():
    from drivemrp.sim.geometry import box_distance

    a, b, pa, pb = _random_box_pairs(3, 10.0)
    ours = box_distance(a, b)
    theirs = shapely.distance(pa, pb)
    assert (theirs == 0).mean() > 0.1 and (theirs > 1).mean() > 0.1
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_segments_cross_agrees_with_shapely():
    from drivemrp.sim.geometry import segments_cross

    rng = np.random.default_rng(4)
    p0, p1, q0, q1 = (rng.uniform(-5, 5, (20_000, 2)) for _ in range(4))
    ours = segments_cross(p0, p1, q0, q1)
    theirs = shapely.intersects(shapely.linestrings(np.stack([p0, p1], 1)), shapely.linestrings(np.stack([q0, q1], 1)))
    assert 0.1 < ours.mean() < 0.9
    assert (ours == theirs).all()  # touching has probability 0 on random floats
    # Ending exactly on the line is not a crossing.
    assert not segments_cross(np.array([0.0, -1.0]), np.array([0.0, 0.0]), np.array([-1.0, 0.0]), np.array([1.0, 0.0]))
