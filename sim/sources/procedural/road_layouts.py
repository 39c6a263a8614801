"""Road layouts in a road frame: straight and curved multi-lane roads, a four-way
intersection with crosswalks and stop lines, and a motorway on-ramp merge.

Each builder returns a :class:`RoadLayout`: reference lines ("strips") that
lanes and agents are laid along, typed line polylines, drivable polygons,
crosswalks, the lanes traffic drives in, and where the ego may be placed.
The generator then moves everything into the ego frame at t0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.sim.sources.procedural.config import LayoutConfig
from drivemrp.sim.sources.procedural.road_curve import RoadCurve
from drivemrp.sim.scene.model import LineType, TrafficLightState


@dataclasses.dataclass
class TrafficLane:
    """A lane that traffic drives in, as an offset ``d_m`` on strip ``strip``'s reference line."""

    strip: int
    d_m: float
    direction: int                    # +1 drives towards increasing s, -1 against
    width_m: float
    speed_limit_mps: float
    light: TrafficLightState
    s_range: tuple[float, float]      # where the lane exists along the strip
    stop_s: float | None = None       # the stop line on this lane, if any
    exit_s: float | None = None       # where the lane leaves the intersection box after the stop line
    lane_index: int = 0               # 0 = leftmost lane of its direction
    ego_direction: bool = True        # same travel direction as the ego's road

    def centerline(self, strips: list[RoadCurve], step_m: float) -> np.ndarray:
        """Points (N, 2) in driving order."""
        s = strips[self.strip].sample_s(self.s_range[0], self.s_range[1], step_m)
        points = strips[self.strip].points(s, self.d_m)
        return points if self.direction > 0 else points[::-1]


@dataclasses.dataclass
class RoadLayout:
    """Everything static in a scene, in the road frame."""

    name: str
    strips: list[RoadCurve]
    traffic_lanes: list[TrafficLane]
    lines: list[tuple[np.ndarray, LineType]]                  # polylines (N, 2) with their type
    drivable: list[np.ndarray]                                # polygons (V, 2)
    crosswalks: list[np.ndarray]                              # polygons (4, 2)
    ego_placements: list[tuple[int, float]]                   # (traffic lane index, s on its strip)
    sidewalks: list[tuple[int, float, tuple[float, float]]]   # (strip, d, s range) where pedestrians walk
    extra_lanes: list[tuple[np.ndarray, float, float, TrafficLightState]] = dataclasses.field(default_factory=list)
    # Pedestrian crossings: (start (2,), end (2,), the light of the road crossed); walk when it is red.
    crossing_paths: list[tuple[np.ndarray, np.ndarray, TrafficLightState]] = dataclasses.field(default_factory=list)
    attributes: dict = dataclasses.field(default_factory=dict)


_CURVE_DESIGN_LATERAL_ACCEL_MPS2 = 2.0


def _line_step(config: LayoutConfig, curved: bool) -> float:
    return config.segment_length_m if curved else 4 * config.segment_length_m


def _lane_line_type(rng: np.random.Generator, config: LayoutConfig) -> LineType:
    return LineType.SOLID if rng.random() < config.solid_lane_line_probability else LineType.DASHED


def _strip_polygon(strip: RoadCurve, s: np.ndarray, d_right: float, d_left: float) -> np.ndarray:
    return np.concatenate([strip.points(s, d_right), strip.points(s[::-1], d_left)])


