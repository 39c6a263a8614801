"""Scene-folder statistics: what the scenes hold, and how diverse they are.

Diversity is measured on a descriptor computed from the arrays alone (so it
works for any source): ego speed and acceleration, lane count and width,
road curvature ahead, counts of vehicles, pedestrians, cyclists and static
objects, the lead-vehicle gap, line-type counts and crosswalks. Each column is
standardised; the statistic is the distance from each scene to its nearest
other scene. Near-duplicates are pairs closer than ``near_duplicate_distance``.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np

from drivemrp.sim.scene.model import AgentType, LineType, Scene

DESCRIPTOR_COLUMNS = ("ego_speed_mps", "ego_accel_mps2", "num_lanes", "lane_width_m", "curvature_ahead_per_m",
                      "vehicles", "pedestrians", "cyclists", "static_objects", "lead_gap_m", "dashed_segments",
                      "solid_segments", "double_solid_segments", "edge_segments", "crosswalks", "nearest_agent_m")


def scene_descriptors(scenes: Scene) -> np.ndarray:
    """Descriptor rows ``(N, len(DESCRIPTOR_COLUMNS))`` of a batch with batch shape ``(N,)``."""
    ego, agents, road = scenes.ego, scenes.agents, scenes.road_map
    t0 = scenes.current_index
    speed = np.hypot(ego.vx_mps[:, -1], ego.vy_mps[:, -1])
    accel = ego.ax_mps2[:, -1]
    lanes_valid = road.lane_centerline_valid.any(-1)
    num_lanes = lanes_valid.sum(-1)
    lane_width = np.where(lanes_valid, road.lane_width_m, 0).sum(-1) / np.maximum(num_lanes, 1)
    # Curvature ahead: heading change of the lane nearest the ego over its valid points, per metre.
    xy, valid = road.lane_centerline_xy_m, road.lane_centerline_valid
    distance = np.where(valid, np.hypot(xy[..., 0], xy[..., 1]), np.inf).min(-1)
    nearest = np.argmin(distance, axis=-1)
    lane_xy = xy[np.arange(len(xy)), nearest]
    lane_ok = valid[np.arange(len(xy)), nearest]
    step = np.diff(lane_xy, axis=1)
    heading = np.unwrap(np.arctan2(step[..., 1], step[..., 0]), axis=1)
    seg_ok = lane_ok[:, 1:] & lane_ok[:, :-1]
    length = np.where(seg_ok, np.hypot(step[..., 0], step[..., 1]), 0).sum(-1)
    last = np.maximum(seg_ok.sum(-1) - 1, 0)
    turn = heading[np.arange(len(xy)), last] - heading[:, 0]
    curvature = turn / np.maximum(length, 1.0)

    present = agents.valid[:, :, t0]
    kinds = agents.agent_type
    count = {kind: (present & (kinds == kind)).sum(-1) for kind in AgentType}
    ax, ay = agents.x_m[:, :, t0], agents.y_m[:, :, t0]
    ahead = present & (kinds == AgentType.VEHICLE) & (ax > 0) & (np.abs(ay) < 1.8)
    lead_gap = np.where(ahead, ax, np.inf).min(-1)
    lead_gap = np.where(np.isfinite(lead_gap), lead_gap, 100.0)
    nearest_agent = np.where(present, np.hypot(ax, ay), np.inf).min(-1)
    nearest_agent = np.where(np.isfinite(nearest_agent), nearest_agent, 100.0)
    line_count = {kind: (road.line_valid & (road.line_type == kind)).sum(-1) for kind in LineType}
    crosswalks = road.crosswalk_valid.any(-1).sum(-1)
    columns = [speed, accel, num_lanes, lane_width, curvature, count[AgentType.VEHICLE],
               count[AgentType.PEDESTRIAN], count[AgentType.BICYCLE], count[AgentType.STATIC_OBJECT], lead_gap,
               line_count[LineType.DASHED], line_count[LineType.SOLID], line_count[LineType.DOUBLE_SOLID],
               line_count[LineType.ROAD_EDGE], crosswalks, nearest_agent]
    return np.stack([np.asarray(c, dtype=np.float64) for c in columns], axis=-1)


def nearest_neighbour_distances(descriptors: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Distance (N,) from each standardised descriptor row to its nearest other row."""
    spread = descriptors.std(axis=0)
    z = (descriptors - descriptors.mean(axis=0)) / np.where(spread > 0, spread, 1.0)
    squared_norm = (z ** 2).sum(-1)
    nearest = np.empty(len(z))
    for begin in range(0, len(z), chunk):
        block = z[begin: begin + chunk]
        d2 = squared_norm[begin: begin + chunk, None] + squared_norm[None, :] - 2 * block @ z.T
        d2[np.arange(len(block)), np.arange(begin, begin + len(block))] = np.inf
        nearest[begin: begin + len(block)] = np.sqrt(np.maximum(d2.min(-1), 0.0))
    return nearest


@dataclasses.dataclass
class SceneFolderStats:
    num_scenes: int
    scenario_types: Counter
    agent_counts: dict[str, float]      # mean per scene by type
    line_type_share: dict[str, float]   # share of scenes with at least one segment of the type
    nearest_neighbour_median: float
    nearest_neighbour_p05: float
    near_duplicate_share: float
    exact_duplicates: int

    def lines(self) -> list[str]:
        out = [f"scenes: {self.num_scenes}",
               "scenario types: " + ", ".join(f"{k} {v}" for k, v in sorted(self.scenario_types.items())),
               "agents per scene: " + ", ".join(f"{k} {v:.2f}" for k, v in self.agent_counts.items()),
               "scenes with line type: " + ", ".join(f"{k} {v:.0%}" for k, v in self.line_type_share.items()),
               f"diversity: nearest-neighbour distance (standardised {len(DESCRIPTOR_COLUMNS)}-feature descriptor) "
               f"median {self.nearest_neighbour_median:.3f}, 5th percentile {self.nearest_neighbour_p05:.3f}",
               f"near-duplicates (distance < 0.05): {self.near_duplicate_share:.2%}; "
               f"identical descriptors: {self.exact_duplicates}"]
        return out


def folder_stats(scenes: Scene, scenario_types: list[str], near_duplicate_distance: float = 0.05) -> SceneFolderStats:
    descriptors = scene_descriptors(scenes)
    nearest = nearest_neighbour_distances(descriptors) if len(descriptors) > 1 else np.array([np.inf])
    unique = len(np.unique(np.round(descriptors, 6), axis=0))
    present = scenes.agents.valid[:, :, scenes.current_index]
    agent_counts = {kind.name.lower(): float((present & (scenes.agents.agent_type == kind)).sum(-1).mean())
                    for kind in AgentType if kind}
    line_share = {kind.name.lower(): float((scenes.road_map.line_valid & (scenes.road_map.line_type == kind))
                                           .any(-1).mean()) for kind in LineType}
    return SceneFolderStats(num_scenes=len(descriptors), scenario_types=Counter(scenario_types),
                            agent_counts=agent_counts, line_type_share=line_share,
                            nearest_neighbour_median=float(np.median(nearest)),
                            nearest_neighbour_p05=float(np.percentile(nearest, 5)),
                            near_duplicate_share=float((nearest < near_duplicate_distance).mean()),
                            exact_duplicates=len(descriptors) - unique)
