"""nuPlan log + map -> scenes: anchors on a 0.1 s grid, ego and agents in the ego frame at t0, map, camera.

The log's sweeps are 20 Hz; each scene samples the 0.1 s grid around its
anchor (2 s of history, 3 s of future by default) with the nearest sweep
within ``step_tolerance_s`` (a missing sweep leaves that step invalid; nothing
is invented). Ego poses are the rear axle (as nuPlan stores them); its
velocities and accelerations, stored in the ego frame of their own time, are
rotated into the t0 frame. Agents are ``lidar_box`` rows by ``track_token``:
positions, yaws and (global) velocities into the t0 frame; vehicles,
pedestrians and bicycles keep their type, cones / barriers / signs / generic
objects become static objects.
"""

from __future__ import annotations

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.sources.agent_slots import assign_agent_slots, steps_of_boxes, write_agent_slots
from drivemrp.sim.sources.locations import global_pose, location_name
from drivemrp.sim.geometry import wrap_angle
from drivemrp.sim.frames import quaternion_yaw, rotate_vectors, transform_points
from drivemrp.sim.sources.nuplan.calibration import load_calibration_blob, sensor_to_ego
from drivemrp.sim.sources.export_config import SceneExportConfig
from drivemrp.sim.sources.nuplan.log_db import LogDB
from drivemrp.sim.sources.nuplan.map_layers import NuPlanMap
from drivemrp.sim.scene.model import SceneMeta, empty_scene
from drivemrp.sim.sources.nuplan.type_mapping import CATEGORY_TYPES

# The nuPlan ego, a Chrysler Pacifica (devkit vehicle_parameters.py).
PACIFICA = {"length_m": 5.176, "width_m": 2.297, "rear_axle_to_center_m": 1.461, "height_m": 1.777}



class LogCamera:
    """CAM_F0 calibration (camera_from_ego) and its image timestamps, read once per log."""

    def __init__(self, db: LogDB, channel: str):
        row = db.camera(channel)
        self.present = row is not None
        if not self.present:
            return
        where = f"{db.path}: camera.{{}} ({channel})"
        translation = load_calibration_blob(row["translation"], where.format("translation"))
        rotation = load_calibration_blob(row["rotation"], where.format("rotation"))
        self.intrinsics = load_calibration_blob(row["intrinsic"], where.format("intrinsic")).reshape(3, 3)
        distortion = load_calibration_blob(row["distortion"], where.format("distortion")).reshape(-1)
        self.distortion = np.zeros(5)
        self.distortion[:min(5, len(distortion))] = distortion[:5]
        # The devkit's camera.trans_matrix is camera -> ego; the scene stores ego -> camera.
        self.camera_from_ego = np.linalg.inv(sensor_to_ego(translation, rotation))
        self.size = np.array([int(round(float(row["width"]))), int(round(float(row["height"])))])
        self.image_times, self.image_files = db.images(row["token"])

    def image_near(self, timestamp_us: int, tolerance_us: int = 50_000) -> str | None:
        if not self.present or not len(self.image_times):
            return None
        k = int(np.argmin(np.abs(self.image_times - timestamp_us)))
        return self.image_files[k] if abs(int(self.image_times[k]) - timestamp_us) <= tolerance_us else None


def anchor_indices(times_us: np.ndarray, config: SceneExportConfig, tags: dict, tokens: list[bytes]) -> list[int]:
    """Sweep indices to anchor scenes at: enough history and future, every ``anchor_every_s``, type filter."""
    limits = config.limits
    first = times_us[0] + limits.num_history_steps * limits.dt_s * 1e6
    last = times_us[-1] - limits.num_future_steps * limits.dt_s * 1e6
    chosen, next_time = [], -np.inf
    for index, t in enumerate(times_us):
        if t < first - config.step_tolerance_s * 1e6 or t > last + config.step_tolerance_s * 1e6 or t < next_time:
            continue
        if config.scenario_types and not set(tags.get(tokens[index], ())) & set(config.scenario_types):
            continue
        chosen.append(index)
        next_time = t + config.anchor_every_s * 1e6 - config.step_tolerance_s * 1e6
    return chosen


