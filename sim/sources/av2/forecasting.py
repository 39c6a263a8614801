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
from drivemrp.sim.sources.locations import global_pose, location_name
from drivemrp.sim.sources.av2.log_reader import AV2_EGO, read_columns
from drivemrp.sim.scene.model import SceneLimits, SceneMeta, empty_scene
from drivemrp.sim.sources.av2.type_mapping import object_agent_type
from drivemrp.sim.sources.dense_tracks import DenseTracks, fill_window, grid_stride, window_anchors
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
        sizes = np.array([ESTIMATED_SIZE_M.get(name, STATIC_SIZE_M) for name in object_type]).reshape(-1, 3)
        self.tracks = DenseTracks(track_ids=track_ids, valid=self.valid, x_m=self.state["position_x"],
                                  y_m=self.state["position_y"], heading_rad=self.state["heading"],
                                  vx_mps=self.state["velocity_x"], vy_mps=self.state["velocity_y"],
                                  length_m=sizes[:, 0], width_m=sizes[:, 1], height_m=sizes[:, 2],
                                  agent_type=np.array([int(object_agent_type(name)) for name in object_type]),
                                  step_s=STEP_S)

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

    def anchors(self, limits: SceneLimits, every_s: float) -> list[int]:
        """Timesteps with a full history and future inside the scenario, where the ego is observed."""
        return window_anchors(self.tracks, self.ego, limits, every_s, self._stride(limits))

    def _stride(self, limits: SceneLimits) -> int:
        return grid_stride(STEP_S, limits, str(self.path), "AV2 motion forecasting")

    def build_scene(self, anchor: int, vmap: VectorMap, limits: SceneLimits, radius_m: float) -> tuple[dict, SceneMeta]:
        """The scene with t0 at timestep ``anchor``."""
        flat = empty_scene(limits)
        origin, yaw0, tracks = fill_window(flat, self.tracks, self.ego, anchor, self._stride(limits), limits, AV2_EGO)
        facts = pack_scene_map(vmap, origin, yaw0, limits, radius_m, {}, flat)
        road = "intersection" if facts.pop("in_intersection") else "road"
        meta = SceneMeta(scene_id=f"av2-{self.scenario_id}-{anchor:03d}", source="av2", log_name=self.scenario_id,
                         scene_token=str(anchor), timestamp_us=int(self.start_ns / 1000 + anchor * STEP_S * 1e6),
                         location=location_name(self.city), scenario_type="unknown", camera_image_path=None,
                         attributes={"road_type": f"{road} in {self.city or 'an AV2 city'}", "track_uuids": tracks,
                                     "ego_pose_global": global_pose(origin, yaw0, "av2 city frame"), **facts})
        return flat, meta
