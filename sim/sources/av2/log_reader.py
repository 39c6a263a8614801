"""An Argoverse 2 log -> scenes in the same format as every other source.

A log folder holds ``annotations.feather`` (or ``annotations_with_ego.feather``):
cuboids per 10 Hz sweep in the ego frame of that sweep; ``city_SE3_egovehicle.feather``:
the ego pose (quaternion + translation in the city frame) at every sensor
timestamp; ``map/log_map_archive_*.json``: lane segments with their boundary
polylines and lane-mark types, drivable areas, pedestrian crossings; and
optionally ``calibration/`` (camera intrinsics with radial distortion, sensor
poses in the ego frame). The ego frame is AV2's: origin at the rear axle on
the ground, x forward, y left, as in the scene format.

AV2 stores no velocities: the ego's velocity and acceleration come from a
local quadratic fit to its dense pose stream (about 200 Hz) over
+-``EGO_FIT_HALF_WINDOW_S`` (a second difference over +-0.05 s turns the
stream's centimetre jitter into metres per second squared: off by 2 m/s2 on
average, up to 10), agents' from differences of their positions on
the 0.1 s grid (one-sided at the ends of a track, invalid where a track has
a single step). Categories and lane marks map to the
scene's types in :mod:`drivemrp.sim.sources.av2.type_mapping`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.sources.agent_slots import assign_agent_slots, steps_of_boxes, write_agent_slots
from drivemrp.sim.sources.locations import global_pose, location_name
from drivemrp.sim.geometry import wrap_angle
from drivemrp.sim.frames import quaternion_to_matrix, quaternion_yaw, rotate_vectors, transform_points
from drivemrp.sim.scene.model import SceneLimits, SceneMeta, empty_scene
from drivemrp.sim.sources.av2.type_mapping import category_agent_type, lane_mark_type
from drivemrp.sim.sources.vector_map import VectorMap, pack_scene_map

EGO_CATEGORY = "EGO_VEHICLE"
# The AV2 ego (a Ford Fusion hybrid, annotations_with_ego): 4.877 x 2.0 m; the box centre sits ahead of the axle.
AV2_EGO = {"length_m": 4.877, "width_m": 2.0, "rear_axle_to_center_m": 1.422}


EGO_FIT_HALF_WINDOW_S = 0.25   # the ego's velocity / acceleration fit window, each side


def read_columns(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Named columns of an Arrow file (``.feather`` or ``.parquet``) as NumPy arrays; named errors."""
    if not path.is_file():
        raise DriveMRPError(f"{path}: file not found")
    kind = "parquet" if path.suffix == ".parquet" else "feather"
    try:
        if kind == "parquet":
            import pyarrow.parquet as parquet

            table = parquet.read_table(path)
        else:
            import pyarrow.feather as feather

            table = feather.read_table(path)
    except Exception as exc:  # pyarrow raises ArrowInvalid and friends
        raise DriveMRPError(f"{path}: not a readable {kind} file ({exc})") from None
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise DriveMRPError(f"{path}: missing column(s) {', '.join(missing)}")
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in columns}


def _xy(points: list[dict]) -> np.ndarray:
    return np.array([[p["x"], p["y"]] for p in points], dtype=np.float64)


def _resample(xy: np.ndarray, count: int) -> np.ndarray:
    steps = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))]
    targets = np.linspace(0.0, steps[-1], count)
    return np.stack([np.interp(targets, steps, xy[:, 0]), np.interp(targets, steps, xy[:, 1])], -1)