def scenario_type_of(tags: tuple[str, ...], wanted: tuple[str, ...]) -> str:
    """The scene's one scenario type: the first (sorted) of its tags that the filter asked for, else its first
    tag; ``unknown`` when untagged."""
    matching = [t for t in tags if t in wanted] if wanted else list(tags)
    return (matching or list(tags) or ["unknown"])[0]


def build_scene(db: LogDB, sweeps: dict, boxes: dict, track_types: np.ndarray, anchor: int, nmap: NuPlanMap,
                camera: LogCamera, log_row, config: SceneExportConfig, tags: dict) -> tuple[dict, SceneMeta]:
    """Flat scene arrays and the meta of the scene anchored at sweep ``anchor`` (``boxes``: ``all_boxes``)."""
    limits = config.limits
    flat = empty_scene(limits)
    offsets = np.arange(-limits.num_history_steps, limits.num_future_steps + 1)
    t0 = sweeps["t"][anchor]
    targets = t0 + offsets * limits.dt_s * 1e6
    nearest = np.clip(np.searchsorted(sweeps["t"], targets), 1, len(sweeps["t"]) - 1)
    nearest = np.where(np.abs(sweeps["t"][nearest - 1] - targets) <= np.abs(sweeps["t"][nearest] - targets),
                       nearest - 1, nearest)
    step_valid = np.abs(sweeps["t"][nearest] - targets) <= config.step_tolerance_s * 1e6
    flat["time_s"][:] = offsets * limits.dt_s

    yaw = quaternion_yaw(sweeps["qw"], sweeps["qx"], sweeps["qy"], sweeps["qz"])
    yaw0, origin = float(yaw[anchor]), np.array([sweeps["x"][anchor], sweeps["y"][anchor]])
    hist = nearest[:limits.num_history_with_current]
    position = transform_points(np.stack([sweeps["x"][hist], sweeps["y"][hist]], -1), origin, yaw0)
    flat["ego.x_m"][:], flat["ego.y_m"][:] = position[:, 0], position[:, 1]
    flat["ego.heading_rad"][:] = wrap_angle(yaw[hist] - yaw0)
    relative = yaw[hist] - yaw0   # the ego-frame vectors of step k are rotated into the t0 frame
    velocity = rotate_vectors(np.stack([sweeps["vx"][hist], sweeps["vy"][hist]], -1), relative)
    accel = rotate_vectors(np.stack([sweeps["ax"][hist], sweeps["ay"][hist]], -1), relative)
    flat["ego.vx_mps"][:], flat["ego.vy_mps"][:] = velocity[:, 0], velocity[:, 1]
    flat["ego.ax_mps2"][:], flat["ego.ay_mps2"][:] = accel[:, 0], accel[:, 1]
    flat["ego.valid"][:] = step_valid[:limits.num_history_with_current]
    flat["ego.x_m"][-1] = flat["ego.y_m"][-1] = flat["ego.heading_rad"][-1] = 0.0
    future = nearest[limits.num_history_with_current:]      # the logged future: what the driver did
    logged = transform_points(np.stack([sweeps["x"][future], sweeps["y"][future]], -1), origin, yaw0)
    flat["ego.future_x_m"][:], flat["ego.future_y_m"][:] = logged[:, 0], logged[:, 1]
    flat["ego.future_heading_rad"][:] = wrap_angle(yaw[future] - yaw0)
    flat["ego.future_valid"][:] = step_valid[limits.num_history_with_current:]
    for key in ("length_m", "width_m", "rear_axle_to_center_m"):
        flat[f"ego.{key}"][...] = PACIFICA[key]

    track_ids = _fill_agents(boxes, track_types, nearest, step_valid, origin, yaw0, limits, flat)
    token = sweeps["token"][anchor]
    facts = nmap.scene_map(origin, yaw0, limits, config.map_radius_m, db.traffic_lights(token), flat)
    image = camera.image_near(int(t0)) if camera.present else None
    if camera.present:
        flat["camera.present"][...] = True
        flat["camera.intrinsics"][:] = camera.intrinsics
        flat["camera.distortion"][:] = camera.distortion
        flat["camera.camera_from_ego"][:] = camera.camera_from_ego
        flat["camera.image_size_px"][:] = camera.size
    road_type = "intersection" if facts.pop("in_intersection") else "road"
    goal = db.mission_goal(token)
    if goal is not None:  # the mission goal in the ego frame at t0 (metres, radians)
        gx, gy = transform_points(np.array(goal[:2]), origin, yaw0)
        facts["mission_goal_ego"] = [round(float(gx), 2), round(float(gy), 2),
                                     round(float(wrap_angle(goal[2] - yaw0)), 4)]
    log_name = db.path.stem
    meta = SceneMeta(scene_id=f"nuplan-{log_name}-{int(t0)}", source="nuplan", log_name=log_name,
                     scene_token=token.hex(), timestamp_us=int(t0), location=location_name(str(log_row["location"])),
                     scenario_type=scenario_type_of(tags.get(token, ()), tuple(config.scenario_types)),
                     camera_image_path=image,
                     attributes={"road_type": f"{road_type} in {log_row['location']}".replace("_", " "),
                                 "map_version": str(log_row["map_version"]), "track_tokens": track_ids,
                                 "scenario_tags": list(tags.get(token, ())),
                                 "ego_pose_global": global_pose(origin, yaw0, "nuplan map frame (UTM)"), **facts})
    return flat, meta


