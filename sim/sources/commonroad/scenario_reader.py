"""A CommonRoad scenario (XML, read with commonroad-io) -> scenes in the same format as every other source.

What becomes what:

- **map**: every lanelet's centre line is a lane (lanes side by side in one direction share a lane group),
  its left and right bounds are typed lines (``type_mapping.line_type``; a bound two lanelets share is one
  line; a bound with no neighbour named is a road edge only along the drivable area's outline), the union of
  the drivable lanelets' polygons (slivers between them closed) is the drivable area, crosswalk lanelets are crosswalks,
  and the lanelets an intersection's incomings lead into (with those typed ``intersection``) are its area.
  Speed limits and traffic lights are not read (lanes get speed limit 0, unknown, and no light).
- **agents**: dynamic obstacles with their recorded states (the box centre the library computes for each
  state, its orientation, the speed along it), static obstacles as objects standing still for the whole
  window (road boundaries and buildings left out). Heights are estimates (``ESTIMATED_HEIGHT_M``).
- **ego**: a recorded vehicle of the scenario (``EGO_OBSTACLE_TYPES``). ``longest``: the one observed the
  longest that has at least one anchor (ties: the lowest obstacle id); ``all``: each such vehicle in turn,
  lowest id first. Its recorded future is the scene's logged trajectory. The scene frame's origin is its rear
  axle, put ``REAR_AXLE_FRACTION`` of its length behind the box centre (the ratio of AV2's ego, 1.422 m of
  4.877 m), since CommonRoad records centres.
- **anchors**: every ``anchor_every_s`` with the whole future (3 s by default) recorded and at least
  ``commonroad_min_history_s`` of history (CommonRoad scenarios are often 4-6 s long; earlier history steps are
  marked invalid).

commonroad-io's XML reader is used directly (``file_reader_xml``): the package's top-level reader also imports
its protobuf reader, whose pinned protobuf version this project does not install.
"""

from __future__ import annotations

import contextlib
import io
import logging
from pathlib import Path

import numpy as np

from drivemrp.errors import DriveMRPError
from drivemrp.sim.scene.model import SceneLimits, SceneMeta, empty_scene
from drivemrp.sim.sources.commonroad.type_mapping import (EGO_OBSTACLE_TYPES, ESTIMATED_HEIGHT_M,
                                                          OBSTACLE_AGENT_TYPES, lanelet_role, line_type, stricter)
from drivemrp.sim.sources.dense_tracks import DenseTracks, fill_window, grid_stride, window_anchors
from drivemrp.sim.sources.locations import global_pose, location_name
from drivemrp.sim.sources.vector_map import VectorMap, pack_scene_map

REAR_AXLE_FRACTION = 1.422 / 4.877
INSTALL_HINT = ("the CommonRoad source needs commonroad-io: pip install --no-deps commonroad-io==2026.1 "
                "(scripts/setup_env.sh installs it)")


class _Notes(logging.Handler):
    """Collects what commonroad-io logs while reading one file (e.g. intersections in the 2020a format)."""

    def __init__(self):
        super().__init__(level=logging.INFO)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def read_scenario(path: Path) -> tuple[object, list[str]]:
    """``(scenario, notes)`` from a CommonRoad XML file (``notes``: what the library logged while reading, one
    line summing them up); DriveMRPError naming the file otherwise."""
    try:
        from commonroad.common.reader.file_reader_xml import XMLFileReader
    except ImportError:
        raise DriveMRPError(f"{path}: {INSTALL_HINT}") from None
    library_log = logging.getLogger("commonroad")
    notes, level, propagate = _Notes(), library_log.level, library_log.propagate
    library_log.addHandler(notes)
    library_log.setLevel(logging.INFO)
    library_log.propagate = False   # its notes go to the export's warnings, not through the progress bar
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            scenario, _ = XMLFileReader(str(path)).open()
    except Exception as exc:   # noqa: BLE001 (lxml, assertions and value errors of a malformed file)
        raise DriveMRPError(f"{path}: not a readable CommonRoad scenario ({type(exc).__name__}: "
                            f"{str(exc)[:200]})") from None
    finally:
        library_log.removeHandler(notes)
        library_log.setLevel(level)
        library_log.propagate = propagate
    summary = [f"commonroad-io noted {len(notes.messages)} thing(s) while reading, e.g. {notes.messages[0]!r}"] \
        if notes.messages else []
    return scenario, summary


