"""Writes a small nuPlan log DB (the 12 tables, BLOB tokens, pickled calibration) and a GeoPackage map the
way nuPlan's are (lon/lat geometries, a `meta` layer naming the UTM CRS), with known ground truth: for the
tests (nuPlan itself cannot be downloaded here) and ``drivemrp bench export``.

The road: two lanes side by side heading 30 degrees north of east in UTM 11N, a lane connector into a third
lane, boundaries of types 0 (dashed, between the lanes), 2 (solid, outer) and 3 (unknown), a crosswalk at
150 m, an intersection around the connector. The ego drives lane 1 at 10 m/s for 20 s (20 Hz sweeps); a lead
vehicle 20 m ahead at 8 m/s (missing from sweeps 100-109), a standing pedestrian, a traffic cone.
"""

from __future__ import annotations

import pickle
import sqlite3
import sys
import types
from pathlib import Path

import numpy as np

EPSG = "EPSG:32611"
ORIGIN = np.array([664700.0, 3999400.0])
HEADING = np.deg2rad(30.0)
T0_US = 1620858198000000
SWEEPS = 400
LANE_WIDTH = 3.5
LOG_NAME = "2021.05.12.22.00.38_veh-35_01008_01518"
CAMERA_TRANSLATION = [1.7, 0.0, 1.5]
INTRINSICS = [[1545.0, 0.0, 960.0], [0.0, 1545.0, 560.0], [0.0, 0.0, 1.0]]
DISTORTION = [-0.30, 0.10, 0.0005, -0.0004, -0.02]
LEAD_GAP_M, LEAD_SPEED, EGO_SPEED, EGO_START_S = 20.0, 8.0, 10.0, 20.0
MISSING_LEAD_SWEEPS = range(100, 110)

DDL = """
CREATE TABLE log (token BLOB PRIMARY KEY, vehicle_name VARCHAR(64), date VARCHAR(64), timestamp INTEGER,
  logfile VARCHAR(64), location VARCHAR(64), map_version VARCHAR(64));
CREATE TABLE ego_pose (token BLOB PRIMARY KEY, log_token BLOB NOT NULL, timestamp INTEGER, x FLOAT, y FLOAT, z FLOAT,
  qw FLOAT, qx FLOAT, qy FLOAT, qz FLOAT, vx FLOAT, vy FLOAT, vz FLOAT, acceleration_x FLOAT, acceleration_y FLOAT,
  acceleration_z FLOAT, angular_rate_x FLOAT, angular_rate_y FLOAT, angular_rate_z FLOAT, epsg INTEGER);
CREATE TABLE lidar (token BLOB PRIMARY KEY, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64),
  translation BLOB, rotation BLOB);
CREATE TABLE lidar_pc (token BLOB PRIMARY KEY, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL,
  lidar_token BLOB NOT NULL, scene_token BLOB, filename VARCHAR(128), timestamp INTEGER);
CREATE TABLE lidar_box (token BLOB PRIMARY KEY, lidar_pc_token BLOB NOT NULL, track_token BLOB NOT NULL,
  next_token BLOB, prev_token BLOB, x FLOAT, y FLOAT, z FLOAT, width FLOAT, length FLOAT, height FLOAT, vx FLOAT,
  vy FLOAT, vz FLOAT, yaw FLOAT, confidence FLOAT);
CREATE TABLE track (token BLOB PRIMARY KEY, category_token BLOB NOT NULL, width FLOAT, length FLOAT, height FLOAT);
CREATE TABLE category (token BLOB PRIMARY KEY, name VARCHAR(64), description TEXT);
CREATE TABLE scene (token BLOB PRIMARY KEY, log_token BLOB NOT NULL, name TEXT, goal_ego_pose_token BLOB,
  roadblock_ids TEXT);
CREATE TABLE scenario_tag (token BLOB PRIMARY KEY, lidar_pc_token BLOB NOT NULL, type TEXT, agent_track_token BLOB);
CREATE TABLE traffic_light_status (token BLOB PRIMARY KEY, lidar_pc_token BLOB NOT NULL, lane_connector_id INTEGER,
  status VARCHAR(8));
CREATE TABLE camera (token BLOB PRIMARY KEY, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64),
  translation BLOB, rotation BLOB, intrinsic BLOB, distortion BLOB, width FLOAT, height FLOAT);
CREATE TABLE image (token BLOB PRIMARY KEY, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL,
  camera_token BLOB NOT NULL, filename_jpg VARCHAR(128), timestamp INTEGER);
"""


def token(kind: int, index: int) -> bytes:
    return int(kind * 1_000_000 + index).to_bytes(8, "big")