def _cross_section(rng, config: LayoutConfig, strip_index: int, strip: RoadCurve, n_fwd: int, n_back: int,
                   width: float, speed_limit: float, segments: list[tuple[float, float]], step: float,
                   lights: tuple[TrafficLightState, TrafficLightState] = (TrafficLightState.UNKNOWN,) * 2,
                   right_edge: bool = True) -> tuple[list, list]:
    """Lines and traffic lanes of a road: ``n_fwd`` lanes right of the reference, ``n_back`` left of it.

    ``segments`` are the s-ranges where paint exists (an intersection cuts it).
    """
    lines: list[tuple[np.ndarray, LineType]] = []
    offsets: list[tuple[float, LineType]] = []
    offsets.append((0.0, LineType.DOUBLE_SOLID if n_back > 0 else LineType.ROAD_EDGE))
    offsets += [(-i * width, _lane_line_type(rng, config)) for i in range(1, n_fwd)]
    if right_edge:
        offsets.append((-n_fwd * width, LineType.ROAD_EDGE))
    if n_back > 0:
        offsets += [(i * width, _lane_line_type(rng, config)) for i in range(1, n_back)]
        offsets.append((n_back * width, LineType.ROAD_EDGE))
    for s_from, s_to in segments:
        s = strip.sample_s(s_from, s_to, step)
        for d, line_type in offsets:
            lines.append((strip.points(s, d), line_type))
    s_range = (segments[0][0], segments[-1][1])
    lanes = [TrafficLane(strip_index, -(i + 0.5) * width, +1, width, speed_limit, lights[0], s_range, lane_index=i)
             for i in range(n_fwd)]
    lanes += [TrafficLane(strip_index, (j + 0.5) * width, -1, width, speed_limit, lights[1], s_range,
                          lane_index=j, ego_direction=False) for j in range(n_back)]
    return lines, lanes


def _speed_limit(rng, config: LayoutConfig, urban: bool) -> float:
    low, high = config.speed_limit_mps
    if urban:
        high = min(high, max(low, 16.7))
    # Limits come in 5 km/h steps on real signs.
    kmh = np.round(rng.uniform(low, high) * 3.6 / 5.0) * 5.0
    return float(np.clip(kmh / 3.6, low, high))


def build_open_road(rng: np.random.Generator, config: LayoutConfig, curved: bool) -> RoadLayout:
    """A straight or curved multi-lane road, one-way (median edge) or two-way (double-solid centre)."""
    n_fwd = int(rng.integers(config.lanes_ego_direction[0], config.lanes_ego_direction[1] + 1))
    two_way = rng.random() < config.two_way_probability
    n_back = int(rng.integers(config.lanes_oncoming[0], config.lanes_oncoming[1] + 1)) if two_way else 0
    width = float(rng.uniform(*config.lane_width_m))
    length = config.road_behind_m + config.road_ahead_m
    curvature, onset, radius = 0.0, 0.0, float("inf")
    if curved:
        radius = float(np.exp(rng.uniform(np.log(config.curve_radius_m[0]), np.log(config.curve_radius_m[1]))))
        curvature = float(rng.choice([-1.0, 1.0])) / radius
        onset = float(np.clip(config.road_behind_m + rng.uniform(-40.0, 40.0), 0.0, length))
    strip = RoadCurve.from_curvature((0.0, 0.0), 0.0, length, curvature_onset_m=onset,
                                         curvature_per_m=curvature)
    speed_limit = _speed_limit(rng, config, urban=two_way)
    if curved:
        # Curves are signed for the speed they can be driven at: about 2 m/s^2 of lateral acceleration.
        design_kmh = np.floor(np.sqrt(_CURVE_DESIGN_LATERAL_ACCEL_MPS2 * radius) * 3.6 / 5.0) * 5.0
        speed_limit = float(max(min(speed_limit, design_kmh / 3.6), config.speed_limit_mps[0]))
    step = _line_step(config, curved)
    lines, lanes = _cross_section(rng, config, 0, strip, n_fwd, n_back, width, speed_limit, [(0.0, length)], step)
    s = strip.sample_s(0.0, length, step)
    drivable = [_strip_polygon(strip, s, -n_fwd * width, n_back * width)]
    sidewalk_s = (0.0, length)
    sidewalks = [(0, -n_fwd * width - 3.5, sidewalk_s)]
    if two_way:
        sidewalks.append((0, n_back * width + 3.5, sidewalk_s))
    ego_lanes = [i for i, lane in enumerate(lanes) if lane.ego_direction]
    return RoadLayout(
        name="curve" if curved else "straight", strips=[strip], traffic_lanes=lanes, lines=lines,
        drivable=drivable, crosswalks=[], ego_placements=[(i, config.road_behind_m) for i in ego_lanes],
        sidewalks=sidewalks,
        attributes={"road_type": ("curved" if curved else "straight") + (" two-way road" if two_way else " one-way road"),
                    "lanes_ego_direction": n_fwd, "lanes_oncoming": n_back, "lane_width_m": round(width, 2),
                    "curve_radius_m": round(radius, 1) if curved else None,
                    "curve_direction": (("left" if curvature > 0 else "right") if curved else None),
                    "speed_limit_mps": round(speed_limit, 2)})


