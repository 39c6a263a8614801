"""Per-scene preparation for synthesis (host side, NumPy + OpenCV): the reference line, the ego's
Frenet state, agent future boxes, typed line segments with an arc-length bin index, and the
drivable-area distance raster.

A scene that cannot be synthesized on is marked with a skip reason, never guessed at.
"""

from __future__ import annotations

import enum
from typing import Any

import chex
import cv2
import numpy as np

from drivemrp.errors import SceneValidationError
from drivemrp.sim.synthesis.frenet import build_reference_path, project_to_path
from drivemrp.sim.synthesis.reference_line import lane_with_neighbours, smooth_polyline
from drivemrp.sim.rules.lane_crossing import bin_segment_table, widen_bin_table
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import LineType, Scene, drivable_rings, index_scene
from drivemrp.sim.synthesis.config import SimulatorConfig


class SkipReason(enum.IntEnum):
    OK = 0
    INVALID_SCENE = 1          # fails validate(): NaN in a valid entry, bad shapes, ...
    NO_EGO_LANE = 2            # no lane near the ego and aligned with it
    REFERENCE_TOO_SHORT = 3    # the ego lane ends too soon ahead


@chex.dataclass(frozen=True, mappable_dataclass=False)
class PreparedScenes:
    """Synthesis inputs, batch ``(B,)``. ``F`` future steps, ``R`` reference samples, ``S`` segments,
    ``NB`` bins of ``M`` segment slots, raster ``(HR, WR)``."""

    ok: Any                   # (B,) bool
    skip_reason: Any          # (B,) int32 SkipReason
    ref_xy: Any               # (B, R, 2)
    ref_heading: Any          # (B, R)
    ref_curvature: Any        # (B, R)
    ego_s0: Any               # (B,) rear axle on the reference
    ego_d0: Any
    ego_s_dot0: Any
    ego_d_dot0: Any
    ego_s_ddot0: Any
    ego_speed0: Any
    ego_length: Any
    ego_width: Any
    ego_rear_to_center: Any
    lane_width: Any           # (B,) ego lane
    future_time: Any          # (B, F) s after t0
    agent_box: Any            # (B, A, F, 5) x, y, heading, length, width
    agent_valid: Any          # (B, A, F)
    agent_speed: Any          # (B, A, F) m/s (for the collision classes)
    agent_sd: Any             # (B, A, F, 2) box centres in Frenet coordinates of the reference
    agent_type: Any           # (B, A)
    agent_track_id: Any       # (B, A)
    seg_bins: Any             # (B, NB, M) indices of the illegal segments the footprint may reach, -1 empty
    bin_segments: Any         # (B, NB, M, 4) their (x0, y0, x1, y1); empty slots far away
    bin_types: Any            # (B, NB, M) their LineType, -1 empty
    side_line_d: Any          # (B, 2) nearest line left / right of the ego, lateral offset (nan if none)
    side_line_type: Any       # (B, 2)
    illegal_line_d: Any       # (B, 2) nearest illegal line left / right ahead (nan if none)
    illegal_line_type: Any    # (B, 2)
    drivable_distance: Any    # (B, HR, WR) metres outside the drivable area (0 inside)
    drivable_edges: Any       # (B, E, 4) the drivable area's boundary (x0, y0, x1, y1), padding far away
    drivable_edges_ok: Any    # (B,) bool: every boundary edge is there (a scene with more is raster-only)
    logged_ok: Any            # (B,) bool: the ego's logged future is valid over the whole horizon


LINE_TYPE_NAMES = {t.name.lower(): t for t in LineType}


def illegal_type_mask(rules: RulesConfig) -> np.ndarray:
    mask = np.zeros(len(LineType), dtype=bool)
    for name in rules.illegal_line_types:
        mask[LINE_TYPE_NAMES[name]] = True
    return mask