def _intersection_lanelets(network) -> set[int]:
    inside = {l.lanelet_id for l in network.lanelets if "INTERSECTION" in {t.name for t in l.lanelet_type}}
    for intersection in network.intersections:
        for incoming in intersection.incomings:
            inside |= set(incoming.outgoing_right) | set(incoming.outgoing_straight) | set(incoming.outgoing_left)
    return inside


def _line_key(vertices: np.ndarray) -> bytes:
    """The same polyline whichever way it runs (two lanelets of opposite directions share a bound reversed)."""
    rounded = np.round(vertices, 3)
    if tuple(rounded[-1]) < tuple(rounded[0]):
        rounded = rounded[::-1]
    return rounded.tobytes()


def _lane_groups(lanes: list) -> np.ndarray:
    """Lanes side by side in one direction share a group (the adjacency of the lanelets, transitively)."""
    index = {l.lanelet_id: i for i, l in enumerate(lanes)}
    parent = list(range(len(lanes)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, lanelet in enumerate(lanes):
        for other, same in ((lanelet.adj_left, lanelet.adj_left_same_direction),
                            (lanelet.adj_right, lanelet.adj_right_same_direction)):
            if other is not None and same and other in index:
                parent[root(i)] = root(index[other])
    return np.array([root(i) for i in range(len(lanes))], dtype=np.int64)


def lanelet_vector_map(network) -> VectorMap:
    """The lanelet network as a :class:`VectorMap` in the scenario's frame."""
    import shapely

    inside = _intersection_lanelets(network)
    roles = {l.lanelet_id: lanelet_role({t.name for t in l.lanelet_type}) for l in network.lanelets}
    lanes = [l for l in network.lanelets if roles[l.lanelet_id] == "lane"]
    polygons = {l.lanelet_id: shapely.make_valid(shapely.Polygon(np.concatenate(
        [l.left_vertices, l.right_vertices[::-1]]))) for l in network.lanelets}
    drivable = _drivable_area([polygons[i] for i, role in roles.items() if role in ("lane", "drivable")])
    outline = drivable.boundary
    lines: dict[bytes, tuple[np.ndarray, int]] = {}
    for lanelet in network.lanelets:
        if roles[lanelet.lanelet_id] not in ("lane", "drivable"):
            continue
        for vertices, marking, neighbour in ((lanelet.left_vertices, lanelet.line_marking_left_vertices,
                                               lanelet.adj_left),
                                              (lanelet.right_vertices, lanelet.line_marking_right_vertices,
                                               lanelet.adj_right)):
            vertices = np.asarray(vertices, float)
            # A side with no lanelet named beside it may still have road beyond it (lanelets crossing a junction
            # that no intersection element lists, merges): only where the road ends is it an edge.
            beside = neighbour is not None or not _on_outline(vertices, outline)
            kind = line_type(marking.name, beside, lanelet.lanelet_id in inside)
            key = _line_key(vertices)
            if key in lines:
                kind = stricter(kind, lines[key][1])
            lines[key] = (vertices, int(kind))
    intersections = [shapely.union_all([polygons[i] for i in group if i in polygons])
                     for group in _intersection_groups(network, inside)]
    widths = [float(np.mean(np.linalg.norm(np.asarray(l.left_vertices) - np.asarray(l.right_vertices), axis=1)))
              for l in lanes]
    return VectorMap(
        centerlines=np.array([shapely.LineString(l.center_vertices) for l in lanes], dtype=object),
        lane_speed_limit_mps=np.zeros(len(lanes)), lane_width_m=np.array(widths, float),
        lane_light_key=np.full(len(lanes), -1, np.int64), lane_group=_lane_groups(lanes),
        boundaries=np.array([shapely.LineString(v) for v, _ in lines.values()], dtype=object),
        boundary_types=np.array([k for _, k in lines.values()], np.int64), drivable=drivable,
        crosswalks=np.array([polygons[i] for i, role in roles.items() if role == "crosswalk"], dtype=object),
        intersections=np.array([p for p in intersections if not p.is_empty], dtype=object))


CLOSE_SLIVERS_M = 0.25   # gaps narrower than twice this between neighbouring lanelets' polygons are closed
ON_OUTLINE_M = 0.1       # a bound this close to the drivable area's outline runs along it


def _drivable_area(polygons: list):
    """The lanelets' union with the slivers between them closed (a morphological closing, mitred so that corners
    stay): recorded lanelets meet with centimetre gaps, which would be holes, and road edges, inside a lane."""
    import shapely

    if not polygons:
        return shapely.MultiPolygon()
    union = shapely.make_valid(shapely.union_all(polygons))
    closed = union.buffer(CLOSE_SLIVERS_M, join_style="mitre").buffer(-CLOSE_SLIVERS_M, join_style="mitre")
    return shapely.make_valid(closed) if not closed.is_empty else union


def _on_outline(vertices: np.ndarray, outline) -> bool:
    """Whether a lanelet bound (``vertices (P, 2)``) runs along the drivable area's outline: most of nine points
    on it lie within ``ON_OUTLINE_M`` of the outline. A bound inside the area (lanelets beside it that the file
    does not name as neighbours, a merging taper, lanelets crossing a junction) is no road edge."""
    import shapely

    line = shapely.LineString(vertices)
    if line.length < 1e-6 or outline.is_empty:
        return False
    points = shapely.line_interpolate_point(line, np.linspace(0.05, 0.95, 9), normalized=True)
    return int((shapely.distance(points, outline) <= ON_OUTLINE_M).sum()) >= 5


def _intersection_groups(network, inside: set[int]) -> list[set[int]]:
    groups = []
    for intersection in network.intersections:
        group = set()
        for incoming in intersection.incomings:
            group |= set(incoming.outgoing_right) | set(incoming.outgoing_straight) | set(incoming.outgoing_left)
        groups.append(group)
    listed = set().union(*groups) if groups else set()
    typed = inside - listed   # lanelets typed "intersection" that no intersection element names
    return groups + ([typed] if typed else [])


def _box(shape, state) -> tuple[float, float, float, float, float]:
    """``(x, y, heading, length, width)`` of an obstacle's box at ``state``: the occupancy commonroad-io
    computes (the centre, with the shape's origin shift), sized by its shape."""
    from shapely import affinity

    occupancy = shape.compute_occupancy_for_state(state)
    heading = float(state.orientation) if getattr(state, "orientation", None) is not None else 0.0
    if hasattr(occupancy, "rect_center"):
        center = occupancy.rect_center
        return center.x, center.y, float(occupancy.orientation), float(occupancy.length), float(occupancy.width)
    outline = occupancy.shapely_object
    if hasattr(shape, "radius"):
        return outline.centroid.x, outline.centroid.y, heading, 2 * float(shape.radius), 2 * float(shape.radius)
    rotated = affinity.rotate(outline, -heading, origin=outline.centroid, use_radians=True)
    x0, y0, x1, y1 = rotated.bounds
    return outline.centroid.x, outline.centroid.y, heading, x1 - x0, y1 - y0


def _states(obstacle) -> list:
    states = [obstacle.initial_state]
    prediction = getattr(obstacle, "prediction", None)
    trajectory = getattr(prediction, "trajectory", None)
    if trajectory is not None:
        states.extend(trajectory.state_list)
    return states


def _velocity(state) -> tuple[float, float] | None:
    """World-frame velocity: CommonRoad's ``velocity`` is the speed along the orientation, unless the state also
    has ``velocity_y`` (point-mass states), when the two are world components."""
    speed = getattr(state, "velocity", None)
    if speed is None:
        return None
    side = getattr(state, "velocity_y", None)
    if side is not None:
        return float(speed), float(side)
    heading = float(getattr(state, "orientation", 0.0) or 0.0)
    return float(speed) * np.cos(heading), float(speed) * np.sin(heading)


def scenario_tracks(scenario, where: str) -> tuple[DenseTracks, list[str]]:
    """Every kept obstacle as a row of dense tracks on the scenario's time steps, and each row's type name."""
    obstacles = [o for o in list(scenario.dynamic_obstacles) + list(scenario.static_obstacles)
                 if OBSTACLE_AGENT_TYPES.get(o.obstacle_type.name) is not None]
    obstacles.sort(key=lambda o: o.obstacle_id)
    dynamic = {o.obstacle_id for o in scenario.dynamic_obstacles}
    last_step = max([int(s.time_step) for o in obstacles if o.obstacle_id in dynamic for s in _states(o)],
                    default=0)
    shape = (len(obstacles), last_step + 1)
    arrays = {name: np.zeros(shape) for name in ("x_m", "y_m", "heading_rad", "vx_mps", "vy_mps")}
    valid, sizes, missing_velocity = np.zeros(shape, bool), np.zeros((len(obstacles), 2)), np.zeros(shape, bool)
    for row, obstacle in enumerate(obstacles):
        states = _states(obstacle)
        if obstacle.obstacle_id not in dynamic:   # standing still at its initial state, every step
            states = [states[0]] * shape[1]
        for step, state in enumerate(states):
            t = int(state.time_step) if obstacle.obstacle_id in dynamic else step
            if not 0 <= t < shape[1]:
                continue
            x, y, heading, length, width = _box(obstacle.obstacle_shape, state)
            velocity = (0.0, 0.0) if obstacle.obstacle_id not in dynamic else _velocity(state)
            if not np.isfinite([x, y, heading]).all():
                raise DriveMRPError(f"{where}: obstacle {obstacle.obstacle_id} time step {t}: position or "
                                    f"orientation not finite")
            arrays["x_m"][row, t], arrays["y_m"][row, t], arrays["heading_rad"][row, t] = x, y, heading
            if velocity is None:
                missing_velocity[row, t] = True
            else:
                arrays["vx_mps"][row, t], arrays["vy_mps"][row, t] = velocity
            valid[row, t] = True
            sizes[row] = length, width
    _difference_missing_velocities(arrays, valid, missing_velocity, float(scenario.dt))
    types = [OBSTACLE_AGENT_TYPES[o.obstacle_type.name] for o in obstacles]
    tracks = DenseTracks(track_ids=np.array([str(o.obstacle_id) for o in obstacles]), valid=valid, **arrays,
                         length_m=sizes[:, 0], width_m=sizes[:, 1],
                         height_m=np.array([ESTIMATED_HEIGHT_M[t] for t in types], float),
                         agent_type=np.array([int(t) for t in types], np.int64), step_s=float(scenario.dt))
    return tracks, [o.obstacle_type.name for o in obstacles]


def _difference_missing_velocities(arrays: dict, valid: np.ndarray, missing: np.ndarray, step_s: float) -> None:
    """Velocities a file leaves out: central differences of the positions (one-sided at a track's ends)."""
    for row, t in zip(*np.nonzero(missing)):
        ahead = t + 1 if t + 1 < valid.shape[1] and valid[row, t + 1] else t
        behind = t - 1 if t >= 1 and valid[row, t - 1] else t
        span = max(ahead - behind, 1) * step_s
        arrays["vx_mps"][row, t] = (arrays["x_m"][row, ahead] - arrays["x_m"][row, behind]) / span
        arrays["vy_mps"][row, t] = (arrays["y_m"][row, ahead] - arrays["y_m"][row, behind]) / span


class CommonRoadScenario:
    """One CommonRoad XML file; ``egos(...)``, ``anchors(...)`` and ``build_scene(...)`` make its scenes."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise DriveMRPError(f"{self.path}: no such CommonRoad file")
        self.scenario, self.warnings = read_scenario(self.path)
        self.scenario_id = str(self.scenario.scenario_id)
        self.tracks, self.type_names = scenario_tracks(self.scenario, str(self.path))
        self.vector_map = lanelet_vector_map(self.scenario.lanelet_network)
        sid = self.scenario.scenario_id
        self.location = location_name(f"{sid.country_id}_{sid.map_name}")

    def _stride(self, limits: SceneLimits) -> int:
        return grid_stride(self.tracks.step_s, limits, str(self.path), "this CommonRoad scenario")

    def anchors(self, ego_row: int, limits: SceneLimits, every_s: float, min_history_s: float) -> list[int]:
        """t0 steps where the ego is observed over its whole future and the required history (vehicles leave a
        CommonRoad scenario before it ends)."""
        stride = self._stride(limits)
        min_history = min(limits.num_history_steps, int(np.ceil(min_history_s / limits.dt_s - 1e-9)))
        observed = self.tracks.valid[ego_row]
        return [t for t in window_anchors(self.tracks, ego_row, limits, every_s, stride, min_history)
                if observed[t - min_history * stride:t + limits.num_future_steps * stride + 1:stride].all()]

    def egos(self, rule: str, limits: SceneLimits, every_s: float, min_history_s: float) -> list[int]:
        """The rows the scenes are built around, by ``rule`` (``longest`` or ``all``; see the module docstring)."""
        candidates = [row for row, name in enumerate(self.type_names)
                      if name in EGO_OBSTACLE_TYPES and self.anchors(row, limits, every_s, min_history_s)]
        if rule == "all":
            return candidates
        if rule != "longest":
            raise DriveMRPError(f"commonroad ego rule {rule!r}: expected 'longest' or 'all'")
        observed = self.tracks.valid.sum(axis=1)
        return sorted(candidates, key=lambda row: (-int(observed[row]), int(self.tracks.track_ids[row])))[:1]

    def ego_frame_tracks(self, ego_row: int) -> DenseTracks:
        """The tracks with the ego's row moved from its box centre to its rear axle."""
        import dataclasses

        back = REAR_AXLE_FRACTION * float(self.tracks.length_m[ego_row])
        x, y = self.tracks.x_m.copy(), self.tracks.y_m.copy()
        x[ego_row] -= back * np.cos(self.tracks.heading_rad[ego_row])
        y[ego_row] -= back * np.sin(self.tracks.heading_rad[ego_row])
        return dataclasses.replace(self.tracks, x_m=x, y_m=y)

    def build_scene(self, ego_row: int, anchor: int, limits: SceneLimits, radius_m: float,
                    tracks: DenseTracks | None = None) -> tuple[dict, SceneMeta]:
        """The scene around row ``ego_row`` with t0 at time step ``anchor`` (``tracks``: from
        :meth:`ego_frame_tracks`, made once per ego)."""
        tracks = tracks if tracks is not None else self.ego_frame_tracks(ego_row)
        length = float(self.tracks.length_m[ego_row])
        ego_size = {"length_m": length, "width_m": float(self.tracks.width_m[ego_row]),
                    "rear_axle_to_center_m": REAR_AXLE_FRACTION * length}
        flat = empty_scene(limits)
        origin, yaw0, slot_ids = fill_window(flat, tracks, ego_row, anchor, self._stride(limits), limits, ego_size)
        facts = pack_scene_map(self.vector_map, origin, yaw0, limits, radius_m, {}, flat)
        road = "intersection" if facts.pop("in_intersection") else "road"
        ego_id = str(self.tracks.track_ids[ego_row])
        meta = SceneMeta(scene_id=f"commonroad-{self.scenario_id}-{ego_id}-{anchor:03d}", source="commonroad",
                         log_name=self.scenario_id, scene_token=f"{ego_id}:{anchor}",
                         timestamp_us=int(round(anchor * self.tracks.step_s * 1e6)), location=self.location,
                         scenario_type="unknown", camera_image_path=None,
                         attributes={"road_type": f"{road} ({self.scenario_id})", "track_uuids": slot_ids,
                                     "ego_obstacle_id": ego_id,
                                     "ego_pose_global": global_pose(origin, yaw0, "commonroad scenario frame"),
                                     **facts})
        return flat, meta
