"""A nuPlan GeoPackage map, reprojected to its city UTM frame and indexed for per-scene queries.

Layers are read with pyogrio, reprojected with pyproj from the layer's CRS
(lon/lat in nuPlan's files) to the CRS the ``meta`` layer names
(``projectedCoordSystem``), and indexed with shapely STRtrees once per map.
The result is a ``VectorMap`` (``drivemrp.sim.sources.vector_map``): baseline paths
(lanes and lane connectors) as centrelines, boundaries typed by
``boundary_type_fid`` (undocumented by the devkit: the mapping is
configurable, default 0 dashed, 2 solid, anything else virtual), the
drivable area as the devkit defines it (road segments, intersections,
generic drivable areas, car parks) together with the lane and connector
polygons, crosswalks and intersections. Stop polygons (``stop_polygons``,
thin areas across a lane) of the configured ``stop_polygon_type_fid`` kinds
(default: stop signs and traffic lights) become stop lines: the long midline
of each polygon's minimum rotated rectangle, typed ``STOP_LINE``.

A lane connector's width comes from its polygon
(``gen_lane_connectors_scaled_width_polygons``: area / centreline length).
Traffic-light states are stored per lane connector; a lane that approaches
the light takes the state of its straightest outgoing connector, so the lane
the ego is in knows the light ahead of it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene.model import LineType, SceneLimits
from drivemrp.sim.sources.nuplan.type_mapping import DEFAULT_STOP_LINE_TYPES, STOP_LINE_TYPES
from drivemrp.sim.sources.vector_map import VectorMap, pack_scene_map

REQUIRED_LAYERS = ("meta", "baseline_paths", "lanes_polygons", "boundaries")
CONNECTOR_POLYGONS = "gen_lane_connectors_scaled_width_polygons"
FALLBACK_CONNECTOR_WIDTH_M = 3.5
DRIVABLE_LAYERS = ("road_segments", "intersections", "generic_drivable_areas", "carpark_areas", "lanes_polygons",
                   "gen_lane_connectors_scaled_width_polygons")


def stop_line(polygon):
    """The stop line of a stop polygon: the segment joining the midpoints of its minimum rotated rectangle's
    two short sides (None for an empty or degenerate polygon)."""
    import shapely

    if polygon is None or polygon.is_empty or polygon.area <= 0:
        return None
    corners = np.asarray(shapely.minimum_rotated_rectangle(polygon).exterior.coords)[:4]
    if len(corners) < 4:
        return None
    edges = np.roll(corners, -1, axis=0) - corners
    short = int(np.argmin(np.hypot(edges[:2, 0], edges[:2, 1])))   # sides 0 / 2 or 1 / 3 are the short pair
    mid_a = corners[short] + edges[short] / 2
    mid_b = corners[short + 2] + edges[short + 2] / 2
    return shapely.LineString([mid_a, mid_b])


def _width(polygon, centreline) -> float:
    """A lane's width: its polygon's area over its centreline's length (3.5 m without a polygon)."""
    if polygon is None or polygon.is_empty:
        return FALLBACK_CONNECTOR_WIDTH_M
    return float(polygon.area / max(centreline.length, 1e-3))


def _light_keys(lane_fid: np.ndarray, connector_fid: np.ndarray, connectors: dict) -> np.ndarray:
    """Per baseline path, the lane-connector fid whose traffic-light state it shows: a connector its own; a lane
    the straightest connector leaving it (``exit_lane_fid``), so the approach lane knows the light ahead; -1 none."""
    keys = np.where(connector_fid >= 0, connector_fid, -1).astype(np.int64)
    exits = connectors.get("exit_lane_fid")
    if exits is None or not len(connectors["fid"]):
        return keys
    exits = np.nan_to_num(np.asarray(exits, np.float64), nan=-1).astype(np.int64)
    turn = np.array([_turn_rad(line) for line in connectors["geometry"]])
    for row, lane in enumerate(lane_fid):
        leaving = np.flatnonzero(exits == lane) if lane >= 0 else []
        if len(leaving):
            keys[row] = int(connectors["fid"][leaving[np.argmin(turn[leaving])]])
    return keys


def _turn_rad(line) -> float:
    """How much a connector turns: the angle between its first and last segments (pi for a degenerate one)."""
    points = np.asarray(line.coords) if line is not None and not line.is_empty else np.zeros((0, 2))
    if len(points) < 2:
        return float(np.pi)
    start, end = points[1] - points[0], points[-1] - points[-2]
    angle = np.arctan2(end[1], end[0]) - np.arctan2(start[1], start[0])
    return float(abs((angle + np.pi) % (2 * np.pi) - np.pi))