def build_intersection(rng: np.random.Generator, config: LayoutConfig) -> RoadLayout:
    """A signalised four-way intersection of two straight two-way roads, with crosswalks and stop lines."""
    n_fwd = int(rng.integers(config.lanes_ego_direction[0], min(config.lanes_ego_direction[1], 3) + 1))
    n_back = int(rng.integers(config.lanes_oncoming[0], config.lanes_oncoming[1] + 1))
    m_fwd = int(rng.integers(1, 3))
    m_back = int(rng.integers(1, 3))
    width = float(rng.uniform(*config.lane_width_m))
    cross_width = float(rng.uniform(*config.lane_width_m))
    length = config.road_behind_m + config.road_ahead_m
    centre_s = config.road_behind_m + float(rng.uniform(*config.intersection_distance_m))
    crosswalk_w = float(rng.uniform(*config.crosswalk_width_m))
    speed_limit = _speed_limit(rng, config, urban=True)
    cross_speed = _speed_limit(rng, config, urban=True)
    main = RoadCurve.from_curvature((0.0, 0.0), 0.0, length)
    cross_length = 100.0
    cross = RoadCurve.from_curvature((centre_s, -cross_length / 2), np.pi / 2, cross_length)
    # The box where the roads overlap, in each road's own s.
    # Cross lanes going +y lie at d < 0, i.e. on the +x side of the cross reference.
    main_box = (centre_s - m_back * cross_width, centre_s + m_fwd * cross_width)
    cross_box = (cross_length / 2 - n_fwd * width, cross_length / 2 + n_back * width)
    gap = crosswalk_w + 2.0  # stop line, then the crosswalk, then the box
    phase = int(rng.integers(0, 3))
    main_light, cross_light = [(TrafficLightState.GREEN, TrafficLightState.RED),
                               (TrafficLightState.YELLOW, TrafficLightState.RED),
                               (TrafficLightState.RED, TrafficLightState.GREEN)][phase]
    step = _line_step(config, curved=False)
    main_lines, main_lanes = _cross_section(
        rng, config, 0, main, n_fwd, n_back, width, speed_limit,
        [(0.0, main_box[0] - gap), (main_box[1] + gap, length)], step, lights=(main_light, main_light))
    cross_lines, cross_lanes = _cross_section(
        rng, config, 1, cross, m_fwd, m_back, cross_width, cross_speed,
        [(0.0, cross_box[0] - gap), (cross_box[1] + gap, cross_length)], step, lights=(cross_light, cross_light))
    for lane in main_lanes + cross_lanes:
        lane.ego_direction = lane.strip == 0 and lane.direction > 0
        box = main_box if lane.strip == 0 else cross_box
        lane.stop_s = box[0] - gap if lane.direction > 0 else box[1] + gap
        lane.exit_s = box[1] + gap if lane.direction > 0 else box[0] - gap
    lines = main_lines + cross_lines
    crosswalks, crossing_paths = [], []
    for strip, box, d_right, d_left, light in ((main, main_box, -n_fwd * width, n_back * width, main_light),
                                               (cross, cross_box, -m_fwd * cross_width, m_back * cross_width,
                                                cross_light)):
        for stop_s, sign in ((box[0] - gap, +1), (box[1] + gap, -1)):
            lines.append((strip.points(np.array([stop_s, stop_s]), np.array([d_right, 0.0]) if sign > 0
                                       else np.array([0.0, d_left])), LineType.STOP_LINE))
            near, far = stop_s + sign * 1.0, stop_s + sign * (1.0 + crosswalk_w)
            ring = strip.points(np.array([near, far, far, near]), np.array([d_right, d_right, d_left, d_left]))
            crosswalks.append(ring)
            middle = (near + far) / 2
            crossing_paths.append((strip.points(middle, d_right - 1.5), strip.points(middle, d_left + 1.5), light))
    drivable = [_strip_polygon(main, main.sample_s(0.0, length, step), -n_fwd * width, n_back * width),
                _strip_polygon(cross, cross.sample_s(0.0, cross_length, step), -m_fwd * cross_width,
                               m_back * cross_width)]
    lanes = main_lanes + cross_lanes
    extra = _turn_connectors(main, main_box, n_fwd, n_back, width, m_fwd, m_back, cross_width, cross_length,
                             centre_s, speed_limit, main_light)
    # Sidewalks stop short of the crosswalks; pedestrians keep clear of parked cars at the kerb.
    before, after = (0.0, main_box[0] - gap - 1.0), (main_box[1] + gap + 1.0, length)
    sidewalks = [(0, -n_fwd * width - 3.5, before), (0, n_back * width + 3.5, before),
                 (0, -n_fwd * width - 3.5, after), (0, n_back * width + 3.5, after)]
    ego_lanes = [i for i, lane in enumerate(lanes) if lane.ego_direction]
    return RoadLayout(
        name="intersection", strips=[main, cross], traffic_lanes=lanes, lines=lines, drivable=drivable,
        crosswalks=crosswalks, ego_placements=[(i, config.road_behind_m) for i in ego_lanes],
        sidewalks=sidewalks, extra_lanes=extra, crossing_paths=crossing_paths,
        attributes={"road_type": "signalised four-way intersection", "lanes_ego_direction": n_fwd,
                    "lanes_oncoming": n_back, "cross_road_lanes": m_fwd + m_back, "lane_width_m": round(width, 2),
                    "intersection_distance_m": round(centre_s - config.road_behind_m, 1),
                    "ego_traffic_light": main_light.name.lower(), "speed_limit_mps": round(speed_limit, 2)})