def _choose_ego_lane(road, config: SimulatorConfig) -> int | None:
    xy, valid = np.asarray(road.lane_centerline_xy_m, np.float64), np.asarray(road.lane_centerline_valid)
    best, best_distance = None, np.inf
    for lane in np.flatnonzero(valid.sum(-1) >= 2):
        points = xy[lane][valid[lane]]
        start, end = points[:-1], points[1:]
        direction = end - start
        length_sq = np.maximum((direction ** 2).sum(-1), 1e-12)
        t = np.clip((-(start * direction).sum(-1)) / length_sq, 0.0, 1.0)
        nearest = start + t[:, None] * direction
        distance = np.hypot(nearest[:, 0], nearest[:, 1])
        k = int(np.argmin(distance))
        heading = np.arctan2(direction[k, 1], direction[k, 0])
        if distance[k] <= config.reference.max_lateral_offset_m and \
                abs(heading) <= config.reference.max_heading_offset_rad and distance[k] < best_distance:
            best, best_distance = int(lane), float(distance[k])
    return best


def _drivable_mask(road, config: SimulatorConfig) -> np.ndarray:
    """(HR, WR) uint8, 1 on the cells of the drivable area. Rows run along y, columns along x."""
    index = config.map_index
    res = index.drivable_resolution_m
    (x0, _), (y0, _) = index.drivable_x_range_m, index.drivable_y_range_m
    mask = np.zeros(raster_shape(config), dtype=np.uint8)
    outer, holes = drivable_rings(road)

    def fixed_point(ring):  # cell centres at integer pixel coordinates, 4 fractional bits
        return np.round(((ring - [x0, y0]) / res - 0.5) * 16).astype(np.int32)

    for ring in outer:
        cv2.fillPoly(mask, [fixed_point(ring)], 1, lineType=cv2.LINE_8, shift=4)
    for ring in holes:  # cut out, but their edge cells stay inside, as the outlines' edge cells are
        cv2.fillPoly(mask, [fixed_point(ring)], 0, lineType=cv2.LINE_8, shift=4)
        cv2.polylines(mask, [fixed_point(ring)], True, 1, lineType=cv2.LINE_8, shift=4)
    return mask