def read_vector_map(path: Path) -> VectorMap:
    """The log's map JSON as a ``VectorMap`` in the city frame."""
    import shapely

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        lanes = list(data["lane_segments"].values())
        areas = list(data["drivable_areas"].values())
        crossings = list(data["pedestrian_crossings"].values())
    except (OSError, ValueError, KeyError, AttributeError) as exc:
        raise DriveMRPError(f"{path}: not an AV2 map archive ({type(exc).__name__}: {exc})") from None
    centerlines, widths, groups, boundaries, types, intersections, seen = [], [], [], [], [], [], set()
    group_of = {lane["id"]: lane["id"] for lane in lanes}

    def root(lane_id):
        while group_of[lane_id] != lane_id:
            group_of[lane_id] = group_of[group_of[lane_id]]
            lane_id = group_of[lane_id]
        return lane_id

    for lane in lanes:  # lanes side by side (neighbour links) share a group
        for neighbour in (lane.get("left_neighbor_id"), lane.get("right_neighbor_id")):
            if neighbour in group_of:
                group_of[root(neighbour)] = root(lane["id"])
    for lane in lanes:
        left, right = _xy(lane["left_lane_boundary"]), _xy(lane["right_lane_boundary"])
        left20, right20 = _resample(left, 20), _resample(right, 20)
        centerlines.append(shapely.LineString((left20 + right20) / 2))
        widths.append(float(np.linalg.norm(left20 - right20, axis=-1).mean()))
        groups.append(root(lane["id"]))
        for side, mark in ((left, lane.get("left_lane_mark_type")), (right, lane.get("right_lane_mark_type"))):
            key = tuple(np.round(side, 1).ravel())  # a shared boundary of two neighbours is one line
            if key not in seen and key[::-1] not in seen:
                seen.add(key)
                boundaries.append(shapely.LineString(side))
                types.append(int(lane_mark_type(mark)))
        if lane.get("is_intersection"):
            intersections.append(shapely.Polygon(np.vstack([left, right[::-1]])).buffer(0))
    drivable = [shapely.Polygon(_xy(a["area_boundary"])).buffer(0) for a in areas if len(a["area_boundary"]) >= 3]
    crosswalks = [shapely.Polygon(np.vstack([_xy(c["edge1"]), _xy(c["edge2"])[::-1]])).convex_hull for c in crossings]
    group_ids = {g: k for k, g in enumerate(dict.fromkeys(groups))}
    return VectorMap(
        centerlines=np.array(centerlines, dtype=object), lane_speed_limit_mps=np.zeros(len(lanes)),
        lane_width_m=np.array(widths), lane_light_key=np.full(len(lanes), -1),
        lane_group=np.array([group_ids[g] for g in groups]), boundaries=np.array(boundaries, dtype=object),
        boundary_types=np.array(types, dtype=np.int64),
        drivable=shapely.union_all(drivable) if drivable else shapely.Polygon(),
        crosswalks=np.array(crosswalks, dtype=object),
        intersections=np.array([shapely.union_all(intersections)] if intersections else [], dtype=object))


