"""A nuPlan GeoPackage map, reprojected to its city UTM frame and indexed for per-scene queries.

Layers are read with pyogrio, reprojected with pyproj from the layer's CRS
(lon/lat in nuPlan's files) to the CRS the ``meta`` layer names
(``projectedCoordSystem``), and indexed with shapely STRtrees once per map.
``scene_map`` cuts what lies within a radius of the ego, moves it into the
ego frame at t0 and packs it into the scene format's padded arrays:
baseline paths (lanes and lane connectors) as centrelines, boundaries as
typed line segments (``boundary_type_fid`` is undocumented by the devkit:
the mapping is configurable, default 0 dashed, 2 solid, anything else
virtual), the drivable-area outline as road edges, the drivable area as
polygons (exterior rings; holes are not represented), crosswalks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene import LineType, SceneLimits, TrafficLightState

REQUIRED_LAYERS = ("meta", "baseline_paths", "lanes_polygons", "boundaries")
DRIVABLE_LAYERS = ("road_segments", "intersections", "generic_drivable_areas", "carpark_areas", "lanes_polygons",
                   "gen_lane_connectors_scaled_width_polygons")
LIGHT_STATES = {"green": TrafficLightState.GREEN, "yellow": TrafficLightState.YELLOW, "red": TrafficLightState.RED}


class NuPlanMap:
    """One ``map.gpkg``; build once per map and reuse for every scene of its logs."""

    def __init__(self, path: str | Path, boundary_types: dict[int, LineType], *, use_index: bool = True):
        import pyogrio
        import shapely

        self.path = Path(path)
        if not self.path.is_file():
            raise DriveMRPError(f"{self.path}: map file not found")
        try:
            layers = {str(name) for name, _ in pyogrio.list_layers(self.path)}
        except Exception as exc:  # pyogrio raises its own DataSourceError family
            raise DriveMRPError(f"{self.path}: not a readable GeoPackage ({exc})") from None
        missing = [name for name in REQUIRED_LAYERS if name not in layers]
        if missing:
            raise DriveMRPError(f"{self.path}: map layer(s) {', '.join(missing)} missing")
        self.boundary_types = boundary_types
        self.use_index = use_index  # False: brute-force queries (the bench's baseline)
        self.crs = self._projected_crs()
        self.layers = layers
        baselines = self._read("baseline_paths", ("lane_fid", "lane_connector_fid"))
        self.baselines = baselines["geometry"]
        self.baseline_lane = np.nan_to_num(baselines["lane_fid"].astype(np.float64), nan=-1).astype(np.int64)
        self.baseline_connector = np.nan_to_num(baselines["lane_connector_fid"].astype(np.float64),
                                                nan=-1).astype(np.int64)
        lanes = self._read("lanes_polygons", ("lane_group_fid", "speed_limit_mps"), fid_field="lane_fid")
        self.lane_speed = dict(zip(lanes["fid"], np.nan_to_num(lanes["speed_limit_mps"].astype(np.float64)),
                                   strict=True))
        self.lane_group = dict(zip(lanes["fid"], lanes["lane_group_fid"].astype(np.int64), strict=True))
        self.lane_polygon = dict(zip(lanes["fid"], lanes["geometry"], strict=True))
        connectors = self._read("lane_connectors", ("speed_limit_mps",), optional=True)
        self.connector_speed = dict(zip(connectors["fid"], np.nan_to_num(
            connectors.get("speed_limit_mps", np.zeros(0)).astype(np.float64)), strict=True))
        boundaries = self._read("boundaries", ("boundary_type_fid",))
        self.boundaries = boundaries["geometry"]
        self.boundary_type = np.nan_to_num(boundaries["boundary_type_fid"].astype(np.float64), nan=-1).astype(int)
        crosswalks = self._read("crosswalks", (), optional=True)
        self.crosswalks = crosswalks["geometry"]
        intersections = self._read("intersections", (), optional=True)
        self.intersections = intersections["geometry"]
        drivable = [self._read(name, (), optional=True)["geometry"] for name in DRIVABLE_LAYERS]
        self.drivable = shapely.make_valid(shapely.union_all(np.concatenate(drivable))) if any(
            len(d) for d in drivable) else shapely.Polygon()
        self.trees = {name: shapely.STRtree(geoms) for name, geoms in (
            ("baselines", self.baselines), ("boundaries", self.boundaries), ("crosswalks", self.crosswalks),
            ("intersections", self.intersections))}

    def _projected_crs(self) -> str:
        from pyogrio.raw import read

        try:
            _, _, _, fields = read(self.path, layer="meta")
        except Exception as exc:
            raise DriveMRPError(f"{self.path}: map layer 'meta' unreadable ({exc})") from None
        keys, values = (list(map(str, f)) for f in fields[:2])
        lookup = dict(zip(keys, values, strict=True))
        crs = lookup.get("projectedCoordSystem")
        if not crs:
            raise DriveMRPError(f"{self.path}: map layer 'meta' has no 'projectedCoordSystem' entry")
        import pyproj

        try:
            pyproj.CRS.from_user_input(crs)
        except pyproj.exceptions.CRSError as exc:
            raise DriveMRPError(f"{self.path}: meta.projectedCoordSystem {crs!r} is not a CRS pyproj knows "
                                f"({exc})") from None
        return crs

    def _read(self, layer: str, fields: tuple[str, ...], *, optional: bool = False,
              fid_field: str | None = None) -> dict:
        import pyproj
        import shapely
        from pyogrio.raw import read

        if layer not in self.layers:
            if optional:
                return {"fid": np.zeros(0, np.int64), "geometry": np.array([], dtype=object),
                        **{f: np.zeros(0) for f in fields}}
            raise DriveMRPError(f"{self.path}: map layer '{layer}' missing")
        try:
            meta, fids, wkb, data = read(self.path, layer=layer, return_fids=True)
        except Exception as exc:
            raise DriveMRPError(f"{self.path}: map layer '{layer}' unreadable ({exc})") from None
        names = list(meta["fields"])
        out = {}
        for field in fields + ((fid_field,) if fid_field else ()):
            if field not in names:
                raise DriveMRPError(f"{self.path}: map layer '{layer}' lacks column '{field}'")
            column = data[names.index(field)]
            out[field] = np.array([np.nan if v is None else v for v in column], dtype=np.float64) \
                if column.dtype == object else column
        out["fid"] = (out[fid_field].astype(np.int64) if fid_field else np.asarray(fids, np.int64))
        geometry = shapely.from_wkb(wkb)
        source = meta.get("crs")
        if source and source != self.crs:
            transformer = pyproj.Transformer.from_crs(source, self.crs, always_xy=True)
            geometry = shapely.transform(geometry, lambda xy: np.stack(transformer.transform(xy[:, 0], xy[:, 1]), -1))
        out["geometry"] = geometry
        return out

    # --- per scene -------------------------------------------------------------------------------

    def _near(self, name: str, geometry) -> np.ndarray:
        """Indices of the layer's geometries that intersect ``geometry`` (STRtree, or brute force)."""
        import shapely

        if self.use_index:
            return np.sort(self.trees[name].query(geometry, predicate="intersects"))
        return np.flatnonzero(shapely.intersects(self.trees[name].geometries, geometry))

    def scene_map(self, origin_xy: np.ndarray, yaw: float, limits: SceneLimits, radius_m: float,
                  lights: dict[int, str], flat: dict[str, np.ndarray]) -> dict:
        """Fill the ``road_map.*`` arrays of ``flat`` (ego frame at t0); returns facts for the scene meta."""
        import shapely

        circle = shapely.Point(*origin_xy).buffer(radius_m, quad_segs=16)
        cos, sin = np.cos(-yaw), np.sin(-yaw)

        def to_ego(geometry):
            return shapely.transform(geometry, lambda xy: np.stack(
                [cos * (xy[:, 0] - origin_xy[0]) - sin * (xy[:, 1] - origin_xy[1]),
                 sin * (xy[:, 0] - origin_xy[0]) + cos * (xy[:, 1] - origin_xy[1])], -1))

        facts = self._fill_lanes(circle, to_ego, limits, lights, flat, origin_xy)
        self._fill_lines(circle, to_ego, limits, flat)
        self._fill_polygons(circle, to_ego, limits, flat)
        ego_point = shapely.Point(*origin_xy)
        facts["in_intersection"] = bool(len(self._near("intersections", ego_point)))
        return facts

    def _fill_lanes(self, circle, to_ego, limits, lights, flat, origin_xy) -> dict:
        import shapely

        candidates = self._near("baselines", circle)
        pieces = []
        for index in candidates:
            clipped = to_ego(shapely.intersection(self.baselines[index], circle))
            for part in getattr(clipped, "geoms", [clipped]):
                if part.geom_type == "LineString" and part.length > 1.0:
                    pieces.append((part.distance(shapely.Point(0, 0)), index, part))
        pieces.sort(key=lambda item: item[0])
        lane_count, ego_lane, P = 0, None, limits.lane_points
        for slot, (distance, index, part) in enumerate(pieces[:limits.max_lanes]):
            points = shapely.line_interpolate_point(part, np.linspace(0.0, part.length, P))
            flat["road_map.lane_centerline_xy_m"][slot] = shapely.get_coordinates(points)
            flat["road_map.lane_centerline_valid"][slot] = True
            lane, connector = int(self.baseline_lane[index]), int(self.baseline_connector[index])
            if lane >= 0:
                speed = self.lane_speed.get(lane, 0.0)
                polygon = self.lane_polygon.get(lane)
                width = polygon.area / max(self.baselines[index].length, 1e-3) if polygon is not None else 3.5
            else:
                speed, width = self.connector_speed.get(connector, 0.0), 3.5
            flat["road_map.lane_width_m"][slot] = float(np.clip(width, 2.0, 6.0))
            flat["road_map.lane_speed_limit_mps"][slot] = speed
            flat["road_map.lane_traffic_light"][slot] = LIGHT_STATES.get(lights.get(connector, ""),
                                                                         TrafficLightState.UNKNOWN)
            lane_count += 1
            if ego_lane is None and distance < 2.0:
                ego_lane = lane
        facts = {"lanes_in_radius": lane_count}
        if ego_lane is not None and ego_lane >= 0:
            group = self.lane_group.get(ego_lane)
            facts["lanes_ego_direction"] = int(sum(1 for g in self.lane_group.values() if g == group))
            if self.lane_speed.get(ego_lane):
                facts["speed_limit_mps"] = round(float(self.lane_speed[ego_lane]), 2)
        return facts

    def _segments(self, geometry) -> np.ndarray:
        import shapely

        out = []
        for part in getattr(geometry, "geoms", [geometry]):
            if part.geom_type in ("LineString", "LinearRing") and not part.is_empty:
                xy = shapely.get_coordinates(part)
                out.append(np.stack([xy[:-1], xy[1:]], 1))
        return np.concatenate(out) if out else np.zeros((0, 2, 2))

    def _fill_lines(self, circle, to_ego, limits, flat) -> None:
        import shapely

        segments, types, ids = [], [], []
        for line_id, index in enumerate(self._near("boundaries", circle)):
            pieces = self._segments(to_ego(shapely.intersection(self.boundaries[index], circle)))
            segments.append(pieces)
            types.append(np.full(len(pieces), int(self.boundary_types.get(int(self.boundary_type[index]),
                                                                          LineType.VIRTUAL))))
            ids.append(np.full(len(pieces), line_id))
        edge = to_ego(shapely.intersection(shapely.boundary(self.drivable), circle)) if not self.drivable.is_empty \
            else shapely.LineString()
        pieces = self._segments(edge)
        segments.append(pieces)
        types.append(np.full(len(pieces), int(LineType.ROAD_EDGE)))
        ids.append(np.full(len(pieces), len(ids) + 100000))
        segments, types, ids = np.concatenate(segments), np.concatenate(types), np.concatenate(ids)
        order = np.argsort(np.linalg.norm(segments.mean(1), axis=-1), kind="stable")[:limits.max_line_segments]
        order = np.sort(order)  # keep each polyline's segments in their order (dash phases follow them)
        n = len(order)
        flat["road_map.line_start_xy_m"][:n] = segments[order, 0]
        flat["road_map.line_end_xy_m"][:n] = segments[order, 1]
        flat["road_map.line_type"][:n] = types[order]
        flat["road_map.line_id"][:n] = ids[order]
        flat["road_map.line_valid"][:n] = True

    def _fill_polygons(self, circle, to_ego, limits, flat) -> None:
        import shapely

        area = to_ego(shapely.intersection(self.drivable, circle))
        polygons = sorted((p for p in getattr(area, "geoms", [area]) if p.geom_type == "Polygon" and p.area > 1.0),
                          key=lambda p: -p.area)[:limits.max_drivable_polygons]
        for slot, polygon in enumerate(polygons):
            ring = _fit_ring(polygon, limits.polygon_vertices)
            flat["road_map.drivable_xy_m"][slot, :len(ring)] = ring
            flat["road_map.drivable_valid"][slot, :len(ring)] = True
        crosswalks = [to_ego(self.crosswalks[i]) for i in self._near("crosswalks", circle)]
        crosswalks.sort(key=lambda p: p.distance(shapely.Point(0, 0)))
        for slot, polygon in enumerate(crosswalks[:limits.max_crosswalks]):
            ring = _fit_ring(polygon, limits.crosswalk_vertices)
            flat["road_map.crosswalk_xy_m"][slot, :len(ring)] = ring
            flat["road_map.crosswalk_valid"][slot, :len(ring)] = True


def _fit_ring(polygon, max_vertices: int) -> np.ndarray:
    """The exterior ring (without the closing point), simplified until it has at most ``max_vertices``."""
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