def _distance_from_mask(mask: np.ndarray, res: float) -> np.ndarray:
    if not cv2.countNonZero(mask):
        return np.full(mask.shape, 1e3, dtype=np.float32)
    # Distance to the nearest inside cell centre (0 on the inside cells themselves, the transform's zeros).
    # fillPoly also marks the cells the edge passes through, which offsets the half-cell overstatement:
    # measured against shapely, mean error ~0, |error| < 1 cell.
    distance = cv2.distanceTransform(1 - mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    distance *= np.float32(res)
    return distance


def _drivable_raster(road, config: SimulatorConfig) -> np.ndarray:
    """Distance (m, float32 ``(HR, WR)``) from each cell centre to the drivable area; 0 inside. Rows run along
    y, columns along x."""
    return _distance_from_mask(_drivable_mask(road, config), config.map_index.drivable_resolution_m)


FAR_EDGE_M = 1e6   # padding edges: a point there, never near and never crossed by a ray from the scene


def _drivable_edges(road, max_edges: int) -> tuple[np.ndarray, bool]:
    """The boundary of the drivable area (the outer rings' union less the holes', by shapely) as edges
    ``(max_edges, 4)``, padded far away, and whether all of them fit. Exterior and interior rings together:
    a point is inside where a ray from it crosses an odd number of them."""
    import shapely

    edges = np.full((max_edges, 4), FAR_EDGE_M, np.float32)
    outer, holes = drivable_rings(road)
    if not outer:
        return edges, True
    area = shapely.union_all([shapely.Polygon(r) for r in outer])
    if holes:
        area = shapely.difference(area, shapely.union_all([shapely.Polygon(r) for r in holes]))
    rings = []
    for polygon in getattr(area, "geoms", [area]):
        if isinstance(polygon, shapely.Polygon) and not polygon.is_empty:
            rings.append(np.asarray(polygon.exterior.coords))
            rings.extend(np.asarray(ring.coords) for ring in polygon.interiors)
    segments = np.concatenate([np.concatenate([r[:-1], r[1:]], -1) for r in rings]) if rings else np.zeros((0, 4))
    if len(segments) > max_edges:
        return edges, False
    edges[:len(segments)] = segments
    return edges, True


def _prepare_one(scene: Scene, config: SimulatorConfig, illegal: np.ndarray) -> dict:
    """One scene's reference line, its ego state on it, the line bins, the lines beside and ahead, the
    drivable raster and edges, the agents' Frenet positions (or only ``skip_reason``)."""
    ref_cfg = config.reference
    road, ego, agents = scene.road_map, scene.ego, scene.agents
    out: dict = {"skip_reason": SkipReason.OK}
    lane = _choose_ego_lane(road, config)
    R = ref_cfg.num_points
    if lane is None:
        out["skip_reason"] = SkipReason.NO_EGO_LANE
        return out
    # The ego's lane continued through the lanes before and after it (toward the logged end where there is
    # one), smoothed: see reference_polyline.py.
    all_xy, all_valid = np.asarray(road.lane_centerline_xy_m, np.float64), np.asarray(road.lane_centerline_valid)
    lanes = [all_xy[k][all_valid[k]] for k in range(len(all_xy))]
    future_valid = np.asarray(ego.future_valid)
    goal = None
    if future_valid.any():
        last = int(np.flatnonzero(future_valid)[-1])
        goal = np.array([float(ego.future_x_m[last]), float(ego.future_y_m[last])])
    chained = lane_with_neighbours(lanes, lane, join_m=ref_cfg.join_distance_m, max_turn_rad=ref_cfg.max_join_turn_rad,
                                   ahead_m=ref_cfg.num_points * ref_cfg.step_m + ref_cfg.behind_m,
                                   behind_m=ref_cfg.behind_m, goal_xy=goal)
    lane_xy = smooth_polyline(chained, tolerance_m=ref_cfg.smoothing_tolerance_m, spacing_m=ref_cfg.step_m)
    lane_valid = np.ones(len(lane_xy), bool)
    # Where the ego stands along its lane.
    lane_length = float(np.linalg.norm(np.diff(lane_xy, axis=0), axis=1).sum())
    xy_full, heading_full, _, _ = build_reference_path(
        lane_xy, lane_valid, start_s_m=0.0, step_m=ref_cfg.step_m,
        num_points=int(np.ceil(lane_length / ref_cfg.step_m)) + 2)
    ego_s_on_lane, _ = project_to_path(xy_full, heading_full, ref_cfg.step_m, np.zeros(2))
    if lane_length - ego_s_on_lane < ref_cfg.min_ahead_m:
        out["skip_reason"] = SkipReason.REFERENCE_TOO_SHORT
        return out
    start = max(0.0, float(ego_s_on_lane) - ref_cfg.behind_m)
    ref_xy, ref_heading, ref_curvature, _ = build_reference_path(lane_xy, lane_valid, start_s_m=start,
                                                                 step_m=ref_cfg.step_m, num_points=R)
    s0, d0 = project_to_path(ref_xy, ref_heading, ref_cfg.step_m, np.zeros(2))
    s0, d0 = float(s0), float(d0)
    k = int(np.clip(round(s0 / ref_cfg.step_m), 0, R - 1))
    speed = float(np.hypot(ego.vx_mps[-1], ego.vy_mps[-1]))
    relative_heading = float(ego.heading_rad[-1] - ref_heading[k])
    stretch = 1.0 - ref_curvature[k] * d0
    accel_lon = float(ego.ax_mps2[-1])  # heading is 0 at t0: x is the longitudinal axis
    out.update(ref_xy=ref_xy, ref_heading=ref_heading, ref_curvature=ref_curvature, ego_s0=s0, ego_d0=d0,
               ego_s_dot0=speed * np.cos(relative_heading) / stretch, ego_d_dot0=speed * np.sin(relative_heading),
               ego_s_ddot0=accel_lon, ego_speed0=speed, lane_width=float(road.lane_width_m[lane]))

    road, ref_xy, ref_heading = scene.road_map, out["ref_xy"], out["ref_heading"]
    starts, ends = np.asarray(road.line_start_xy_m, np.float64), np.asarray(road.line_end_xy_m, np.float64)
    probe = np.stack([starts, (starts + ends) / 2, ends], axis=1)  # (S, 3, 2)
    s_probe, d_probe = project_to_path(ref_xy, ref_heading, config.reference.step_m, probe)
    types, valid = np.asarray(road.line_type), np.asarray(road.line_valid)
    is_illegal = valid & illegal[types] & (np.abs(d_probe).min(-1) <= config.map_index.line_lateral_reach_m)
    out["seg_bins"] = _line_bins(scene, config, s_probe, d_probe, is_illegal)
    out.update(_lines_beside_and_ahead(out["ego_s0"], out["ego_d0"], s_probe, d_probe, types, valid, is_illegal))
    out["drivable_distance"] = _drivable_raster(road, config)
    out["drivable_edges"], out["drivable_edges_ok"] = _drivable_edges(road, config.map_index.drivable_edges)
    current = scene.current_index
    centres = np.stack([agents.x_m[:, current + 1:], agents.y_m[:, current + 1:]], -1)
    agent_s, agent_d = project_to_path(ref_xy, ref_heading, ref_cfg.step_m, np.nan_to_num(centres))
    out["agent_sd"] = np.stack([agent_s, agent_d], -1)
    # The logged future, scored exactly as driven in synthesize() (sim/scoring), needs the whole horizon.
    out["logged_ok"] = bool(future_valid.size >= 3 and future_valid.all())
    return out


def _line_bins(scene: Scene, config: SimulatorConfig, s_probe, d_probe, is_illegal) -> np.ndarray:
    """``(bins, W)``: per bin of the reference line, every illegal line segment a footprint there can reach
    (nearest first, -1 padding). ``W`` is ``segments_per_bin``, or the next power of two that holds the fullest
    bin: a bin kept to its nearest few dropped a road edge a swerving footprint crossed (a third of procedural
    scenes have a bin of more than 8 within 6 m of the path: junctions, where stop lines and the crossing road's
    edges rank nearest), and the crossing went unseen."""
    ego, ref_cfg = scene.ego, config.reference
    bin_m = config.map_index.line_bin_m
    num_bins = int(np.ceil(ref_cfg.num_points * ref_cfg.step_m / bin_m))
    # A bin is looked up by the rear axle's s; the footprint reaches from the rear overhang to the front
    # bumper, and one step of motion at most 4.5 m further.
    reach_back = float(ego.length_m) / 2 - float(ego.rear_axle_to_center_m) + 1.0
    reach_front = float(ego.length_m) / 2 + float(ego.rear_axle_to_center_m) + 5.5
    seg_lo, seg_hi = s_probe.min(-1), s_probe.max(-1)
    candidates = np.flatnonzero(is_illegal)
    lateral = np.abs(d_probe).min(-1)
    members_of = []
    for b in range(num_bins):
        lo, hi = b * bin_m - reach_back, (b + 1) * bin_m + reach_front
        members = candidates[(seg_hi[candidates] >= lo) & (seg_lo[candidates] <= hi)]
        members_of.append(members[np.argsort(lateral[members], kind="stable")])
    bins = np.full((num_bins, bin_slots(config, max(map(len, members_of), default=0))), -1, dtype=np.int32)
    for b, members in enumerate(members_of):
        bins[b, :len(members)] = members
    return bins


def bin_slots(config: SimulatorConfig, needed: int) -> int:
    """Slots per bin for a fullest bin of ``needed`` segments: ``segments_per_bin``, doubled until they hold it
    (powers of two, so that batches share a few compiled shapes)."""
    slots = config.map_index.segments_per_bin
    while slots < needed:
        slots *= 2
    return slots


def _lines_beside_and_ahead(s0: float, d0: float, s_probe, d_probe, types, valid, is_illegal) -> dict:
    """The nearest line beside the ego on each side (for legal lane changes) and the nearest illegal one ahead
    on each side: their lateral offsets and types, (2,) each (left, right)."""
    seg_lo, seg_hi = s_probe.min(-1), s_probe.max(-1)
    mid_s, mid_d = s_probe[:, 1], d_probe[:, 1]
    beside = valid & (seg_lo <= s0 + 2.0) & (seg_hi >= s0 - 2.0) & (types != LineType.STOP_LINE)
    ahead = is_illegal & (mid_s >= s0 - 5.0) & (mid_s <= s0 + 40.0)
    side_d = np.full(2, np.nan)
    side_type = np.zeros(2, dtype=np.int32)
    illegal_d = np.full(2, np.nan)
    illegal_kind = np.zeros(2, dtype=np.int32)
    # d at the ego's s, interpolated along each segment's projection.
    frac = np.clip((s0 - s_probe[:, 0]) / np.where(np.abs(s_probe[:, 2] - s_probe[:, 0]) > 1e-6,
                                                   s_probe[:, 2] - s_probe[:, 0], 1.0), 0.0, 1.0)
    d_at_ego = d_probe[:, 0] + frac * (d_probe[:, 2] - d_probe[:, 0])
    for side, sign in ((0, 1.0), (1, -1.0)):
        mask = beside & (sign * (d_at_ego - d0) > 0.3)
        if mask.any():
            k_line = np.flatnonzero(mask)[np.argmin(np.abs(d_at_ego[mask] - d0))]
            side_d[side], side_type[side] = d_at_ego[k_line], types[k_line]
        mask = ahead & (sign * (mid_d - d0) > 0.3)
        if mask.any():
            k_line = np.flatnonzero(mask)[np.argmin(np.abs(mid_d[mask] - d0))]
            illegal_d[side], illegal_kind[side] = mid_d[k_line], types[k_line]
    return {"side_line_d": side_d, "side_line_type": side_type, "illegal_line_d": illegal_d,
            "illegal_line_type": illegal_kind}


def prepare_scene(scene: Scene, config: SimulatorConfig, rules: RulesConfig) -> dict:
    """The per-scene part of :func:`prepare_scenes` for one unbatched scene: its ``skip_reason`` and, where it is
    OK, the fields of :class:`PreparedScenes` that need the scene alone (shapes without the batch axis), the line
    bin table included. The costly part of the preparation, so ``drivemrp synth`` runs it in its worker
    processes ahead of the simulator; :func:`assemble_prepared` joins a batch of them."""
    try:
        scene.validate()
    except SceneValidationError:
        return {"skip_reason": SkipReason.INVALID_SCENE}
    prepared = _prepare_one(scene, config, illegal_type_mask(rules))
    if prepared["skip_reason"] != SkipReason.OK:
        return prepared
    prepared["bin_segments"], prepared["bin_types"] = _bin_table(scene.road_map, prepared["seg_bins"])
    return prepared


def _bin_table(road, seg_bins):
    """One unbatched road map's line bin table (:func:`bin_segment_table`) for its ``seg_bins``."""
    return bin_segment_table(np.nan_to_num(np.asarray(road.line_start_xy_m, np.float32)),
                             np.nan_to_num(np.asarray(road.line_end_xy_m, np.float32)), np.asarray(road.line_type),
                             seg_bins)


def assemble_prepared(scenes: Scene, per_scene: list[dict], config: SimulatorConfig) -> PreparedScenes:
    """:class:`PreparedScenes` of a batch (batch shape ``(B,)``) from :func:`prepare_scene` of each of its scenes,
    in order; the agents' boxes, validity and speeds come from the batch itself."""
    (B,) = scenes.batch_shape
    if len(per_scene) != B:
        raise ValueError(f"assemble_prepared: {len(per_scene)} prepared scenes for a batch of {B}")
    current = scenes.current_index
    time_s = np.asarray(scenes.time_s)
    R = config.reference.num_points
    index = config.map_index
    HR, WR = raster_shape(config)
    NB = int(np.ceil(R * config.reference.step_m / index.line_bin_m))
    agents = scenes.agents
    A = agents.x_m.shape[1]
    F = agents.x_m.shape[2] - current - 1
    fields: dict[str, np.ndarray] = {
        "ok": np.zeros(B, bool), "skip_reason": np.zeros(B, np.int32),
        "ref_xy": np.zeros((B, R, 2), np.float32), "ref_heading": np.zeros((B, R), np.float32),
        "ref_curvature": np.zeros((B, R), np.float32),
        **{name: np.zeros(B, np.float32) for name in ("ego_s0", "ego_d0", "ego_s_dot0", "ego_d_dot0", "ego_s_ddot0",
                                                       "ego_speed0", "lane_width")},
        "seg_bins": np.full((B, NB, max([index.segments_per_bin] + [p["seg_bins"].shape[-1] for p in per_scene
                                                                   if "seg_bins" in p])), -1, np.int32),
        "side_line_d": np.full((B, 2), np.nan, np.float32), "side_line_type": np.zeros((B, 2), np.int32),
        "illegal_line_d": np.full((B, 2), np.nan, np.float32), "illegal_line_type": np.zeros((B, 2), np.int32),
        "drivable_distance": np.zeros((B, HR, WR), np.float32),
        "drivable_edges": np.full((B, index.drivable_edges, 4), FAR_EDGE_M, np.float32),
        "drivable_edges_ok": np.zeros(B, bool),
        "agent_sd": np.zeros((B, A, F, 2), np.float32),
        "logged_ok": np.zeros(B, bool),
    }
    tables = [None] * B   # each scene's (bin_segments, bin_types)
    for b, prepared in enumerate(per_scene):
        prepared = dict(prepared)
        fields["skip_reason"][b] = prepared.pop("skip_reason")
        if fields["skip_reason"][b] != SkipReason.OK:
            # A scene left out still has its (empty) bin table: the one an all-empty bin index gives.
            tables[b] = _bin_table(index_scene(scenes.road_map, b), fields["seg_bins"][b])
            continue
        fields["ok"][b] = True
        slots = fields["seg_bins"].shape[-1]
        seg_bins = prepared.pop("seg_bins")
        fields["seg_bins"][b, :, :seg_bins.shape[-1]] = seg_bins
        tables[b] = widen_bin_table(prepared.pop("bin_segments"), prepared.pop("bin_types"), slots)
        for name, value in prepared.items():
            fields[name][b] = value
    bin_segments, bin_types = np.stack([t[0] for t in tables]), np.stack([t[1] for t in tables])
    future = slice(current + 1, None)
    agent_box = np.stack([agents.x_m[:, :, future], agents.y_m[:, :, future], agents.heading_rad[:, :, future],
                          np.broadcast_to(agents.length_m[:, :, None], (B, A, F)),
                          np.broadcast_to(agents.width_m[:, :, None], (B, A, F))], axis=-1).astype(np.float32)
    agent_valid = np.asarray(agents.valid[:, :, future]) & fields["ok"][:, None, None]
    agent_box = np.where(agent_valid[..., None], np.nan_to_num(agent_box), 0.0)
    agent_speed = np.where(agent_valid, np.nan_to_num(np.hypot(agents.vx_mps[:, :, future], agents.vy_mps[:, :, future])),
                           0.0).astype(np.float32)
    return PreparedScenes(
        **fields, bin_segments=bin_segments, bin_types=bin_types,
        ego_length=np.asarray(scenes.ego.length_m, np.float32), ego_width=np.asarray(scenes.ego.width_m, np.float32),
        ego_rear_to_center=np.asarray(scenes.ego.rear_axle_to_center_m, np.float32),
        future_time=np.asarray(time_s[:, future], np.float32),
        agent_box=agent_box, agent_valid=agent_valid, agent_speed=agent_speed,
        agent_type=np.asarray(agents.agent_type), agent_track_id=np.asarray(agents.track_id))


def prepare_scenes(scenes: Scene, config: SimulatorConfig, rules: RulesConfig) -> PreparedScenes:
    """Prepare a batch of scenes (batch shape ``(B,)``) for :func:`drivemrp.sim.synthesis.kernel.synthesize`."""
    (B,) = scenes.batch_shape
    return assemble_prepared(scenes, [prepare_scene(index_scene(scenes, b), config, rules) for b in range(B)], config)


def raster_shape(config: SimulatorConfig) -> tuple[int, int]:
    """(HR, WR): rows (along y) and columns (along x) of the drivable raster."""
    index = config.map_index
    return (int(round((index.drivable_y_range_m[1] - index.drivable_y_range_m[0]) / index.drivable_resolution_m)),
            int(round((index.drivable_x_range_m[1] - index.drivable_x_range_m[0]) / index.drivable_resolution_m)))


def raster_geometry(config: SimulatorConfig) -> tuple[float, float, float]:
    """(x origin, y origin, resolution) of the drivable raster: cell (row i, col j) centre is
    (x0 + (j + 0.5) res, y0 + (i + 0.5) res)."""
    index = config.map_index
    return index.drivable_x_range_m[0], index.drivable_y_range_m[0], index.drivable_resolution_m

