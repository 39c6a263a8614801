"""Tiny hand-made scenes for render tests: a straight road with one dashed and one solid line."""

from __future__ import annotations

import numpy as np

from drivemrp.sim.scene.model import LineType, SceneLimits, empty_scene, scene_from_flat

def straight_road_scene(*, with_agent: bool = False, camera_from_ego: np.ndarray | None = None):
    """Ego at the origin heading +x; a dashed line at y=+1.75 and a solid one at y=-1.75 from x=-20 to 100 m."""
    limits = SceneLimits()
    flat = empty_scene(limits)
    flat["time_s"][:] = (np.arange(limits.num_steps) - limits.num_history_steps) * limits.dt_s
    flat["ego.valid"][:] = True
    flat["ego.x_m"][:] = np.linspace(-20, 0, limits.num_history_with_current)
    flat["ego.vx_mps"][:] = 10.0
    flat["ego.length_m"][...] = 4.8
    flat["ego.width_m"][...] = 2.0
    flat["ego.rear_axle_to_center_m"][...] = 1.4
    xs = np.arange(-20.0, 100.0, 5.0)
    for k, (y, line_type) in enumerate([(1.75, LineType.DASHED), (-1.75, LineType.SOLID)]):
        rows = slice(k * len(xs), (k + 1) * len(xs))
        flat["road_map.line_start_xy_m"][rows] = np.stack([xs, np.full_like(xs, y)], -1)
        flat["road_map.line_end_xy_m"][rows] = np.stack([xs + 5.0, np.full_like(xs, y)], -1)
        flat["road_map.line_type"][rows] = line_type
        flat["road_map.line_id"][rows] = k
        flat["road_map.line_valid"][rows] = True
    flat["road_map.drivable_xy_m"][0, :4] = [[-30, -5], [120, -5], [120, 5], [-30, 5]]
    flat["road_map.drivable_valid"][0, :4] = True
    if with_agent:
        flat["agents.valid"][0] = True
        flat["agents.x_m"][0] = 20.0
        flat["agents.length_m"][0], flat["agents.width_m"][0], flat["agents.height_m"][0] = 4.5, 1.9, 1.6
        flat["agents.agent_type"][0] = 1
        flat["agents.track_id"][0] = 7
    if camera_from_ego is not None:
        flat["camera.present"][...] = True
        flat["camera.intrinsics"][:] = [[500.0, 0, 320], [0, 500.0, 180], [0, 0, 1]]
        flat["camera.camera_from_ego"][:] = camera_from_ego
        flat["camera.image_size_px"][:] = [640, 360]
    return scene_from_flat(flat)

def level_camera_from_ego(height_m: float = 1.5, forward_m: float = 1.7) -> np.ndarray:
    """A level forward camera (OpenCV axes) mounted at ``forward_m`` ahead of the rear axle."""
    ego_from_camera = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    camera_from_ego = np.eye(4)
    camera_from_ego[:3, :3] = ego_from_camera.T
    camera_from_ego[:3, 3] = -ego_from_camera.T @ np.array([forward_m, 0.0, height_m])
    return camera_from_ego