def _bezier(p0, h0, p3, h3, samples: int = 16) -> np.ndarray:
    """Points (samples, 2) of a cubic Bezier from p0 heading h0 to p3 heading h3.

    Control arms of 0.55 x chord make a quarter turn close to a circular arc.
    """
    chord = float(np.linalg.norm(np.asarray(p3) - np.asarray(p0)))
    arm = 0.55 * chord
    p1 = np.asarray(p0) + arm * np.array([np.cos(h0), np.sin(h0)])
    p2 = np.asarray(p3) - arm * np.array([np.cos(h3), np.sin(h3)])
    t = np.linspace(0.0, 1.0, samples)[:, None]
    return ((1 - t) ** 3) * p0 + 3 * ((1 - t) ** 2) * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * np.asarray(p3)


def _turn_connectors(main, main_box, n_fwd, n_back, width, m_fwd, m_back, cross_width, cross_length, centre_s,
                     speed_limit, light):
    """Right- and left-turn lane connectors from the ego road into the cross road."""
    entry_x = main_box[0]
    right_start = main.points(entry_x, -(n_fwd - 0.5) * width)
    right_end = np.array([centre_s - (m_back - 0.5) * cross_width, -n_fwd * width])
    left_start = main.points(entry_x, -0.5 * width)
    left_end = np.array([centre_s + 0.5 * cross_width, n_back * width])
    turn_speed = min(speed_limit, 6.0)
    return [(_bezier(right_start, 0.0, right_end, -np.pi / 2), width, turn_speed, light),
            (_bezier(left_start, 0.0, left_end, np.pi / 2), width, turn_speed, light)]


