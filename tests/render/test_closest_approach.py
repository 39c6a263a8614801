"""The BEV's closest-approach marks: the gap and the moment against shapely, t0 knowledge only, what is drawn."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from drivemrp.render import palette
from drivemrp.render.bev import BevCanvas, draw_trajectory_bev, render_bev_base, road_user_forecast
from drivemrp.render.closest_approach import (CLOSING_M, RoadUserForecast, closest_approaches, contact_point_m,
                                              ego_body_boxes, ego_runs_into)
from drivemrp.render.render_config import BevConfig
from drivemrp.sim.scene.model import scene_from_flat, scene_to_flat
from tests.render.scene_builders import straight_road_scene

CONFIG = BevConfig(width_px=256, height_px=448, framing="fixed", metres_per_pixel=0.125, draw_legend=False,
                   draw_agent_ids=False, draw_scale_bar=False, road_users_over_path_alpha=0.0,
                   closest_approach_within_m=3.0)
EGO = dict(length_m=4.8, width_m=2.0, rear_axle_to_center_m=1.4)


def _polygon(box) -> Polygon:
    x, y, heading, length, width = box
    c, s = np.cos(heading), np.sin(heading)
    corners = [(x + c * a - s * b, y + s * a + c * b) for a, b in
               ((length / 2, width / 2), (-length / 2, width / 2), (-length / 2, -width / 2), (length / 2, -width / 2))]
    return Polygon(corners)


def _forecast(boxes, velocities) -> RoadUserForecast:
    return RoadUserForecast(np.asarray(boxes, np.float64).reshape(-1, 5), np.asarray(velocities, np.float64).reshape(-1, 2),
                            np.tile(np.array(palette.VEHICLE), (len(boxes), 1)))


def _straight_path(speed_mps: float, steps: int = 30):
    t = np.arange(0, steps + 1) * 0.1                       # t0 first, as draw_trajectory_bev passes it
    return t, speed_mps * t, np.zeros_like(t), np.zeros_like(t)


@settings(max_examples=40, deadline=None)
@example(x0=7.0, y0=-2.0, vx=0.0, vy=0.0, heading=3.3e-15, speed=1.0, within=1.0)   # alongside a standing car:
# the gap is flat over 20 poses to rounding (an argmin took the last of them)
@given(x0=st.floats(5, 40), y0=st.floats(-8, 8), vx=st.floats(-10, 10), vy=st.floats(-4, 4),
       heading=st.floats(-np.pi, np.pi), speed=st.floats(0, 20), within=st.floats(0.2, 50))
def test_the_gap_and_moment_are_shapelys_smallest_distance(x0, y0, vx, vy, heading, speed, within):
    """For any road user at constant velocity and a straight plan, the chosen gap equals shapely's smallest
    distance over the poses, at the first pose where it is smallest, and the boxes are those shapely measured;
    it is chosen exactly when that distance is within ``within`` (the bounding-circle pre-filter loses none)."""
    t, x, y, h = _straight_path(speed)
    body = ego_body_boxes(x, y, h, **EGO)
    box = (x0, y0, heading, 4.5, 1.9)
    forecast = _forecast([box], [(vx, vy)])
    gaps = np.array([_polygon(body[k]).distance(_polygon((x0 + vx * t[k], y0 + vy * t[k], heading, 4.5, 1.9)))
                     for k in range(len(t))])
    found = closest_approaches(forecast, body, t, within_m=within, max_road_users=1)
    expected_k = int(np.flatnonzero(gaps <= gaps.min() + 1e-6)[0])
    closing = gaps.min() <= 1e-9 or gaps.min() <= gaps[0] - CLOSING_M
    if abs(gaps.min() - within) < 1e-6 or abs(gaps.min() - (gaps[0] - CLOSING_M)) < 1e-6:
        return                                   # on a boundary: either answer is right to rounding
    if not closing or gaps.min() > within:
        assert found == []
        return
    (approach,) = found
    assert approach.gap_m == pytest.approx(gaps.min(), abs=1e-6)
    assert gaps[approach.k] == pytest.approx(gaps.min(), abs=2e-6)
    assert (gaps[:approach.k] > gaps.min() + 0.9e-6).all() and approach.k <= expected_k + 1   # the first such pose
    assert approach.time_s == pytest.approx(t[approach.k])
    assert _polygon(approach.ego_box).distance(_polygon(approach.road_user_box)) == pytest.approx(gaps.min(), abs=1e-6)


def test_nearest_first_within_the_distance_and_at_most_the_count():
    t, x, y, h = _straight_path(10.0)
    body = ego_body_boxes(x, y, h, **EGO)
    boxes = [(25.0, 0.0, 0.0, 4.5, 1.9),     # standing in the lane: contact
             (25.0, 3.8, 0.0, 4.5, 1.9),     # in the next lane, standing: passed about 1.85 m clear
             (25.0, 9.0, 0.0, 4.5, 1.9),     # two lanes over: beyond 3 m
             (-6.0, 3.8, 0.0, 4.5, 1.9)]     # alongside behind, keeping pace: no closer than at t0
    forecast = _forecast(boxes, [(0, 0), (0, 0), (0, 0), (10.0, 0.0)])
    found = closest_approaches(forecast, body, t, within_m=3.0, max_road_users=5)
    assert [a.road_user for a in found] == [0, 1]
    assert found[0].gap_m == 0.0 and found[1].gap_m == pytest.approx(3.8 - 0.95 - 1.0)
    assert [a.road_user for a in closest_approaches(forecast, body, t, within_m=3.0, max_road_users=1)] == [0]


def _crossing_scene(future_y_m: float):
    """A car 20 m ahead in the next lane (y = 3.5 m) moving towards the ego's lane at 1.5 m/s, whose logged
    future is ``future_y_m`` off to the side: the marks may read its t0 velocity only."""
    flat = {k: v.copy() for k, v in scene_to_flat(straight_road_scene(with_agent=True)).items()}
    now = int(np.flatnonzero(np.isclose(flat["time_s"], 0.0))[0])
    flat["agents.valid"][0] = True
    flat["agents.x_m"][0] = 20.0
    flat["agents.y_m"][0] = 3.5 - 1.5 * flat["time_s"]
    flat["agents.vx_mps"][0], flat["agents.vy_mps"][0] = 0.0, -1.5
    flat["agents.y_m"][0, now + 1:] = future_y_m
    return scene_from_flat(flat)


def _drawn(scene, config=CONFIG):
    base = render_bev_base(scene, config)
    t = np.arange(1, 31) * 0.1
    image = base.copy()
    draw_trajectory_bev(image, config, 8.0 * t, np.zeros(30), np.zeros(30), np.full(30, 8.0), time_s=t,
                        forecast=road_user_forecast(scene), **{
                            "ego_length_m": 4.8, "ego_width_m": 2.0, "rear_axle_to_center_m": 1.4})
    return base, image


def test_the_marks_read_t0_only_and_show_both_bodies_where_they_meet():
    first_base, first = _drawn(_crossing_scene(future_y_m=40.0))
    second_base, second = _drawn(_crossing_scene(future_y_m=-40.0))
    assert (first_base == second_base).all() and (first == second).all()   # the logged future changes nothing
    off = BevConfig(**{**CONFIG.__dict__, "closest_approach_within_m": 0.0})
    _, without = _drawn(_crossing_scene(future_y_m=40.0), off)
    marks = np.abs(first.astype(int) - without.astype(int)).sum(-1) > 30
    canvas = BevCanvas(CONFIG)
    rows, cols = np.nonzero(marks)
    xy = np.stack([(canvas.ego_row - rows) * canvas.mpp, (canvas.centre_col - cols) * canvas.mpp], -1)
    # The ego reaches x = 20 m (its body's front at the car's back, 17.75 m) at about 1.5-2.5 s; the car then is
    # at y = 3.5 - 1.5 t: the marks lie around x = 16-24 m, both bodies in or beside the ego's lane.
    assert marks.sum() > 100
    assert (xy[:, 0] > 13).all() and (xy[:, 0] < 27).all() and (np.abs(xy[:, 1]) < 5).all()
    green = (first[marks] == palette.EGO).all(-1).sum()
    assert green > 20                                                       # the ego's outline then


@settings(max_examples=60, deadline=None)
@given(dx=st.floats(-6, 6), dy=st.floats(-3, 3), heading=st.floats(-np.pi, np.pi), length=st.floats(0.5, 12),
       width=st.floats(0.4, 3))
def test_the_contact_point_is_shapelys_overlap_centroid(dx, dy, heading, length, width):
    """Where the two bodies overlap, the ring's centre is the centroid of the overlap as shapely computes it;
    where they do not (touching at most), halfway between the centres."""
    ego, other = (1.4, 0.0, 0.0, 4.8, 2.0), (1.4 + dx, dy, heading, length, width)
    overlap = _polygon(ego).intersection(_polygon(other))
    point = contact_point_m(np.array(ego), np.array(other))
    if overlap.area > 1e-3:
        assert point == pytest.approx(np.array(overlap.centroid.coords[0]), abs=2e-3)
    elif overlap.area == 0.0:
        assert point == pytest.approx([1.4 + dx / 2, dy / 2], abs=1e-9)


def _standing_scene(y_m: float):
    """A car standing 25 m ahead at lateral offset ``y_m`` on the straight road."""
    flat = {k: v.copy() for k, v in scene_to_flat(straight_road_scene(with_agent=True)).items()}
    flat["agents.valid"][0] = True
    flat["agents.x_m"][0], flat["agents.y_m"][0] = 25.0, y_m
    flat["agents.vx_mps"][0], flat["agents.vy_mps"][0] = 0.0, 0.0
    flat["agents.heading_rad"][0] = 0.0
    return scene_from_flat(flat)


@pytest.mark.parametrize("y_m, ring", [(0.0, True), (3.8, False)])
def test_a_white_ring_marks_a_contact_and_only_a_contact(y_m, ring):
    """A car standing in the lane (the plan runs into its back at x = 22.75 m): a ring around that place; one in
    the next lane, passed 1.85 m clear: the marks but no ring."""
    on = BevConfig(**{**CONFIG.__dict__, "closest_approach_contact_ring_px": 16})
    _, without = _drawn(_standing_scene(y_m))
    _, with_ring = _drawn(_standing_scene(y_m), on)
    changed = np.abs(with_ring.astype(int) - without.astype(int)).sum(-1) > 30
    if not ring:
        assert not changed.any()
        return
    canvas = BevCanvas(on)
    rows, cols = np.nonzero(changed)
    x_m, y_px_m = (canvas.ego_row - rows) * canvas.mpp, (canvas.centre_col - cols) * canvas.mpp
    radius_px = np.hypot(rows - rows.mean(), cols - cols.mean())
    assert x_m.mean() == pytest.approx(22.75, abs=0.6) and abs(y_px_m.mean()) < 0.3   # centred where they meet
    assert (np.abs(radius_px - 16) < 5).mean() > 0.95                                  # a ring, 16 px in radius
    assert (with_ring[changed] >= 200).all(-1).mean() > 0.5                            # white


@settings(max_examples=200, deadline=None)
@given(ax=st.floats(-30, 30), ay=st.floats(-30, 30), heading=st.floats(-np.pi, np.pi), speed=st.floats(0, 20),
       k=st.integers(0, 5), gap=st.sampled_from([-0.5, 0.0, 0.2]))
def test_a_contact_is_the_plans_as_nuplan_tells_behind_stopped_and_t0(ax, ay, heading, speed, k, gap):
    """Against nuPlan's own formulation, with a standing road user (whose contact is the ego's once it is not
    behind, standing still itself or at t0): behind is the angle between the ego's heading vector and the vector
    from its rear axle to the road user (arccos of the normalised dot product) beyond 150 degrees."""
    rear = np.array([1.0, -2.0])
    to_user = np.array([ax, ay]) - rear
    if np.linalg.norm(to_user) < 1e-3:
        return
    cosine = np.dot([np.cos(heading), np.sin(heading)], to_user) / np.linalg.norm(to_user)
    angle_deg = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    if abs(angle_deg - 150.0) < 1e-6:
        return
    ego_box = np.array([rear[0] + 1.4 * np.cos(heading), rear[1] + 1.4 * np.sin(heading), heading, 4.8, 2.0])
    expected = gap <= 0.0 and k >= 1 and speed > 0.05 and angle_deg <= 150.0
    assert ego_runs_into(ego_box, np.array([ax, ay, 0.3, 4.5, 1.9]), np.zeros(2), k=k, gap_m=gap,
                         rear_axle_xy=rear, heading_rad=heading, speed_mps=speed) == expected


def _side_contact(ego_lateral_mps: float, road_user_lateral_mps: float):
    """The ego at 8 m/s (sideways at ``ego_lateral_mps``) beside a car in the next lane (3.2 m to its left, its
    centre 1 m behind the ego's so that the ego's front edge stays clear) at 8 m/s, drifting sideways at
    ``road_user_lateral_mps`` (negative: towards the ego): the first contact, side to side."""
    t = np.arange(0, 31) * 0.1
    x, y = 8.0 * t, ego_lateral_mps * t
    heading = np.full_like(t, np.arctan2(ego_lateral_mps, 8.0))
    speed = np.full_like(t, np.hypot(8.0, ego_lateral_mps))
    forecast = _forecast([[0.4, 3.2, 0.0, 4.8, 2.0]], [[8.0, road_user_lateral_mps]])
    body = ego_body_boxes(x, y, heading, **EGO)
    (approach,) = closest_approaches(forecast, body, t, within_m=3.0, max_road_users=1,
                                     rear_axle_xy=np.stack([x, y], -1), heading_rad=heading, speed_mps=speed)
    assert approach.gap_m <= 0.0 and approach.k >= 1
    return approach


def test_a_side_contact_is_the_plans_when_the_ego_moves_into_the_road_user_not_when_it_drifts_into_the_ego():
    assert _side_contact(ego_lateral_mps=1.5, road_user_lateral_mps=0.0).ego_runs_into        # the ego swerves
    assert not _side_contact(ego_lateral_mps=0.0, road_user_lateral_mps=-1.5).ego_runs_into   # the car drifts in
    assert _side_contact(ego_lateral_mps=1.5, road_user_lateral_mps=-0.5).ego_runs_into       # both; the ego more
    assert not _side_contact(ego_lateral_mps=0.5, road_user_lateral_mps=-1.5).ego_runs_into   # both; the car more


def _follower_scene(gap_behind_m: float, speed_mps: float):
    """A car ``gap_behind_m`` behind the ego in its lane, at ``speed_mps``: kept at that speed it closes on the
    ego (which drives at 8 m/s) from behind."""
    flat = {k: v.copy() for k, v in scene_to_flat(straight_road_scene(with_agent=True)).items()}
    flat["agents.valid"][0] = True
    flat["agents.x_m"][0], flat["agents.y_m"][0] = -gap_behind_m + speed_mps * flat["time_s"], 0.0
    flat["agents.vx_mps"][0], flat["agents.vy_mps"][0] = speed_mps, 0.0
    flat["agents.heading_rad"][0] = 0.0
    return scene_from_flat(flat)


def _ring_pixels(scene, speed_mps: float) -> int:
    """Pixels the ring adds: the drawing with rings on against the same with rings off (ego at ``speed_mps``)."""
    def drawn(ring_px):
        config = BevConfig(**{**CONFIG.__dict__, "closest_approach_contact_ring_px": ring_px})
        image = render_bev_base(scene, config)
        t = np.arange(1, 31) * 0.1
        draw_trajectory_bev(image, config, speed_mps * t, np.zeros(30), np.zeros(30), np.full(30, speed_mps),
                            time_s=t, forecast=road_user_forecast(scene), ego_length_m=4.8, ego_width_m=2.0,
                            rear_axle_to_center_m=1.4)
        return image
    return int((np.abs(drawn(16).astype(int) - drawn(0).astype(int)).sum(-1) > 30).sum())


def test_no_ring_where_a_road_user_runs_into_the_ego_from_behind_or_while_it_stands():
    follower = _follower_scene(gap_behind_m=9.0, speed_mps=14.0)    # closes 6 m/s on the ego's 8: contact near 0.7 s
    forecast = road_user_forecast(follower)
    t, x, y, heading = _straight_path(8.0)
    body = ego_body_boxes(x, y, heading, **EGO)
    (approach,) = closest_approaches(forecast, body, t, within_m=3.0, max_road_users=1,
                                     rear_axle_xy=np.stack([x, y], -1), heading_rad=heading, speed_mps=np.full(31, 8.0))
    assert approach.gap_m <= 0.0 and approach.k >= 1 and not approach.ego_runs_into   # the marks, no ring
    assert _ring_pixels(follower, 8.0) == 0
    # A plan driving at 8 m/s into a car standing in its lane gets its ring (the check above is not one that
    # never rings).
    assert _ring_pixels(_standing_scene(0.0), 8.0) > 100
    # An oncoming car in the ego's lane hits the standing ego: no ring (stopped ego); the moving ego: a ring.
    oncoming = _follower_scene(gap_behind_m=-30.0, speed_mps=-12.0)
    assert _ring_pixels(oncoming, 0.0) == 0
    assert _ring_pixels(oncoming, 8.0) > 100