def road_point(s: float, d: float = 0.0) -> np.ndarray:
    """UTM point at arc length s along the road, d to the left of lane 1's centre."""
    forward = np.array([np.cos(HEADING), np.sin(HEADING)])
    left = np.array([-np.sin(HEADING), np.cos(HEADING)])
    return ORIGIN + s * forward + d * left


def _devkit_pickle(kind: str, value) -> bytes:
    """Pickle ``value`` as the devkit's list subclass ``nuplan.database.common.data_types.<kind>``."""
    names = ["nuplan", "nuplan.database", "nuplan.database.common", "nuplan.database.common.data_types"]
    saved = {n: sys.modules.get(n) for n in names}
    try:
        for name in names:
            sys.modules[name] = types.ModuleType(name)
        module = sys.modules[names[-1]]
        cls = type(kind, (list,), {"__module__": names[-1]})
        setattr(module, kind, cls)
        return pickle.dumps(cls(value))
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old


def camera_rotation_wxyz() -> list[float]:
    """Camera (x right, y down, z forward) -> ego (x forward, y left, z up) as a quaternion (w, x, y, z)."""
    m = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    w = np.sqrt(1.0 + np.trace(m)) / 2.0
    return [w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)]


def lead_s(t_s: float) -> float:
    return EGO_START_S + LEAD_GAP_M + 1.461 + LEAD_SPEED * t_s  # box centre; the gap is from the ego rear axle


