"""An Argoverse 2 motion-forecasting scenario -> scenes in the same format as every other source.

A scenario folder holds ``scenario_<id>.parquet`` (one row per track and 10 Hz
timestep: position, heading and velocity in the city frame, 110 steps = 11 s
in train / val) and ``log_map_archive_<id>.json`` (the same map format as the
sensor logs, read by :func:`drivemrp.sim.sources.av2.log_reader.read_vector_map`).
The ego is the track ``AV``; its pose is taken as the ego-vehicle frame
of AV2 (origin at the rear axle), as in the sensor logs.

The parquet has no box sizes. Vehicles and cyclists get the sizes AV2's own
scenario visualisation estimates (4.0 x 2.0 m and 2.0 x 0.7 m); the others
(buses, pedestrians, static objects) and every height are this module's
estimates, listed in ``ESTIMATED_SIZE_M``. Velocities are the logged ones;
the ego's acceleration is a central difference of its logged velocity.
There is no camera.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.sources.agent_slots import assign_agent_slots, write_agent_slots
from drivemrp.sim.sources.locations import global_pose, location_name
from drivemrp.sim.sources.av2.log_reader import AV2_EGO, read_columns
from drivemrp.sim.geometry import wrap_angle
from drivemrp.sim.frames import rotate_vectors, transform_points
from drivemrp.sim.scene.model import SceneLimits, SceneMeta, empty_scene
from drivemrp.sim.sources.av2.type_mapping import object_agent_type
from drivemrp.sim.sources.vector_map import VectorMap, pack_scene_map

EGO_TRACK = "AV"
STEP_S = 0.1  # AV2 motion forecasting is sampled at 10 Hz
COLUMNS = ("track_id", "object_type", "timestep", "position_x", "position_y", "heading", "velocity_x", "velocity_y",
           "scenario_id", "start_timestamp", "city")
# (length, width, height) in metres by AV2 object type.
ESTIMATED_SIZE_M = {"vehicle": (4.0, 2.0, 1.6), "bus": (12.0, 2.6, 3.2), "cyclist": (2.0, 0.7, 1.7),
                    "motorcyclist": (2.0, 0.7, 1.6), "pedestrian": (0.6, 0.6, 1.75),
                    "riderless_bicycle": (2.0, 0.7, 1.1)}
STATIC_SIZE_M = (1.0, 1.0, 1.0)


def find_scenario_file(folder: Path) -> Path | None:
    files = sorted(folder.glob("scenario_*.parquet"))
    return files[0] if files else None


class Av2ForecastScenario:
    """One AV2 motion-forecasting scenario folder; ``build_scene(...)`` builds its scenes."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        path = find_scenario_file(self.folder) if self.folder.is_dir() else None
        if path is None:
            raise DriveMRPError(f"{self.folder}: no scenario_*.parquet (an AV2 motion-forecasting scenario folder)")
        self.path = path
        rows = self._read(path)
        self.scenario_id = str(rows["scenario_id"][0])
        self.city = str(rows["city"][0])
        self.start_ns = float(rows["start_timestamp"][0])
        maps = sorted(self.folder.glob(f"log_map_archive_{self.scenario_id}*.json")) or sorted(
            self.folder.glob("log_map_archive_*.json"))
        if not maps:
            raise DriveMRPError(f"{self.folder}: no log_map_archive_*.json beside {path.name}")
        self.map_path = maps[0]
        self.num_steps = int(rows["timestep"].max()) + 1
        track_ids, track_index = np.unique(rows["track_id"].astype(str), return_inverse=True)
        if EGO_TRACK not in track_ids:
            raise DriveMRPError(f"{path}: no track '{EGO_TRACK}' (the ego) in column track_id")
        # Dense per-track arrays (tracks, timesteps); absent steps stay invalid.
        shape = (len(track_ids), self.num_steps)
        self.valid = np.zeros(shape, bool)
        self.valid[track_index, rows["timestep"]] = True
        self.state = {}
        for key in ("position_x", "position_y", "heading", "velocity_x", "velocity_y"):
            self.state[key] = np.zeros(shape)
            self.state[key][track_index, rows["timestep"]] = rows[key]
        object_type = np.empty(len(track_ids), dtype=object)
        object_type[track_index] = rows["object_type"].astype(str)
        self.track_ids, self.object_type = track_ids, object_type
        self.ego = int(np.flatnonzero(track_ids == EGO_TRACK)[0])

    @staticmethod
    def _read(path: Path) -> dict[str, np.ndarray]:
        rows = read_columns(path, COLUMNS)
        if not len(rows["timestep"]):
            raise DriveMRPError(f"{path}: no rows (an empty scenario)")
        timestep = rows["timestep"]
        if timestep.min() < 0 or timestep.max() > 10_000:
            raise DriveMRPError(f"{path}: column timestep outside [0, 10000]")
        rows["timestep"] = timestep.astype(np.int64)
        for key in ("position_x", "position_y", "heading", "velocity_x", "velocity_y"):
            values = rows[key].astype(np.float64)
            if not np.isfinite(values).all():
                raise DriveMRPError(f"{path}: column {key} has NaN/inf")
            rows[key] = values
        return rows

    def _stride(self, limits: SceneLimits) -> int:
        stride = int(round(limits.dt_s / STEP_S))
        if stride < 1 or abs(stride * STEP_S - limits.dt_s) > 1e-6:
            raise DriveMRPError(f"{self.path}: limits.dt_s {limits.dt_s} is not a multiple of the 0.1 s step of AV2 "
                                f"motion forecasting")
        return stride

    def anchors(self, limits: SceneLimits, every_s: float) -> list[int]:
        """Timesteps with a full history and future inside the scenario, where the ego is observed."""
        stride = self._stride(limits)
        first, last = limits.num_history_steps * stride, self.num_steps - 1 - limits.num_future_steps * stride
        every = max(1, int(round(every_s / STEP_S)))
        return [t for t in range(first, last + 1, every) if self.valid[self.ego, t]]

    def build_scene(self, anchor: int, vmap: VectorMap, limits: SceneLimits, radius_m: float) -> tuple[dict, SceneMeta]:
        """The scene with t0 at timestep ``anchor``."""
        stride = self._stride(limits)
        flat = empty_scene(limits)
        offsets = np.arange(-limits.num_history_steps, limits.num_future_steps + 1)
        steps = anchor + offsets * stride
        inside = (steps >= 0) & (steps < self.num_steps)
        steps = np.clip(steps, 0, self.num_steps - 1)
        flat["time_s"][:] = offsets * limits.dt_s
        now = limits.num_history_steps
        x, y = self.state["position_x"][:, steps], self.state["position_y"][:, steps]      # (tracks, T)
        yaw = np.unwrap(self.state["heading"][:, steps], axis=1)
        velocity = np.stack([self.state["velocity_x"][:, steps], self.state["velocity_y"][:, steps]], -1)
        valid = self.valid[:, steps] & inside
        e = self.ego
        origin, yaw0 = np.array([x[e, now], y[e, now]]), float(yaw[e, now])
        position = transform_points(np.stack([x, y], -1), origin, yaw0)                   # (tracks, T, 2)
        velocity = rotate_vectors(velocity, -yaw0)
        heading = wrap_angle(yaw - yaw0)

        hist, future = slice(0, limits.num_history_with_current), slice(limits.num_history_with_current, None)
        flat["ego.x_m"][:], flat["ego.y_m"][:] = position[e, hist, 0], position[e, hist, 1]
        flat["ego.heading_rad"][:] = heading[e, hist]
        flat["ego.vx_mps"][:], flat["ego.vy_mps"][:] = velocity[e, hist, 0], velocity[e, hist, 1]
        flat["ego.ax_mps2"][:], flat["ego.ay_mps2"][:] = self._ego_acceleration(steps[hist], yaw0).T
        flat["ego.valid"][:] = valid[e, hist]
        flat["ego.x_m"][-1] = flat["ego.y_m"][-1] = flat["ego.heading_rad"][-1] = 0.0
        flat["ego.future_x_m"][:], flat["ego.future_y_m"][:] = position[e, future, 0], position[e, future, 1]
        flat["ego.future_heading_rad"][:] = heading[e, future]
        flat["ego.future_valid"][:] = valid[e, future]
        for key, value in AV2_EGO.items():
            flat[f"ego.{key}"][...] = value

        tracks = self._fill_agents(position, heading, velocity, valid, limits, flat)
        facts = pack_scene_map(vmap, origin, yaw0, limits, radius_m, {}, flat)
        road = "intersection" if facts.pop("in_intersection") else "road"
        meta = SceneMeta(scene_id=f"av2-{self.scenario_id}-{anchor:03d}", source="av2", log_name=self.scenario_id,
                         scene_token=str(anchor), timestamp_us=int(self.start_ns / 1000 + anchor * STEP_S * 1e6),
                         location=location_name(self.city), scenario_type="unknown", camera_image_path=None,
                         attributes={"road_type": f"{road} in {self.city or 'an AV2 city'}", "track_uuids": tracks,
                                     "ego_pose_global": global_pose(origin, yaw0, "av2 city frame"), **facts})
        return flat, meta

    def _ego_acceleration(self, steps: np.ndarray, yaw0: float) -> np.ndarray:
        """Central differences of the ego's logged velocity at timesteps ``steps`` (T,), in the t0 frame (T, 2)."""
        e = self.ego
        ahead = np.clip(steps + 1, 0, self.num_steps - 1)
        behind = np.clip(steps - 1, 0, self.num_steps - 1)
        ahead = np.where(self.valid[e, ahead], ahead, steps)
        behind = np.where(self.valid[e, behind], behind, steps)
        span_s = np.maximum(ahead - behind, 1) * STEP_S
        dv = np.stack([self.state["velocity_x"][e, ahead] - self.state["velocity_x"][e, behind],
                       self.state["velocity_y"][e, ahead] - self.state["velocity_y"][e, behind]], -1)
        return rotate_vectors(dv / span_s[:, None], -yaw0)

    def _fill_agents(self, position, heading, velocity, valid, limits: SceneLimits, flat) -> list[str]:
        """Arrays ``(tracks, T, ...)`` in the t0 frame -> the agent slots; returns the slots' track ids."""
        others = valid.copy()
        others[self.ego] = False
        track, step = np.nonzero(others)
        if not len(track):
            return []
        _, track_inverse = np.unique(track, return_inverse=True)  # slots want dense track indices
        chosen, ref, slot = assign_agent_slots(track_inverse, step, position[track, step, 0],
                                               position[track, step, 1], limits.num_history_steps, limits.max_agents)
        sel = slot >= 0
        s, t, k = slot[sel], step[sel], track[sel]
        chosen_types = [str(self.object_type[track[r]]) for r in ref]
        sizes = np.array([ESTIMATED_SIZE_M.get(name, STATIC_SIZE_M) for name in chosen_types]).reshape(-1, 3)
        write_agent_slots(flat, s, t, x_m=position[k, t, 0], y_m=position[k, t, 1], heading_rad=heading[k, t],
                          vx_mps=velocity[k, t, 0], vy_mps=velocity[k, t, 1], length_m=sizes[:, 0],
                          width_m=sizes[:, 1], height_m=sizes[:, 2],
                          agent_type=[int(object_agent_type(name)) for name in chosen_types])
        return [str(self.track_ids[track[r]]) for r in ref]
