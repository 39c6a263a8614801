"""A dataset-agnostic vector map in a metric world frame, and its packing into a scene's padded arrays.

Every real-data reader (nuPlan, Argoverse 2) turns its map into a
``VectorMap``: centrelines with per-lane attributes, typed boundary lines,
the drivable area, crosswalks and intersections, all shapely geometries in
the dataset's world frame (metres). ``pack_scene_map`` cuts what lies within
a radius of the ego, moves it into the ego frame at t0 and fills the scene
format's ``road_map.*`` arrays: the ego's route first (its lane and the lanes
that continue it ahead and behind, chained by shared end points), then the
other lanes nearest first, resampled to the fixed point count; boundary
polylines simplified (``LINE_SIMPLIFY_M``: straight runs become one segment,
so the segment budget reaches the map radius instead of ~40 m of densely
sampled vertices) as typed segments plus the drivable area's outline as road
edges (nearest first up to the segment budget); the
drivable area as its exterior rings (largest first) and then its holes
(nearest first) up to the polygon budget, each simplified to the vertex
budget; crosswalks.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.sim.scene.model import LineType, SceneLimits, TrafficLightState

LIGHT_STATES = {"green": TrafficLightState.GREEN, "yellow": TrafficLightState.YELLOW, "red": TrafficLightState.RED}
_ROAD_EDGE_LINE_ID = 1_000_000
LINE_SIMPLIFY_M = 0.05          # a boundary vertex within this of the line through its neighbours is dropped
ROUTE_JOIN_M = 1.0              # a lane whose first point lies this close to another's last point continues it
ROUTE_MAX_TURN_RAD = 0.8        # ... and turns at most this much where they meet
ROUTE_MAX_LANES = 12            # route pieces kept ahead of the nearest-first rest


@dataclasses.dataclass
class VectorMap:
    """Geometries (shapely, world frame) with per-element attributes; arrays align with their geometries."""

    centerlines: np.ndarray            # (L,) LineString, point order = driving direction
    lane_speed_limit_mps: np.ndarray   # (L,) 0 where unknown
    lane_width_m: np.ndarray           # (L,)
    lane_light_key: np.ndarray         # (L,) int: the key a traffic-light status dict uses, -1 none
    lane_group: np.ndarray             # (L,) int: lanes side by side in one direction share it, -1 unknown
    boundaries: np.ndarray             # (B,) LineString
    boundary_types: np.ndarray         # (B,) int LineType
    drivable: object                   # (Multi)Polygon: the drivable area's union
    crosswalks: np.ndarray             # (C,) Polygon
    intersections: np.ndarray          # (I,) Polygon
    use_index: bool = True             # False: brute-force queries (benchmark baseline)

    def __post_init__(self):
        import shapely

        self.trees = {name: shapely.STRtree(getattr(self, name))
                      for name in ("centerlines", "boundaries", "crosswalks", "intersections")}

    def near(self, name: str, geometry) -> np.ndarray:
        """Indices of ``name``'s geometries that intersect ``geometry`` (STRtree, or brute force), sorted."""
        import shapely

        if self.use_index:
            return np.sort(self.trees[name].query(geometry, predicate="intersects"))
        return np.flatnonzero(shapely.intersects(getattr(self, name), geometry))


def pack_scene_map(vmap: VectorMap, origin_xy: np.ndarray, yaw: float, limits: SceneLimits, radius_m: float,
                   lights: dict[int, str], flat: dict[str, np.ndarray]) -> dict:
    """Fill ``flat``'s ``road_map.*`` arrays for an ego at ``origin_xy`` heading ``yaw``; returns scene facts
    (``lanes_in_radius``, ``lanes_ego_direction`` and ``speed_limit_mps`` when known, ``in_intersection``)."""
    import shapely

    circle = shapely.Point(*origin_xy).buffer(radius_m, quad_segs=16)
    cos, sin = np.cos(-yaw), np.sin(-yaw)

    def to_ego(geometry):
        return shapely.transform(geometry, lambda xy: np.stack(
            [cos * (xy[:, 0] - origin_xy[0]) - sin * (xy[:, 1] - origin_xy[1]),
             sin * (xy[:, 0] - origin_xy[0]) + cos * (xy[:, 1] - origin_xy[1])], -1))

    facts = _fill_lanes(vmap, circle, to_ego, limits, lights, flat)
    _fill_lines(vmap, circle, to_ego, limits, flat)
    _fill_polygons(vmap, circle, to_ego, limits, flat)
    facts["in_intersection"] = bool(len(vmap.near("intersections", shapely.Point(*origin_xy))))
    return facts


