"""Packing a vector map into a scene: the ego's route survives the lane cap; simplified lines reach the radius."""

from __future__ import annotations

import numpy as np
import shapely

from drivemrp.sim.scene.model import LineType, SceneLimits, empty_scene
from drivemrp.sim.sources.vector_map import VectorMap, pack_scene_map


def _map(centerlines, boundaries=(), boundary_types=()):
    n = len(centerlines)
    return VectorMap(centerlines=np.array(centerlines, dtype=object), lane_speed_limit_mps=np.zeros(n),
                     lane_width_m=np.full(n, 3.5), lane_light_key=np.full(n, -1), lane_group=np.full(n, -1),
                     boundaries=np.array(list(boundaries), dtype=object),
                     boundary_types=np.array(list(boundary_types), dtype=np.int64),
                     drivable=shapely.Polygon(), crosswalks=np.array([], dtype=object),
                     intersections=np.array([], dtype=object))


def test_the_lane_that_continues_the_ego_ahead_is_kept_before_nearer_side_lanes():
    # The ego's lane ends 20 m ahead; it continues in a lane 20-70 m ahead. 40 parallel stubs lie beside the ego,
    # all nearer than the continuation: nearest-first with 32 slots would drop it.
    route = [shapely.LineString([(-20, 0), (20, 0)]), shapely.LineString([(20, 0), (70, 0)])]
    stubs = [shapely.LineString([(-5, y), (5, y)]) for y in np.linspace(3, 19, 40)]
    flat = empty_scene(SceneLimits())
    pack_scene_map(_map(stubs + route), np.zeros(2), 0.0, SceneLimits(), 80.0, {}, flat)
    lanes = flat["road_map.lane_centerline_xy_m"][flat["road_map.lane_centerline_valid"].any(-1)]
    assert len(lanes) == SceneLimits().max_lanes
    assert any(np.isclose(lane[-1, 0], 70.0, atol=0.1) for lane in lanes)      # the continuation is there
    first, second = lanes[0], lanes[1]
    assert np.isclose(first[0, 0], -20, atol=0.1) and np.isclose(second[0, 0], 20, atol=0.1)


def test_a_densely_sampled_straight_line_is_one_segment_to_the_radius():
    dense = shapely.LineString([(x, 2.0) for x in np.arange(-100, 100.01, 0.5)])   # 0.5 m vertex spacing
    lane = shapely.LineString([(-50, 0), (50, 0)])
    flat = empty_scene(SceneLimits())
    pack_scene_map(_map([lane], [dense], [LineType.SOLID]), np.zeros(2), 0.0, SceneLimits(), 80.0, {}, flat)
    valid = flat["road_map.line_valid"]
    starts, ends = flat["road_map.line_start_xy_m"][valid], flat["road_map.line_end_xy_m"][valid]
    assert valid.sum() == 1
    assert np.isclose(min(starts[0, 0], ends[0, 0]), -np.sqrt(80 ** 2 - 4), atol=0.15)  # the circle is a 64-gon
    assert np.isclose(max(starts[0, 0], ends[0, 0]), np.sqrt(80 ** 2 - 4), atol=0.15)  # the circle is a 64-gon