class NuPlanMap:
    """One ``map.gpkg``; build once per map and reuse for every scene of its logs."""

    def __init__(self, path: str | Path, boundary_types: dict[int, LineType], *, use_index: bool = True,
                 stop_line_types: tuple[str, ...] = DEFAULT_STOP_LINE_TYPES):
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
        self.crs = self._projected_crs()
        self.layers = layers

        def fids(values):  # nullable integer columns read as float: NULL -> -1
            return np.nan_to_num(np.asarray(values, np.float64), nan=-1).astype(np.int64)

        baselines = self._read("baseline_paths", ("lane_fid", "lane_connector_fid"))
        lane, connector = fids(baselines["lane_fid"]), fids(baselines["lane_connector_fid"])
        lanes = self._read("lanes_polygons", ("lane_group_fid", "speed_limit_mps"), fid_field="lane_fid")
        lane_row = {int(f): k for k, f in enumerate(lanes["fid"])}
        lane_speed = np.nan_to_num(np.asarray(lanes["speed_limit_mps"], np.float64))
        connectors = self._read("lane_connectors", ("speed_limit_mps",), optional=True,
                                extra_fields=("exit_lane_fid",))
        connector_speed = dict(zip(connectors["fid"].tolist(), np.nan_to_num(
            np.asarray(connectors["speed_limit_mps"], np.float64)).tolist(), strict=True))
        connector_polygons = self._read(CONNECTOR_POLYGONS, (), optional=True, fid_field="lane_connector_fid")
        connector_polygon = dict(zip(connector_polygons["fid"].tolist(), connector_polygons["geometry"]))
        rows = [lane_row.get(int(f), -1) for f in lane]
        # A lane's speed limit and group come from its polygon, its width from polygon area / centreline length;
        # a connector has its own speed limit and its width from its own polygon (3.5 m where it has none).
        speed = np.array([lane_speed[r] if r >= 0 else connector_speed.get(int(c), 0.0)
                          for r, c in zip(rows, connector, strict=True)])
        width = np.array([_width(lanes["geometry"][r] if r >= 0 else connector_polygon.get(int(c)), line)
                          for r, c, line in zip(rows, connector, baselines["geometry"], strict=True)])
        light_key = _light_keys(lane, connector, connectors)
        group = np.array([int(lanes["lane_group_fid"][r]) if r >= 0 else -1 for r in rows], dtype=np.int64)
        boundaries = self._read("boundaries", ("boundary_type_fid",))
        types = [int(boundary_types.get(int(t), LineType.VIRTUAL)) for t in fids(boundaries["boundary_type_fid"])]
        stops = self._read("stop_polygons", (), optional=True, extra_fields=("stop_polygon_type_fid",))
        wanted = {STOP_LINE_TYPES[name] for name in stop_line_types}
        kinds = stops.get("stop_polygon_type_fid")
        keep = (np.isin(fids(kinds), list(wanted)) if kinds is not None
                else np.ones(len(stops["geometry"]), bool))   # a map without the column: every stop polygon
        stop_lines = [line for line in map(stop_line, stops["geometry"][keep]) if line is not None]
        drivable = [self._read(name, (), optional=True)["geometry"] for name in DRIVABLE_LAYERS]
        self.vector = VectorMap(
            centerlines=baselines["geometry"], lane_speed_limit_mps=speed, lane_width_m=width,
            lane_light_key=light_key, lane_group=group,
            boundaries=np.concatenate([boundaries["geometry"], np.array(stop_lines, dtype=object)]),
            boundary_types=np.array(types + [int(LineType.STOP_LINE)] * len(stop_lines), dtype=np.int64),
            drivable=(shapely.make_valid(shapely.union_all(np.concatenate(drivable))) if any(len(d) for d in drivable)
                      else shapely.Polygon()),
            crosswalks=self._read("crosswalks", (), optional=True)["geometry"],
            intersections=self._read("intersections", (), optional=True)["geometry"], use_index=use_index)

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
              fid_field: str | None = None, extra_fields: tuple[str, ...] = ()) -> dict:
        """Geometry (reprojected), fids and ``fields`` of a layer (a missing one is an error); ``extra_fields``
        are read where the layer has them."""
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
        for field in fields + ((fid_field,) if fid_field else ()) + tuple(f for f in extra_fields if f in names):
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

    def scene_map(self, origin_xy: np.ndarray, yaw: float, limits: SceneLimits, radius_m: float,
                  lights: dict[int, str], flat: dict[str, np.ndarray]) -> dict:
        """Fill the ``road_map.*`` arrays of ``flat`` (ego frame at t0); ``lights`` by lane-connector fid."""
        return pack_scene_map(self.vector, origin_xy, yaw, limits, radius_m, lights, flat)
