"""``generate_scene``: one deterministic procedural scene from (seed, index).

Each scene draws from its own ``SeedSequence([seed, index])``, so a scene does
not depend on how many others were made, in which order or by which worker.
"""

from __future__ import annotations

import numpy as np

from drivemrp.sim.geometry import wrap_angle
from drivemrp.sim.frames import rotate_vectors, transform_points
from drivemrp.sim.sources.agent_slots import write_agent_slots
from drivemrp.sim.sources.procedural.config import LAYOUTS, ProceduralSceneConfig
from drivemrp.sim.sources.procedural.ego_camera import ego_history, front_camera, sample_ego_motion
from drivemrp.sim.sources.procedural.road_layouts import BUILDERS, RoadLayout
from drivemrp.sim.sources.procedural.traffic import AgentTracks, EgoSlot, generate_agents
from drivemrp.sim.scene.model import AgentType, Scene, SceneLimits, SceneMeta, empty_scene, scene_from_flat


def scene_id_for(seed: int, index: int) -> str:
    return f"procedural-s{seed}-{index:07d}"


def generate_scene(config: ProceduralSceneConfig, seed: int, index: int) -> tuple[Scene, SceneMeta]:
    """Scene number ``index`` of the procedural stream ``seed``, at the padding of ``config.limits``."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    limits = config.limits
    names = [name for name in LAYOUTS if config.layout.weights.get(name, 0.0) > 0]
    weights = np.array([config.layout.weights[name] for name in names])
    layout_name = names[int(rng.choice(len(names), p=weights / weights.sum()))]
    layout = BUILDERS[layout_name](rng, config.layout)

    time_s = (np.arange(limits.num_steps) - limits.num_history_steps) * limits.dt_s
    current = limits.num_history_steps
    lane_index, ego_s = layout.ego_placements[int(rng.integers(len(layout.ego_placements)))]
    lane = layout.traffic_lanes[lane_index]
    strip = layout.strips[lane.strip]
    speed, accel = sample_ego_motion(rng, config.ego, lane.speed_limit_mps, limits.num_history_steps * limits.dt_s)
    lateral_offset = float(rng.uniform(-1.0, 1.0)) * config.ego.lateral_offset_m
    heading_offset = float(rng.uniform(-1.0, 1.0)) * config.ego.heading_noise_rad
    history = ego_history(strip, lane.d_m, ego_s, speed, accel, lateral_offset, heading_offset,
                          time_s[: current + 1])
    origin = np.array([history["x"][-1], history["y"][-1]])
    origin_heading = float(history["heading"][-1])
    ego_cfg = config.ego
    centre = origin + ego_cfg.rear_axle_to_center_m * np.array([np.cos(origin_heading), np.sin(origin_heading)])
    ego = EgoSlot(lane=lane_index, s_m=ego_s, speed_mps=speed, length_m=ego_cfg.length_m, width_m=ego_cfg.width_m,
                  rear_axle_to_center_m=ego_cfg.rear_axle_to_center_m,
                  box_road_frame=np.array([centre[0], centre[1], origin_heading, ego_cfg.length_m, ego_cfg.width_m]))
    agents = generate_agents(rng, layout, config.traffic, ego, time_s, current, limits.max_agents)
    camera = front_camera(rng, config.camera)

    flat = empty_scene(limits)
    flat["time_s"][:] = time_s
    _fill_ego(flat, history, origin, origin_heading, ego_cfg)
    _fill_agents(flat, agents, origin, origin_heading)
    _fill_map(flat, layout, origin, origin_heading, limits)
    flat["camera.intrinsics"][:] = camera["intrinsics"]
    flat["camera.distortion"][:] = camera["distortion"]
    flat["camera.camera_from_ego"][:] = camera["camera_from_ego"]
    flat["camera.image_size_px"][:] = camera["image_size_px"]
    flat["camera.present"][...] = True
    scene = scene_from_flat(flat)

    counts = {kind.name.lower(): int((agents.agent_type == kind).sum()) for kind in AgentType if kind}
    lead_gap = _lead_gap(agents, origin, origin_heading, current, ego_cfg)
    speed_t0 = float(np.hypot(history["vx"][-1], history["vy"][-1]))
    accel_t0 = float(history["ax"][-1] * np.cos(origin_heading) + history["ay"][-1] * np.sin(origin_heading))
    attributes = {**layout.attributes, "layout": layout_name, "ego_lane_index": int(lane.lane_index),
                  "ego_speed_mps": round(speed_t0, 3), "ego_accel_mps2": round(accel_t0, 3),
                  "agent_counts": counts, "lead_vehicle_gap_m": lead_gap,
                  "camera_horizontal_fov_deg": round(camera["horizontal_fov_deg"], 2)}
    meta = SceneMeta(scene_id=scene_id_for(seed, index), source="procedural",
                     log_name=scene_id_for(seed, index), scene_token=f"{seed}:{index}", timestamp_us=0,
                     location="procedural", scenario_type=layout_name, camera_image_path=None,
                     attributes=attributes)
    return scene, meta


def _fill_ego(flat, history, origin, origin_heading, ego_cfg) -> None:
    points = transform_points(np.stack([history["x"], history["y"]], axis=-1), origin, origin_heading)
    flat["ego.x_m"][:] = points[:, 0]
    flat["ego.y_m"][:] = points[:, 1]
    flat["ego.x_m"][-1] = flat["ego.y_m"][-1] = 0.0  # exactly the frame origin, not a rounding residue
    flat["ego.heading_rad"][:] = wrap_angle(history["heading"] - origin_heading)
    flat["ego.heading_rad"][-1] = 0.0
    velocity = rotate_vectors(np.stack([history["vx"], history["vy"]], axis=-1), -origin_heading)
    accel = rotate_vectors(np.stack([history["ax"], history["ay"]], axis=-1), -origin_heading)
    flat["ego.vx_mps"][:], flat["ego.vy_mps"][:] = velocity[:, 0], velocity[:, 1]
    flat["ego.ax_mps2"][:], flat["ego.ay_mps2"][:] = accel[:, 0], accel[:, 1]
    flat["ego.valid"][:] = True
    flat["ego.length_m"][...] = ego_cfg.length_m
    flat["ego.width_m"][...] = ego_cfg.width_m
    flat["ego.rear_axle_to_center_m"][...] = ego_cfg.rear_axle_to_center_m


def _fill_agents(flat, agents: AgentTracks, origin, origin_heading) -> None:
    n = len(agents)
    if n == 0:
        return
    points = transform_points(np.stack([agents.x, agents.y], axis=-1), origin, origin_heading)
    velocity = rotate_vectors(np.stack([agents.vx, agents.vy], axis=-1), -origin_heading)
    slot, step = np.indices(points.shape[:2]).reshape(2, -1)         # every agent at every step
    write_agent_slots(flat, slot, step, x_m=points[..., 0].ravel(), y_m=points[..., 1].ravel(),
                      heading_rad=wrap_angle(agents.heading - origin_heading).ravel(),
                      vx_mps=velocity[..., 0].ravel(), vy_mps=velocity[..., 1].ravel(), length_m=agents.length,
                      width_m=agents.width, height_m=agents.height, agent_type=agents.agent_type)


def _resample_polyline(points: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced by arc length along a polyline (N, 2)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    targets = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(targets, s, points[:, 0]), np.interp(targets, s, points[:, 1])], axis=-1)


def _decimate(points: np.ndarray, keep_every: int) -> np.ndarray:
    if keep_every <= 1 or len(points) <= 2:
        return points
    idx = np.unique(np.concatenate([np.arange(0, len(points), keep_every), [len(points) - 1]]))
    return points[idx]


def _each_to_ego(polylines: list[np.ndarray], to_ego) -> list[np.ndarray]:
    """``to_ego`` of each polyline ``(Ni, 2)``, in one call over all their points."""
    if not polylines:
        return []
    moved = to_ego(np.concatenate(polylines))
    return np.split(moved, np.cumsum([len(p) for p in polylines])[:-1])


def _fill_map(flat, layout: RoadLayout, origin, origin_heading, limits: SceneLimits) -> None:
    def to_ego(points):
        return transform_points(np.asarray(points, dtype=np.float64), origin, origin_heading)

    # Lanes: traffic lanes, then connectors; each resampled to at most P points.
    lanes = [(lane.centerline(layout.strips, 2.0), lane.width_m, lane.speed_limit_mps, lane.light)
             for lane in layout.traffic_lanes] + list(layout.extra_lanes)
    lanes = lanes[: limits.max_lanes]
    resampled = [_resample_polyline(points, min(limits.lane_points, max(2, len(points))))
                 for points, _, _, _ in lanes]
    # One frame change for all of them (point by point, so the same values as one call per polyline).
    for row, ((_, width, speed_limit, light), points) in enumerate(zip(lanes, _each_to_ego(resampled, to_ego))):
        count = len(points)
        flat["road_map.lane_centerline_xy_m"][row, :count] = points
        flat["road_map.lane_centerline_valid"][row, :count] = True
        flat["road_map.lane_width_m"][row] = width
        flat["road_map.lane_speed_limit_mps"][row] = speed_limit
        flat["road_map.lane_traffic_light"][row] = light

    # Typed segments: coarsen every polyline evenly until all fit in S.
    total = sum(len(points) - 1 for points, _ in layout.lines)
    keep_every = int(np.ceil(total / limits.max_line_segments)) if total > limits.max_line_segments else 1
    row = 0
    lines_in_ego = _each_to_ego([_decimate(points, keep_every) for points, _ in layout.lines], to_ego)
    for line_id, ((_, line_type), points) in enumerate(zip(layout.lines, lines_in_ego)):
        count = min(len(points) - 1, limits.max_line_segments - row)
        if count <= 0:
            break
        flat["road_map.line_start_xy_m"][row: row + count] = points[:count]
        flat["road_map.line_end_xy_m"][row: row + count] = points[1: count + 1]
        flat["road_map.line_type"][row: row + count] = int(line_type)
        flat["road_map.line_id"][row: row + count] = line_id
        flat["road_map.line_valid"][row: row + count] = True
        row += count

    for row, polygon in enumerate(layout.drivable[: limits.max_drivable_polygons]):
        keep = int(np.ceil(len(polygon) / limits.polygon_vertices))
        polygon = polygon[::keep] if keep > 1 else polygon
        flat["road_map.drivable_xy_m"][row, : len(polygon)] = to_ego(polygon)
        flat["road_map.drivable_valid"][row, : len(polygon)] = True
    for row, polygon in enumerate(layout.crosswalks[: limits.max_crosswalks]):
        polygon = polygon[: limits.crosswalk_vertices]
        flat["road_map.crosswalk_xy_m"][row, : len(polygon)] = to_ego(polygon)
        flat["road_map.crosswalk_valid"][row, : len(polygon)] = True


def _lead_gap(agents: AgentTracks, origin, origin_heading, current: int, ego_cfg) -> float | None:
    if "lead" not in agents.role:
        return None
    row = agents.role.index("lead")
    point = transform_points(np.array([agents.x[row, current], agents.y[row, current]]), origin, origin_heading)
    ego_front_m = ego_cfg.rear_axle_to_center_m + ego_cfg.length_m / 2
    gap = point[0] - agents.length[row] / 2 - ego_front_m
    return round(float(gap), 2)
