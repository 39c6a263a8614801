"""Recorded tracks on one fixed time grid -> a scene: shared by the sources whose logs are already dense.

AV2 motion forecasting (10 Hz parquet) and CommonRoad (``dt`` per scenario) record every agent on one grid of
time steps, so a scene is a window of ``H + F`` steps of those arrays around an anchor step, moved into the ego
frame at t0. The sources with sweeps of their own timing (nuPlan, AV2 sensor logs) pick steps per sweep and do
not come through here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.frames import rotate_vectors, transform_points
from drivemrp.sim.geometry import wrap_angle
from drivemrp.sim.scene.model import SceneLimits
from drivemrp.sim.sources.agent_slots import assign_agent_slots, write_agent_slots


@dataclasses.dataclass
class DenseTracks:
    """``N`` tracks over ``S`` grid steps of ``step_s`` seconds, in the source's world frame (metres, radians).

    The ego is one of the rows; its ``x_m`` / ``y_m`` are its reference point (the rear axle in the scene
    format). Absent steps are ``valid == False`` (their values are never read)."""

    track_ids: np.ndarray      # (N,) str
    valid: np.ndarray          # (N, S) bool
    x_m: np.ndarray            # (N, S)
    y_m: np.ndarray            # (N, S)
    heading_rad: np.ndarray    # (N, S)
    vx_mps: np.ndarray         # (N, S)
    vy_mps: np.ndarray         # (N, S)
    length_m: np.ndarray       # (N,)
    width_m: np.ndarray        # (N,)
    height_m: np.ndarray       # (N,)
    agent_type: np.ndarray     # (N,) int AgentType
    step_s: float

    @property
    def num_steps(self) -> int:
        return int(self.valid.shape[1])


def grid_stride(step_s: float, limits: SceneLimits, where: str, source: str) -> int:
    """How many source steps make one scene step; DriveMRPError unless ``limits.dt_s`` is a whole multiple."""
    stride = int(round(limits.dt_s / step_s))
    if stride < 1 or abs(stride * step_s - limits.dt_s) > 1e-6:
        raise DriveMRPError(f"{where}: limits.dt_s {limits.dt_s} is not a multiple of the {step_s:g} s step of "
                            f"{source}")
    return stride


def window_anchors(tracks: DenseTracks, ego_row: int, limits: SceneLimits, every_s: float, stride: int,
                   min_history_steps: int | None = None) -> list[int]:
    """Source steps that can be t0: the ego observed there, ``min_history_steps`` scene steps of history (default
    all of them) and the whole future inside the log."""
    history = limits.num_history_steps if min_history_steps is None else min_history_steps
    first, last = history * stride, tracks.num_steps - 1 - limits.num_future_steps * stride
    every = max(1, int(round(every_s / tracks.step_s)))
    return [t for t in range(first, last + 1, every) if tracks.valid[ego_row, t]]


def ego_acceleration(tracks: DenseTracks, ego_row: int, steps: np.ndarray, yaw0: float) -> np.ndarray:
    """Central differences of the ego's recorded velocity at source steps ``steps`` (T,), in the t0 frame (T, 2);
    one-sided where a neighbour is not observed."""
    e, last = ego_row, tracks.num_steps - 1
    ahead, behind = np.clip(steps + 1, 0, last), np.clip(steps - 1, 0, last)
    ahead = np.where(tracks.valid[e, ahead], ahead, steps)
    behind = np.where(tracks.valid[e, behind], behind, steps)
    span_s = np.maximum(ahead - behind, 1) * tracks.step_s
    dv = np.stack([tracks.vx_mps[e, ahead] - tracks.vx_mps[e, behind],
                   tracks.vy_mps[e, ahead] - tracks.vy_mps[e, behind]], -1)
    return rotate_vectors(dv / span_s[:, None], -yaw0)


def fill_window(flat: dict, tracks: DenseTracks, ego_row: int, anchor: int, stride: int, limits: SceneLimits,
                ego_size: dict) -> tuple[np.ndarray, float, list[str]]:
    """Fill ``flat``'s ``time_s``, ``ego.*`` and ``agents.*`` for t0 at source step ``anchor``.

    ``ego_size``: ``length_m``, ``width_m``, ``rear_axle_to_center_m``. Returns the ego's world pose at t0
    (``origin (2,)``, ``yaw0``) and the source's ids of the tracks in the agent slots, in slot order."""
    offsets = np.arange(-limits.num_history_steps, limits.num_future_steps + 1)
    steps = anchor + offsets * stride
    inside = (steps >= 0) & (steps < tracks.num_steps)
    steps = np.clip(steps, 0, tracks.num_steps - 1)
    flat["time_s"][:] = offsets * limits.dt_s
    now, e = limits.num_history_steps, ego_row
    x, y = tracks.x_m[:, steps], tracks.y_m[:, steps]                                 # (N, T)
    yaw = np.unwrap(tracks.heading_rad[:, steps], axis=1)
    velocity = np.stack([tracks.vx_mps[:, steps], tracks.vy_mps[:, steps]], -1)
    valid = tracks.valid[:, steps] & inside
    origin, yaw0 = np.array([x[e, now], y[e, now]]), float(yaw[e, now])
    position = transform_points(np.stack([x, y], -1), origin, yaw0)                   # (N, T, 2)
    velocity = rotate_vectors(velocity, -yaw0)
    heading = wrap_angle(yaw - yaw0)

    hist, future = slice(0, limits.num_history_with_current), slice(limits.num_history_with_current, None)
    flat["ego.x_m"][:], flat["ego.y_m"][:] = position[e, hist, 0], position[e, hist, 1]
    flat["ego.heading_rad"][:] = heading[e, hist]
    flat["ego.vx_mps"][:], flat["ego.vy_mps"][:] = velocity[e, hist, 0], velocity[e, hist, 1]
    flat["ego.ax_mps2"][:], flat["ego.ay_mps2"][:] = ego_acceleration(tracks, e, steps[hist], yaw0).T
    flat["ego.valid"][:] = valid[e, hist]
    flat["ego.x_m"][-1] = flat["ego.y_m"][-1] = flat["ego.heading_rad"][-1] = 0.0   # exactly the frame's origin
    flat["ego.future_x_m"][:], flat["ego.future_y_m"][:] = position[e, future, 0], position[e, future, 1]
    flat["ego.future_heading_rad"][:] = heading[e, future]
    flat["ego.future_valid"][:] = valid[e, future]
    for key, value in ego_size.items():
        flat[f"ego.{key}"][...] = value
    return origin, yaw0, _fill_agents(flat, tracks, e, position, heading, velocity, valid, limits)


def _fill_agents(flat, tracks: DenseTracks, ego_row: int, position, heading, velocity, valid,
                 limits: SceneLimits) -> list[str]:
    """Arrays ``(N, T, ...)`` in the t0 frame -> the agent slots; returns the slots' track ids."""
    others = valid.copy()
    others[ego_row] = False
    track, step = np.nonzero(others)
    if not len(track):
        return []
    _, track_inverse = np.unique(track, return_inverse=True)  # slots want dense track indices
    chosen, ref, slot = assign_agent_slots(track_inverse, step, position[track, step, 0],
                                           position[track, step, 1], limits.num_history_steps, limits.max_agents)
    sel = slot >= 0
    s, t, k = slot[sel], step[sel], track[sel]
    rows = track[ref]
    write_agent_slots(flat, s, t, x_m=position[k, t, 0], y_m=position[k, t, 1], heading_rad=heading[k, t],
                      vx_mps=velocity[k, t, 0], vy_mps=velocity[k, t, 1], length_m=tracks.length_m[rows],
                      width_m=tracks.width_m[rows], height_m=tracks.height_m[rows],
                      agent_type=tracks.agent_type[rows].astype(int))
    return [str(tracks.track_ids[r]) for r in rows]