def build_merge(rng: np.random.Generator, config: LayoutConfig) -> RoadLayout:
    """A one-way multi-lane road with an on-ramp from the right joining through an acceleration lane."""
    n_main = int(rng.integers(config.lanes_ego_direction[0], config.lanes_ego_direction[1] + 1))
    width = float(rng.uniform(*config.lane_width_m))
    length = config.road_behind_m + config.road_ahead_m
    merge_start = config.road_behind_m + float(rng.uniform(*config.merge_distance_m))
    accel_len = float(rng.uniform(*config.acceleration_lane_m))
    taper_len = 40.0
    solid_len = float(rng.uniform(10.0, 30.0))
    merge_end = merge_start + accel_len
    taper_end = merge_end + taper_len
    speed_limit = _speed_limit(rng, config, urban=False)
    main = RoadCurve.from_curvature((0.0, 0.0), 0.0, length)
    step = _line_step(config, curved=False)
    right = -n_main * width
    # Main road: left edge, dashed lane lines, right boundary that is an edge, then solid, dashed, edge again.
    lines, lanes = _cross_section(rng, config, 0, main, n_main, 0, width, speed_limit, [(0.0, length)], step,
                                  right_edge=False)
    for s_from, s_to, line_type in ((0.0, merge_start, LineType.ROAD_EDGE),
                                    (merge_start, merge_start + solid_len, LineType.SOLID),
                                    (merge_start + solid_len, taper_end, LineType.DASHED),
                                    (taper_end, length, LineType.ROAD_EDGE)):
        s_from, s_to = max(s_from, 0.0), min(s_to, length)
        if s_to - s_from > 0.5:
            lines.append((main.points(main.sample_s(s_from, s_to, step), right), line_type))
    outer = right - width
    lines.append((main.points(np.array([merge_start, merge_end]), outer), LineType.ROAD_EDGE))
    lines.append((main.points(np.array([merge_end, taper_end]), np.array([outer, right])), LineType.ROAD_EDGE))
    # The ramp runs parallel at an offset, swings in with a quintic smoothstep and meets the acceleration
    # lane tangentially; the taper into the main road is another smoothstep. Both are C2, so a vehicle's
    # lateral acceleration along the ramp never jumps.
    def smoothstep(q):
        q = np.clip(q, 0.0, 1.0)
        return 10 * q ** 3 - 15 * q ** 4 + 6 * q ** 5

    # 120 m to swing in by 4-8 m: at most about 2 m/s^2 of lateral acceleration at 25 m/s.
    ramp_len = 120.0
    ramp_offset = float(rng.uniform(4.0, 8.0))
    centre_d = right - width / 2
    x = np.arange(merge_start - ramp_len - 40.0, length + 20.0, 0.5)
    swing = smoothstep((x - (merge_start - ramp_len)) / ramp_len)
    taper = smoothstep((x - merge_end) / (taper_end + 10.0 - merge_end))
    d = centre_d - ramp_offset * (1.0 - swing) + width * taper
    ramp = RoadCurve(main.points(x, d))
    ramp_merge_s = float(np.interp(merge_start, x, ramp.s))
    ramp_arc_s = ramp.sample_s(0.0, ramp_merge_s, 5.0)
    lines.append((ramp.points(ramp_arc_s, width / 2), LineType.ROAD_EDGE))
    lines.append((ramp.points(ramp_arc_s, -width / 2), LineType.ROAD_EDGE))
    drivable = [_strip_polygon(main, main.sample_s(0.0, length, step), right, 0.0),
                np.concatenate([main.points(np.array([merge_start, taper_end]), right),
                                main.points(np.array([merge_end, merge_start]), outer)]),
                _strip_polygon(ramp, ramp_arc_s, -width / 2, width / 2)]
    ramp_lane = TrafficLane(1, 0.0, +1, width, speed_limit, TrafficLightState.UNKNOWN,
                            (0.0, ramp_merge_s + accel_len), lane_index=n_main)
    lanes.append(ramp_lane)
    ego_on_ramp = rng.random() < 0.3
    if ego_on_ramp:
        placements = [(len(lanes) - 1, ramp_merge_s - (merge_start - config.road_behind_m))]
    else:
        placements = [(i, config.road_behind_m) for i in range(n_main)]
    return RoadLayout(
        name="merge", strips=[main, ramp], traffic_lanes=lanes, lines=lines, drivable=drivable, crosswalks=[],
        ego_placements=placements, sidewalks=[],
        attributes={"road_type": "one-way road with an on-ramp merge", "lanes_ego_direction": n_main,
                    "lanes_oncoming": 0, "lane_width_m": round(width, 2),
                    "merge_distance_m": round(merge_start - config.road_behind_m, 1),
                    "ego_on_ramp": bool(ego_on_ramp), "speed_limit_mps": round(speed_limit, 2)})


BUILDERS = {
    "straight": lambda rng, config: build_open_road(rng, config, curved=False),
    "curve": lambda rng, config: build_open_road(rng, config, curved=True),
    "intersection": build_intersection,
    "merge": build_merge,
}
