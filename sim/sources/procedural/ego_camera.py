"""The ego's t0 state and history on its lane, and its front camera drawn from the configured ranges."""

from __future__ import annotations

import numpy as np

from drivemrp.sim.scene.front_camera import forward_camera
from drivemrp.sim.sources.procedural.config import CameraConfig, EgoConfig
from drivemrp.sim.sources.procedural.road_curve import RoadCurve


def sample_ego_motion(rng, config: EgoConfig, speed_limit_mps: float, history_s: float) -> tuple[float, float]:
    """Speed (m/s) and longitudinal acceleration (m/s^2) at t0; over the history the speed stays within
    the configured range (never reversing, never above the maximum)."""
    low, high = config.speed_mps
    if rng.random() < config.stopped_probability or high <= 0:
        return 0.0, 0.0
    # Drawn only when asked for, so a config without creeping egos makes the scenes it made before.
    creeping = config.creeping_probability > 0 and rng.random() < config.creeping_probability
    target = rng.uniform(*config.creeping_speed_mps) if creeping else speed_limit_mps * rng.uniform(0.3, 1.1)
    speed = float(np.clip(target, max(low, 0.5), high))
    accel = float(rng.uniform(*config.accel_mps2))
    # v(t) = v0 + a t for t in [-history_s, 0] must stay in [0, high]: (v0 - high) / h <= a <= v0 / h.
    accel = float(np.clip(accel, (speed - high) / history_s, speed / history_s))
    return speed, accel


def ego_history(strip: RoadCurve, lane_d_m: float, s0_m: float, speed_mps: float, accel_mps2: float,
                lateral_offset_m: float, heading_offset_rad: float, history_t_s: np.ndarray) -> dict[str, np.ndarray]:
    """Road-frame ego states at ``history_t_s`` (<= 0), analytic along the lane.

    The ego drives with constant acceleration along the lane, drifting slowly
    across it at the heading offset, so position, velocity, acceleration and
    heading agree with each other (no finite differences).
    Returns x, y, heading, vx, vy, ax, ay, each ``(H,)``.
    """
    t = history_t_s
    s_dot = speed_mps + accel_mps2 * t
    s = s0_m + speed_mps * t + 0.5 * accel_mps2 * t ** 2
    slope = np.tan(heading_offset_rad)
    d = lane_d_m + lateral_offset_m + slope * (s - s0_m)
    x, y, lane_heading = strip.pose(s, d)
    kappa = strip.curvature_at(s)
    tangent = np.stack([np.cos(lane_heading), np.sin(lane_heading)], axis=-1)
    normal = np.stack([-np.sin(lane_heading), np.cos(lane_heading)], axis=-1)
    stretch = (1.0 - kappa * d)[:, None]
    direction = stretch * tangent + slope * normal
    velocity = s_dot[:, None] * direction
    # d(direction)/ds = -(kappa' d + kappa slope) tangent + kappa (stretch normal - slope tangent).
    kappa_rate = strip.curvature_rate_at(s)
    turn = (kappa[:, None] * (stretch * normal - slope * tangent)
            - (kappa_rate * d + kappa * slope)[:, None] * tangent)
    accel = accel_mps2 * direction + (s_dot ** 2)[:, None] * turn
    heading = lane_heading + np.arctan2(slope, stretch[:, 0])
    return {"x": x, "y": y, "heading": heading, "vx": velocity[:, 0], "vy": velocity[:, 1],
            "ax": accel[:, 0], "ay": accel[:, 1]}


def front_camera(rng, config: CameraConfig) -> dict[str, np.ndarray]:
    """A forward camera like nuPlan's CAM_F0, drawn from the configured ranges: intrinsics, zero distortion,
    camera_from_ego (4, 4) (see :func:`drivemrp.sim.scene.front_camera.forward_camera`)."""
    fov = np.deg2rad(rng.uniform(*config.horizontal_fov_deg))
    principal_offset = (rng.uniform(-8, 8), rng.uniform(-8, 8))
    pitch = np.deg2rad(rng.uniform(*config.pitch_down_deg))
    mount_x = rng.uniform(*config.mount_x_m)
    return forward_camera(width_px=config.image_width_px, height_px=config.image_height_px, horizontal_fov_rad=fov,
                          principal_offset_px=principal_offset, pitch_down_rad=pitch, mount_x_m=mount_x,
                          mount_height_m=rng.uniform(*config.mount_height_m))