class Av2Log:
    """One AV2 log folder; ``scenes(...)`` builds its scenes."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DriveMRPError(f"{self.folder}: AV2 log folder not found")
        annotations = next((self.folder / n for n in ("annotations.feather", "annotations_with_ego.feather")
                            if (self.folder / n).is_file()), self.folder / "annotations.feather")
        self.boxes = read_columns(annotations, ("timestamp_ns", "track_uuid", "category", "length_m", "width_m",
                                            "height_m", "qw", "qx", "qy", "qz", "tx_m", "ty_m"))
        self.poses = read_columns(self.folder / "city_SE3_egovehicle.feather",
                              ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m"))
        maps = sorted((self.folder / "map").glob("log_map_archive_*.json"))
        if not maps:
            raise DriveMRPError(f"{self.folder / 'map'}: no log_map_archive_*.json")
        self.map_path = maps[0]
        self.city = self.map_path.stem.split("____")[-1].split("_")[0] if "____" in self.map_path.stem else ""
        self.log_id = self.map_path.stem.removeprefix("log_map_archive_").split("____")[0]
        self.sweeps, self.box_sweep = np.unique(self.boxes["timestamp_ns"], return_inverse=True)
        if not len(self.sweeps):
            raise DriveMRPError(f"{annotations}: no annotations (an empty log)")
        order = np.argsort(self.poses["timestamp_ns"])
        self.poses = {k: v[order] for k, v in self.poses.items()}
        for key in ("qw", "qx", "qy", "qz", "tx_m", "ty_m"):
            if not np.isfinite(self.poses[key].astype(np.float64)).all():
                raise DriveMRPError(f"{self.folder / 'city_SE3_egovehicle.feather'}: column {key} has NaN/inf")
        self.warnings: list[str] = []
        self.camera = self._camera()

    def _camera(self) -> dict | None:
        intrinsics_path = self.folder / "calibration" / "intrinsics.feather"
        if not intrinsics_path.is_file():
            images = self.folder / "sensors" / "cameras" / "ring_front_center"
            if (self.folder / "calibration").is_dir() or images.is_dir():
                # Calibration expected (a sensor log) but absent: say so rather than drop the camera silently.
                self.warnings.append(f"{intrinsics_path}: missing; the log's scenes have no front camera")
            return None
        intrinsics = read_columns(intrinsics_path, ("sensor_name", "fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "k3",
                                                "width_px", "height_px"))
        poses = read_columns(self.folder / "calibration" / "egovehicle_SE3_sensor.feather",
                         ("sensor_name", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m"))
        name = "ring_front_center"
        if name not in list(intrinsics["sensor_name"]) or name not in list(poses["sensor_name"]):
            return None
        i = list(intrinsics["sensor_name"]).index(name)
        p = list(poses["sensor_name"]).index(name)
        ego_from_camera = np.eye(4)
        ego_from_camera[:3, :3] = quaternion_to_matrix([poses[k][p] for k in ("qw", "qx", "qy", "qz")])
        ego_from_camera[:3, 3] = [poses[k][p] for k in ("tx_m", "ty_m", "tz_m")]
        return {"intrinsics": np.array([[intrinsics["fx_px"][i], 0.0, intrinsics["cx_px"][i]],
                                        [0.0, intrinsics["fy_px"][i], intrinsics["cy_px"][i]], [0.0, 0.0, 1.0]]),
                "distortion": np.array([intrinsics["k1"][i], intrinsics["k2"][i], 0.0, 0.0, intrinsics["k3"][i]]),
                "camera_from_ego": np.linalg.inv(ego_from_camera),
                "size": np.array([int(intrinsics["width_px"][i]), int(intrinsics["height_px"][i])]), "name": name}

    def _pose_at(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interpolated city position (x, y) and yaw of the ego at times ``t_ns``."""
        times = self.poses["timestamp_ns"].astype(np.float64)
        yaw = np.unwrap(quaternion_yaw(self.poses["qw"], self.poses["qx"], self.poses["qy"], self.poses["qz"]))
        t = np.asarray(t_ns, np.float64)
        return np.interp(t, times, self.poses["tx_m"]), np.interp(t, times, self.poses["ty_m"]), np.interp(t, times,
                                                                                                            yaw)

    def _ego_derivatives(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """City-frame velocity and acceleration ``(T, 2)`` at ``t_ns`` from a quadratic fitted (least squares) to
        the raw poses within +-EGO_FIT_HALF_WINDOW_S; where fewer than 5 poses fall inside, the nearest 5."""
        times = self.poses["timestamp_ns"].astype(np.float64)
        xy = np.stack([self.poses["tx_m"], self.poses["ty_m"]], -1).astype(np.float64)
        velocity, accel = np.zeros((len(t_ns), 2)), np.zeros((len(t_ns), 2))
        for k, t in enumerate(np.asarray(t_ns, np.float64)):
            near = np.flatnonzero(np.abs(times - t) <= EGO_FIT_HALF_WINDOW_S * 1e9)
            if len(near) < 5:
                near = np.argsort(np.abs(times - t))[:5]
            dt = (times[near] - t) / 1e9
            coefficients = np.polynomial.polynomial.polyfit(dt, xy[near], 2)          # (3, 2): c0, c1, c2
            velocity[k], accel[k] = coefficients[1], 2 * coefficients[2]
        return velocity, accel

    def anchors(self, limits: SceneLimits, every_s: float) -> list[int]:
        first = self.sweeps[0] + limits.num_history_steps * limits.dt_s * 1e9 - 25e6
        last = self.sweeps[-1] - limits.num_future_steps * limits.dt_s * 1e9 + 25e6
        chosen, next_time = [], -np.inf
        for index, t in enumerate(self.sweeps):
            if first <= t <= last and t >= next_time:
                chosen.append(index)
                next_time = t + every_s * 1e9 - 25e6
        return chosen

    def build_scene(self, anchor: int, vmap: VectorMap, limits: SceneLimits, radius_m: float,
                    tolerance_s: float = 0.025, image_prefix: str = "") -> tuple[dict, SceneMeta]:
        """The scene at sweep ``anchor``; a camera image path is ``image_prefix`` + the path in the log."""
        flat = empty_scene(limits)
        offsets = np.arange(-limits.num_history_steps, limits.num_future_steps + 1)
        t0 = int(self.sweeps[anchor])
        targets = t0 + offsets * limits.dt_s * 1e9
        nearest = np.clip(np.searchsorted(self.sweeps, targets), 1, len(self.sweeps) - 1)
        nearest = np.where(np.abs(self.sweeps[nearest - 1] - targets) <= np.abs(self.sweeps[nearest] - targets),
                           nearest - 1, nearest)
        step_valid = np.abs(self.sweeps[nearest] - targets) <= tolerance_s * 1e9
        flat["time_s"][:] = offsets * limits.dt_s
        grid_t = self.sweeps[nearest]
        x, y, yaw = self._pose_at(grid_t)
        origin, yaw0 = np.array([x[limits.num_history_steps], y[limits.num_history_steps]]), yaw[
            limits.num_history_steps]
        hist = slice(0, limits.num_history_with_current)
        position = transform_points(np.stack([x[hist], y[hist]], -1), origin, yaw0)
        flat["ego.x_m"][:], flat["ego.y_m"][:] = position[:, 0], position[:, 1]
        flat["ego.heading_rad"][:] = wrap_angle(yaw[hist] - yaw0)
        velocity, accel = self._ego_derivatives(grid_t[hist])
        velocity, accel = rotate_vectors(velocity, -yaw0), rotate_vectors(accel, -yaw0)   # into the t0 frame
        flat["ego.vx_mps"][:], flat["ego.vy_mps"][:] = velocity[:, 0], velocity[:, 1]
        flat["ego.ax_mps2"][:], flat["ego.ay_mps2"][:] = accel[:, 0], accel[:, 1]
        flat["ego.valid"][:] = step_valid[hist]
        flat["ego.x_m"][-1] = flat["ego.y_m"][-1] = flat["ego.heading_rad"][-1] = 0.0
        future = slice(limits.num_history_with_current, None)   # the logged future: what the driver did
        logged = transform_points(np.stack([x[future], y[future]], -1), origin, yaw0)
        flat["ego.future_x_m"][:], flat["ego.future_y_m"][:] = logged[:, 0], logged[:, 1]
        flat["ego.future_heading_rad"][:] = wrap_angle(yaw[future] - yaw0)
        flat["ego.future_valid"][:] = step_valid[future]
        for key, value in AV2_EGO.items():
            flat[f"ego.{key}"][...] = value
        tracks = self._fill_agents(nearest, step_valid, x, y, yaw, origin, yaw0, limits, flat)
        facts = pack_scene_map(vmap, origin, float(yaw0), limits, radius_m, {}, flat)
        image = None
        if self.camera is not None:
            flat["camera.present"][...] = True
            flat["camera.intrinsics"][:] = self.camera["intrinsics"]
            flat["camera.distortion"][:] = self.camera["distortion"]
            flat["camera.camera_from_ego"][:] = self.camera["camera_from_ego"]
            flat["camera.image_size_px"][:] = self.camera["size"]
            candidate = Path("sensors") / "cameras" / self.camera["name"] / f"{t0}.jpg"
            image = str(Path(image_prefix) / candidate) if (self.folder / candidate).is_file() else None
        road = "intersection" if facts.pop("in_intersection") else "road"
        meta = SceneMeta(scene_id=f"av2-{self.log_id}-{t0}", source="av2", log_name=self.log_id,
                         scene_token=str(t0), timestamp_us=t0 // 1000, location=location_name(self.city), scenario_type="unknown",
                         camera_image_path=image,
                         attributes={"road_type": f"{road} in {self.city or 'an AV2 city'}", "track_uuids": tracks,
                                     "ego_pose_global": global_pose(origin, yaw0, "av2 city frame"), **facts})
        return flat, meta

    def _fill_agents(self, nearest, step_valid, ego_x, ego_y, ego_yaw, origin, yaw0, limits, flat) -> list[str]:
        """``ego_x / ego_y / ego_yaw (T,)``: the ego's city pose at each grid step."""
        b = self.boxes
        step = steps_of_boxes(self.box_sweep, nearest, step_valid)
        keep = (step >= 0) & (b["category"] != EGO_CATEGORY)
        if not keep.any():
            return []
        step = step[keep]
        uuids, inverse = np.unique(b["track_uuid"][keep], return_inverse=True)
        # Box in the ego frame of its sweep -> city -> the t0 ego frame.
        local = np.stack([b["tx_m"][keep], b["ty_m"][keep]], -1).astype(np.float64)
        city = rotate_vectors(local, ego_yaw[step]) + np.stack([ego_x[step], ego_y[step]], -1)
        xy = transform_points(city, origin, yaw0)
        heading = wrap_angle(ego_yaw[step] + quaternion_yaw(b["qw"][keep], b["qx"][keep], b["qy"][keep],
                                                            b["qz"][keep]) - yaw0)
        chosen, ref, slot = assign_agent_slots(inverse, step, xy[:, 0], xy[:, 1], limits.num_history_steps,
                                               limits.max_agents)
        sel = slot >= 0
        categories = b["category"][keep]
        write_agent_slots(flat, slot[sel], step[sel], x_m=xy[sel, 0], y_m=xy[sel, 1], heading_rad=heading[sel],
                          length_m=b["length_m"][keep][ref], width_m=b["width_m"][keep][ref],
                          height_m=b["height_m"][keep][ref],
                          agent_type=[int(category_agent_type(cat)) for cat in categories[ref]])
        # Velocities from position differences on the grid (central inside, one-sided at a track's ends).
        valid = flat["agents.valid"]
        pair = valid[:, 1:] & valid[:, :-1]
        edge = np.zeros((len(valid), 1), bool)
        has_next, has_prev = np.concatenate([pair, edge], 1), np.concatenate([edge, pair], 1)
        for position, out in (("agents.x_m", "agents.vx_mps"), ("agents.y_m", "agents.vy_mps")):
            step_rate = np.diff(flat[position], axis=1) / limits.dt_s
            ahead = np.concatenate([step_rate, edge.astype(float)], 1)
            behind = np.concatenate([edge.astype(float), step_rate], 1)
            flat[out][:] = np.where(has_next & has_prev, 0.5 * (ahead + behind),
                                    np.where(has_next, ahead, np.where(has_prev, behind, 0.0)))
        # A lone observation has no velocity: it is not a usable state and stays invalid.
        flat["agents.valid"][:] = valid & (has_next | has_prev)
        return [str(u) for u in uuids[chosen]]