def _fill_lanes(vmap, circle, to_ego, limits, lights, flat) -> dict:
    import shapely

    pieces = []
    indices = vmap.near("centerlines", circle)
    # One vectorised clip and move for all the lanes near (the same GEOS operations, one call each).
    for index, clipped in zip(indices, to_ego(shapely.intersection(vmap.centerlines[indices], circle))):
        for part in getattr(clipped, "geoms", [clipped]):
            if part.geom_type == "LineString" and part.length > 1.0:
                pieces.append((part.distance(shapely.Point(0, 0)), int(index), part))
    pieces.sort(key=lambda item: item[0])
    pieces = _route_first(pieces)
    ego_lane = None
    for slot, (distance, index, part) in enumerate(pieces[:limits.max_lanes]):
        points = shapely.line_interpolate_point(part, np.linspace(0.0, part.length, limits.lane_points))
        flat["road_map.lane_centerline_xy_m"][slot] = shapely.get_coordinates(points)
        flat["road_map.lane_centerline_valid"][slot] = True
        flat["road_map.lane_width_m"][slot] = float(np.clip(vmap.lane_width_m[index], 2.0, 6.0))
        flat["road_map.lane_speed_limit_mps"][slot] = vmap.lane_speed_limit_mps[index]
        flat["road_map.lane_traffic_light"][slot] = LIGHT_STATES.get(
            lights.get(int(vmap.lane_light_key[index]), ""), TrafficLightState.UNKNOWN)
        if ego_lane is None and distance < 2.0:
            ego_lane = index
    facts = {"lanes_in_radius": min(len(pieces), limits.max_lanes)}
    if ego_lane is not None:
        group = int(vmap.lane_group[ego_lane])
        if group >= 0:
            facts["lanes_ego_direction"] = int((vmap.lane_group == group).sum())
        if vmap.lane_speed_limit_mps[ego_lane] > 0:
            facts["speed_limit_mps"] = round(float(vmap.lane_speed_limit_mps[ego_lane]), 2)
    return facts


def _end_heading(line, at_start: bool) -> float:
    xy = np.asarray(line.coords)
    a, b = (xy[0], xy[1]) if at_start else (xy[-2], xy[-1])
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def _turn(a: float, b: float) -> float:
    return float(abs((b - a + np.pi) % (2 * np.pi) - np.pi))


def _route_first(pieces: list) -> list:
    """The pieces (nearest first) reordered so that the ego's route comes first: the nearest piece running the
    ego's way (heading within 0.8 rad of the ego's at its closest point), then the straightest piece continuing
    it, and so on ahead, then the same behind. The cap on lanes then cannot drop the lane that continues the
    ego's path 30 m ahead while keeping parallel lanes beside the ego."""
    import shapely

    if not pieces:
        return pieces
    origin = shapely.Point(0.0, 0.0)

    def heading_at_ego(line) -> float:
        s = line.project(origin)
        a = line.interpolate(max(s - 0.5, 0.0))
        b = line.interpolate(min(s + 0.5, line.length))
        return float(np.arctan2(b.y - a.y, b.x - a.x))

    start = next((k for k, (distance, _, part) in enumerate(pieces)
                  if distance < 2.0 and _turn(heading_at_ego(part), 0.0) < ROUTE_MAX_TURN_RAD), None)
    if start is None:
        return pieces
    route = [start]
    for forward in (True, False):
        current = start
        while len(route) < ROUTE_MAX_LANES:
            line = pieces[current][2]
            end = np.asarray(line.coords[-1] if forward else line.coords[0])
            end_heading = _end_heading(line, at_start=not forward)
            best, best_turn = None, ROUTE_MAX_TURN_RAD
            for k, (_, _, other) in enumerate(pieces):
                if k in route:
                    continue
                joint = np.asarray(other.coords[0] if forward else other.coords[-1])
                if np.hypot(*(joint - end)) > ROUTE_JOIN_M:
                    continue
                turn = _turn(end_heading, _end_heading(other, at_start=forward))
                if turn <= best_turn:
                    best, best_turn = k, turn
            if best is None:
                break
            route.append(best)
            current = best
    chosen = set(route)
    return [pieces[k] for k in route] + [p for k, p in enumerate(pieces) if k not in chosen]