def check_categories(db: LogDB, boxes: dict) -> np.ndarray:
    """AgentType per track of ``boxes``; an unknown category name is an error naming it."""
    types = []
    for name in boxes["track_categories"]:
        if name not in CATEGORY_TYPES:
            raise DriveMRPError(f"{db.path}: category.name {name!r} is not a nuPlan category "
                                f"(expected one of {', '.join(CATEGORY_TYPES)})")
        types.append(int(CATEGORY_TYPES[name]))
    return np.array(types, dtype=np.int32)


def _fill_agents(boxes, track_types, nearest, step_valid, origin, yaw0, limits, flat) -> list[str]:
    """Vectorised over the boxes of the scene's window: no Python loop over boxes or steps."""
    lo, hi = np.searchsorted(boxes["sweep"], [int(nearest.min()), int(nearest.max()) + 1])
    window = slice(lo, hi)                                     # boxes are sorted by sweep
    step = steps_of_boxes(boxes["sweep"][window], nearest, step_valid)
    take = step >= 0
    if not take.any():
        return []
    b = {key: boxes[key][window][take] for key in ("track", "x", "y", "yaw", "vx", "vy", "length", "width",
                                                   "height")}
    step = step[take]
    tracks, inverse = np.unique(b["track"], return_inverse=True)
    xy = transform_points(np.stack([b["x"], b["y"]], -1), origin, yaw0)
    velocity = rotate_vectors(np.stack([b["vx"], b["vy"]], -1), -yaw0)
    chosen, reference, slot = assign_agent_slots(inverse, step, np.nan_to_num(xy[:, 0]), np.nan_to_num(xy[:, 1]),
                                                 limits.num_history_steps, limits.max_agents)
    finite = np.isfinite(np.stack([b[k] for k in ("x", "y", "yaw", "vx", "vy")])).all(0)
    keep = (slot >= 0) & finite                 # a NaN box stays invalid at its step
    s, k = slot[keep], step[keep]
    write_agent_slots(flat, s, k, x_m=xy[keep, 0], y_m=xy[keep, 1], heading_rad=wrap_angle(b["yaw"][keep] - yaw0),
                      vx_mps=velocity[keep, 0], vy_mps=velocity[keep, 1], length_m=b["length"][reference],
                      width_m=b["width"][reference], height_m=b["height"][reference],
                      agent_type=track_types[tracks[chosen]])
    return [boxes["tracks"][int(t)].hex() for t in tracks[chosen]]