def write_log_db(path: Path, *, sensor_root: Path | None = None, location: str = "las_vegas", sweeps: int = SWEEPS,
                 extra_vehicles: int = 0) -> Path:
    """The log; ``extra_vehicles`` more vehicles drive the left lane (dense traffic, for the bench)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    connection = sqlite3.connect(path)
    connection.executescript(DDL)
    log = token(1, 0)
    connection.execute("INSERT INTO log VALUES (?,?,?,?,?,?,?)",
                       (log, "veh-35", "2021-05-12", T0_US, LOG_NAME, location, "us-nv-las-vegas-strip"))
    identity = pickle.dumps([1.0, 0.0, 0.0, 0.0])
    connection.execute("INSERT INTO lidar VALUES (?,?,?,?,?,?)",
                       (token(2, 0), log, "MergedPointCloud", "merged", pickle.dumps([0.0, 0.0, 0.0]), identity))
    categories = {"vehicle": 0, "pedestrian": 1, "traffic_cone": 3}
    for name, k in categories.items():
        connection.execute("INSERT INTO category VALUES (?,?,?)", (token(3, k), name, name))
    tracks = {"lead": (token(4, 0), "vehicle", 4.6, 1.9, 1.6), "walker": (token(4, 1), "pedestrian", 0.6, 0.6, 1.7),
              "cone": (token(4, 2), "traffic_cone", 0.4, 0.4, 0.8)}
    for n in range(extra_vehicles):
        tracks[f"extra{n}"] = (token(4, 10 + n), "vehicle", 4.5, 1.9, 1.5)
    for key, (tok, category, length, width, height) in tracks.items():
        connection.execute("INSERT INTO track VALUES (?,?,?,?,?)", (tok, token(3, categories[category]), width,
                                                                     length, height))
    for k in range(4):
        goal = token(6, min(100 * k + 150, sweeps - 1))    # a future ego pose beyond the scene
        connection.execute("INSERT INTO scene VALUES (?,?,?,?,?)", (token(5, k), log, f"scene-{k:04d}", goal, "1 2"))
    quaternion = (np.cos(HEADING / 2), 0.0, 0.0, np.sin(HEADING / 2))
    for i in range(sweeps):
        t_s = i * 0.05
        xy = road_point(EGO_START_S + EGO_SPEED * t_s)
        connection.execute("INSERT INTO ego_pose VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                           (token(6, i), log, T0_US + i * 50_000 + 3, xy[0], xy[1], 0.0, *quaternion, EGO_SPEED, 0.0,
                            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 32611))
        connection.execute("INSERT INTO lidar_pc VALUES (?,?,?,?,?,?,?,?)",
                           (token(7, i), token(7, i + 1) if i + 1 < sweeps else None, token(7, i - 1) if i else None,
                            token(6, i), token(2, 0), token(5, i // 100), f"{LOG_NAME}/MergedPointCloud/{i:016x}.pcd",
                            T0_US + i * 50_000))
        boxes = [("walker", road_point(150.0, -LANE_WIDTH / 2 - 2.5), 0.0, (0.0, 0.0)),
                 ("cone", road_point(90.0, LANE_WIDTH), 0.0, (0.0, 0.0))]
        if i not in MISSING_LEAD_SWEEPS:
            velocity = LEAD_SPEED * np.array([np.cos(HEADING), np.sin(HEADING)])
            boxes.append(("lead", road_point(lead_s(t_s)), HEADING, tuple(velocity)))
        for n in range(extra_vehicles):
            speed = 6.0 + n % 7
            velocity = speed * np.array([np.cos(HEADING), np.sin(HEADING)])
            boxes.append((f"extra{n}", road_point(8.0 * n + speed * t_s, LANE_WIDTH), HEADING, tuple(velocity)))
        for n, (key, centre, yaw, (vx, vy)) in enumerate(boxes):
            tok, _, length, width, height = tracks[key]
            connection.execute("INSERT INTO lidar_box VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                               (token(8, i * 1000 + n), token(7, i), tok, None, None, centre[0], centre[1], 0.5, width,
                                length, height, vx, vy, 0.0, yaw, 0.9))
        connection.execute("INSERT INTO traffic_light_status VALUES (?,?,?,?)", (token(9, i), token(7, i), 10, "red"))
    connection.execute("INSERT INTO scenario_tag VALUES (?,?,?,?)",
                       (token(10, 0), token(7, 100), "following_lane_with_lead", tracks["lead"][0]))
    camera = token(11, 0)
    connection.execute("INSERT INTO camera VALUES (?,?,?,?,?,?,?,?,?,?)",
                       (camera, log, "CAM_F0", "front", _devkit_pickle("Translation", CAMERA_TRANSLATION),
                        _devkit_pickle("Rotation", camera_rotation_wxyz()),
                        _devkit_pickle("CameraIntrinsic", INTRINSICS),
                        pickle.dumps(np.array(DISTORTION)), 1920.0, 1080.0))
    for k in range(sweeps // 2):
        name = f"{LOG_NAME}/CAM_F0/{k:016x}.jpg"
        connection.execute("INSERT INTO image VALUES (?,?,?,?,?,?,?)",
                           (token(12, k), None, None, token(6, 2 * k), camera, name, T0_US + k * 100_000 + 10_000))
        if sensor_root is not None:
            import cv2

            (sensor_root / name).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(sensor_root / name), np.full((108, 192, 3), 120, np.uint8))
    connection.commit()
    connection.close()
    return path


def _write_layer(path: Path, layer: str, geometries, fields: dict, geometry_type: str | None, first: bool) -> None:
    import pyproj
    import shapely
    from pyogrio.raw import write

    to_lonlat = pyproj.Transformer.from_crs(EPSG, "EPSG:4326", always_xy=True)
    wkb = None
    if geometries is not None:
        lonlat = [shapely.transform(g, lambda xy: np.stack(to_lonlat.transform(xy[:, 0], xy[:, 1]), -1))
                  for g in geometries]
        wkb = shapely.to_wkb(np.array(lonlat, dtype=object))
    write(str(path), geometry=wkb, field_data=[np.asarray(v) for v in fields.values()], fields=list(fields),
          layer=layer, driver="GPKG", crs="EPSG:4326" if geometries is not None else None,
          geometry_type=geometry_type, append=not first)


def write_map(maps_root: Path, *, projected_crs: str = EPSG, skip_layers: tuple[str, ...] = (),
              parallel_roads: int = 0) -> Path:
    """The map; ``parallel_roads`` more two-lane roads every 25 m to the right (a bigger index, for the bench)."""
    import shapely

    folder = maps_root / "us-nv-las-vegas-strip" / "9.15.1915"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "map.gpkg"
    if path.exists():
        path.unlink()

    def line(s0, s1, d):
        return shapely.LineString([road_point(s, d) for s in np.linspace(s0, s1, 31)])

    def strip(s0, s1, d0, d1):
        return shapely.Polygon([road_point(s0, d0), road_point(s1, d0), road_point(s1, d1), road_point(s0, d1)])

    layers = [
        ("meta", None, {"key": np.array(["projectedCoordSystem", "geographicCoordSystem"], dtype=object),
                        "value": np.array([projected_crs, "epsg:4326"], dtype=object)}, None),
        ("baseline_paths", [line(0, 300, 0), line(0, 300, LANE_WIDTH), line(300, 320, 0), line(320, 500, 0)],
         {"lane_fid": np.array([1, 2, np.nan, 3]), "lane_connector_fid": np.array([np.nan, np.nan, 10, np.nan])},
         "LineString"),
        ("lanes_polygons", [strip(0, 300, -LANE_WIDTH / 2, LANE_WIDTH / 2),
                            strip(0, 300, LANE_WIDTH / 2, 1.5 * LANE_WIDTH), strip(320, 500, -LANE_WIDTH / 2,
                                                                                    LANE_WIDTH / 2)],
         {"lane_fid": np.array([1, 2, 3]), "lane_group_fid": np.array([100, 100, 101]),
          "lane_index": np.array([1, 0, 0]), "left_boundary_fid": np.array([21, 22, 24]),
          "right_boundary_fid": np.array([20, 21, 23]), "speed_limit_mps": np.array([15.6, 15.6, np.nan])},
         "Polygon"),
        # The connector's fid is its id everywhere (baseline_paths.lane_connector_fid, traffic_light_status).
        ("lane_connectors", [line(300, 320, 0)], {"fid": np.array([10]), "exit_lane_fid": np.array([1]),
                                                  "entry_lane_fid": np.array([3]),
                                                  "speed_limit_mps": np.array([11.0])}, "LineString"),
        ("gen_lane_connectors_scaled_width_polygons", [strip(300, 320, -LANE_WIDTH / 2, LANE_WIDTH / 2)],
         {"lane_connector_fid": np.array([10])}, "Polygon"),
        ("boundaries", [line(0, 300, -LANE_WIDTH / 2), line(0, 300, LANE_WIDTH / 2), line(0, 300, 1.5 * LANE_WIDTH),
                        line(320, 500, -LANE_WIDTH / 2), line(320, 500, LANE_WIDTH / 2)],
         {"boundary_type_fid": np.array([2, 0, 2, 3, 3])}, "LineString"),
        ("crosswalks", [strip(148, 152, -LANE_WIDTH / 2, 1.5 * LANE_WIDTH)], {"is_marked": np.array([1])}, "Polygon"),
        ("intersections", [strip(295, 325, -6, 10)], {"intersection_type_fid": np.array([1])}, "Polygon"),
        ("road_segments", [strip(0, 300, -LANE_WIDTH / 2, 1.5 * LANE_WIDTH)], {"lane_group_fids": np.array(["100"],
                                                                                                         dtype=object)},
         "Polygon"),
        ("lane_groups_polygons", [strip(0, 300, -LANE_WIDTH / 2, 1.5 * LANE_WIDTH)], {"from_edge_fid": np.array([1])},
         "Polygon"),
        ("stop_polygons", [strip(297, 299, -LANE_WIDTH / 2, LANE_WIDTH / 2)], {"stop_polygon_type_fid": np.array([2])},
         "Polygon"),
        ("walkways", [strip(0, 300, -LANE_WIDTH / 2 - 4, -LANE_WIDTH / 2 - 1)], {"creator_id": np.array([0])},
         "Polygon"),
    ]
    for k in range(1, parallel_roads + 1):
        offset = -25.0 * k
        by_name = {layer[0]: layer for layer in layers}
        for name, extra_geometries in (("baseline_paths", [line(0, 500, offset), line(0, 500, offset + LANE_WIDTH)]),
                                       ("boundaries", [line(0, 500, offset - LANE_WIDTH / 2),
                                                       line(0, 500, offset + LANE_WIDTH / 2),
                                                       line(0, 500, offset + 1.5 * LANE_WIDTH)]),
                                       ("road_segments", [strip(0, 500, offset - LANE_WIDTH / 2,
                                                                offset + 1.5 * LANE_WIDTH)])):
            _, geometries, fields, geometry_type = by_name[name]
            geometries.extend(extra_geometries)
            for field, values in list(fields.items()):
                fill = {"lane_fid": np.nan, "lane_connector_fid": np.nan, "boundary_type_fid": 0}.get(field, values[0])
                if name == "boundaries":
                    fills = [2, 0, 2]
                else:
                    fills = [fill] * len(extra_geometries)
                fields[field] = np.concatenate([values, np.array(fills, dtype=values.dtype)])
    first = True
    for name, geometries, fields, geometry_type in layers:
        if name in skip_layers:
            continue
        _write_layer(path, name, geometries, fields, geometry_type, first)
        first = False
    return path


def write_dataset(root: Path, *, sweeps: int = SWEEPS, extra_vehicles: int = 0, parallel_roads: int = 0,
                  images: bool = True) -> tuple[Path, Path]:
    """``(data_root, maps_root)`` with one log and its map, laid out as nuPlan's are."""
    data_root, maps_root = root / "data", root / "maps"
    write_log_db(data_root / "nuplan-v1.1" / "splits" / "mini" / f"{LOG_NAME}.db",
                 sensor_root=data_root / "nuplan-v1.1" / "sensor_blobs" if images else None, sweeps=sweeps,
                 extra_vehicles=extra_vehicles)
    write_map(maps_root, parallel_roads=parallel_roads)
    return data_root, maps_root