def _segments(geometry) -> np.ndarray:
    import shapely

    out = []
    for part in getattr(geometry, "geoms", [geometry]):
        if part.geom_type in ("LineString", "LinearRing") and not part.is_empty:
            xy = shapely.get_coordinates(part)
            out.append(np.stack([xy[:-1], xy[1:]], 1))
    return np.concatenate(out) if out else np.zeros((0, 2, 2))


def _fill_lines(vmap, circle, to_ego, limits, flat) -> None:
    import shapely

    segments, types, ids = [], [], []
    indices = vmap.near("boundaries", circle)
    clipped = shapely.simplify(to_ego(shapely.intersection(vmap.boundaries[indices], circle)), LINE_SIMPLIFY_M,
                               preserve_topology=False)
    for index, simplified in zip(indices, clipped):
        pieces = _segments(simplified)
        segments.append(pieces)
        types.append(np.full(len(pieces), int(vmap.boundary_types[index])))
        ids.append(np.full(len(pieces), int(index)))
    if not vmap.drivable.is_empty:
        edge = to_ego(shapely.intersection(shapely.boundary(vmap.drivable), circle))
        pieces = _segments(shapely.simplify(edge, LINE_SIMPLIFY_M, preserve_topology=False))
        segments.append(pieces)
        types.append(np.full(len(pieces), int(LineType.ROAD_EDGE)))
        ids.append(np.full(len(pieces), _ROAD_EDGE_LINE_ID))
    if not segments:
        return
    segments, types, ids = np.concatenate(segments), np.concatenate(types), np.concatenate(ids)
    order = np.argsort(np.linalg.norm(segments.mean(1), axis=-1), kind="stable")[:limits.max_line_segments]
    order = np.sort(order)  # keep each polyline's segments in their order (dash phases follow them)
    n = len(order)
    flat["road_map.line_start_xy_m"][:n] = segments[order, 0]
    flat["road_map.line_end_xy_m"][:n] = segments[order, 1]
    flat["road_map.line_type"][:n] = types[order]
    flat["road_map.line_id"][:n] = ids[order]
    flat["road_map.line_valid"][:n] = True


def _fill_polygons(vmap, circle, to_ego, limits, flat) -> None:
    import shapely

    area = to_ego(shapely.intersection(vmap.drivable, circle))
    polygons = sorted((p for p in getattr(area, "geoms", [area]) if p.geom_type == "Polygon" and p.area > 1.0),
                      key=lambda p: -p.area)[:limits.max_drivable_polygons]
    # Holes (islands, medians, blocks between roads) nearest the ego first, in the slots the outlines leave.
    origin = shapely.Point(0.0, 0.0)
    holes = sorted((shapely.Polygon(ring) for p in polygons for ring in p.interiors),
                   key=lambda h: h.exterior.distance(origin))
    holes = [h for h in holes if h.area > 1.0][:limits.max_drivable_polygons - len(polygons)]
    for slot, polygon in enumerate(polygons + holes):
        ring = fit_ring(polygon, limits.polygon_vertices)
        flat["road_map.drivable_xy_m"][slot, :len(ring)] = ring
        flat["road_map.drivable_valid"][slot, :len(ring)] = True
        flat["road_map.drivable_is_hole"][slot] = slot >= len(polygons)
    crosswalks = [to_ego(vmap.crosswalks[i]) for i in vmap.near("crosswalks", circle)]
    crosswalks.sort(key=lambda p: p.distance(shapely.Point(0, 0)))
    for slot, polygon in enumerate(crosswalks[:limits.max_crosswalks]):
        ring = fit_ring(polygon, limits.crosswalk_vertices)
        flat["road_map.crosswalk_xy_m"][slot, :len(ring)] = ring
        flat["road_map.crosswalk_valid"][slot, :len(ring)] = True


def fit_ring(polygon, max_vertices: int) -> np.ndarray:
    """The exterior ring (without the closing point), simplified until it has at most ``max_vertices``
    (holes are packed as polygons of their own, see ``_fill_polygons``)."""
    import shapely

    tolerance = 0.05
    ring = np.asarray(polygon.exterior.coords)[:-1]
    while len(ring) > max_vertices:
        simpler = shapely.simplify(polygon, tolerance)
        if simpler.geom_type != "Polygon" or simpler.is_empty:
            simpler = polygon.minimum_rotated_rectangle
        ring = np.asarray(simpler.exterior.coords)[:-1]
        tolerance *= 2
    return ring
