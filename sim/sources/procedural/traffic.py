"""Agents for a procedural scene: who is where at t0, and what they do over the horizon.

Lane traffic (vehicles and cyclists) is placed lane by lane with safe gaps and
driven forward with the Intelligent Driver Model (IDM) along each lane, so
followers keep their distance and stop at red lights; a few vehicles change
lanes with a smooth quintic lateral profile. Histories run the t0 speed
backwards (constant speed). Pedestrians walk along sidewalks or across
crosswalks; parked cars and cones stand on the shoulder. Nothing overlaps at
t0: a separating-axis check drops any later-placed agent that would.

All arrays here are in the road frame; the generator moves them to the ego frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.sim.geometry import boxes_overlap
from drivemrp.sim.sources.procedural.config import TrafficConfig
from drivemrp.sim.sources.procedural.road_layouts import RoadLayout, TrafficLane
from drivemrp.sim.scene.model import AgentType, TrafficLightState

_STOP_FOR = (TrafficLightState.RED, TrafficLightState.YELLOW)
# Vehicle body classes: (probability weight, length range m, width range m, height m).
_CAR_BODIES = ((0.6, (4.2, 4.9), (1.75, 1.95), 1.5), (0.4, (4.7, 5.3), (1.9, 2.1), 1.8))
_TRUCK_BODY = ((8.0, 12.0), (2.4, 2.55), 3.6)


@dataclasses.dataclass
class AgentTracks:
    """Agents over all steps, road frame. Per-step arrays ``(N, T)``; per-agent ``(N,)``."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    agent_type: np.ndarray
    role: list[str]         # "lead", "vehicle", "cyclist", "parked", "static", "pedestrian", ...

    def __len__(self) -> int:
        return len(self.length)


@dataclasses.dataclass
class EgoSlot:
    """Where the ego is at t0 and how fast it goes (for keep-out zones and followers)."""

    lane: int
    s_m: float
    speed_mps: float
    length_m: float
    width_m: float
    rear_axle_to_center_m: float
    box_road_frame: np.ndarray   # (5,) x, y, heading, length, width of the ego footprint at t0


def _body_cdf() -> np.ndarray:
    """The car bodies' cumulative shares, computed as ``Generator.choice(p=...)`` computes them: a draw of one
    uniform against it picks the body ``choice`` would (the same stream, at a tenth of its per-call cost)."""
    weights = np.array([body[0] for body in _CAR_BODIES])
    cdf = (weights / weights.sum()).cumsum()
    cdf /= cdf[-1]
    return cdf


_BODY_CDF = _body_cdf()


def _sample_vehicle(rng, config: TrafficConfig) -> tuple[float, float, float]:
    if rng.random() < config.truck_probability:
        length_range, width_range, height = _TRUCK_BODY
    else:
        _, length_range, width_range, height = _CAR_BODIES[int(_BODY_CDF.searchsorted(rng.random(), side="right"))]
    return float(rng.uniform(*length_range)), float(rng.uniform(*width_range)), height


@dataclasses.dataclass
class _LaneAgent:
    lane: int
    u: float              # progress along the lane direction: direction * s, centre of the box
    speed: float
    desired_speed: float
    length: float
    width: float
    height: float
    agent_type: AgentType
    lateral_offset: float = 0.0
    role: str = "vehicle"


def _place_lane_traffic(rng, layout: RoadLayout, config: TrafficConfig, ego: EgoSlot) -> list[_LaneAgent]:
    agents: list[_LaneAgent] = []
    ego_lane = layout.traffic_lanes[ego.lane]
    ego_u = ego.s_m + ego.rear_axle_to_center_m  # box centre progress (ego lanes drive +s)
    for lane_index, lane in enumerate(layout.traffic_lanes):
        u_lo, u_hi = sorted((lane.direction * lane.s_range[0], lane.direction * lane.s_range[1]))
        lane_speed = lane.speed_limit_mps * float(rng.uniform(*config.desired_speed_factor))
        density = float(rng.uniform(*config.vehicles_per_100m_per_lane)) / 100.0
        if density <= 0:
            continue
        blocked = _blocked_ranges(lane)
        u = u_lo + float(rng.exponential(1.0 / density))
        while u < u_hi:
            length, width, height = _sample_vehicle(rng, config)
            desired = lane_speed * float(rng.uniform(0.9, 1.05))
            centre = u + length / 2
            gap = max(config.min_gap_m, desired * float(rng.uniform(*config.time_headway_s)))
            keep = not any(lo - length / 2 < centre < hi + length / 2 for lo, hi in blocked)
            if lane_index == ego.lane:
                clearance_front = config.min_gap_m + 0.8 * ego.speed_mps
                if -(ego.length_m / 2 + config.min_gap_m + length / 2) < centre - ego_u \
                        < ego.length_m / 2 + clearance_front + length / 2:
                    keep = False
            if keep:
                agents.append(_LaneAgent(lane_index, centre, desired * float(rng.uniform(0.85, 1.0)), desired,
                                         length, width, height, AgentType.VEHICLE))
            u += length + gap + float(rng.exponential(1.0 / density))
    _maybe_add_lead(rng, agents, ego, ego_lane, ego_u, config)
    if rng.random() < config.cyclist_probability:
        _add_cyclist(rng, agents, layout, ego, ego_u)
    return agents


def _blocked_ranges(lane: TrafficLane) -> list[tuple[float, float]]:
    """Progress ranges where no vehicle stands at t0: the box of an intersection the lane may not enter."""
    if lane.stop_s is None or lane.light not in _STOP_FOR:
        return []
    lo, hi = sorted((lane.direction * lane.stop_s, lane.direction * lane.exit_s))
    return [(lo, hi)]


def _maybe_add_lead(rng, agents, ego: EgoSlot, lane: TrafficLane, ego_u: float, config: TrafficConfig) -> None:
    ahead = [a for a in agents if a.lane == ego.lane and 0 < a.u - ego_u < 60.0]
    slow = rng.random() < config.slow_lead_probability
    if ahead:
        lead = min(ahead, key=lambda a: a.u)
        lead.role = "lead"
        if slow and lead.agent_type == AgentType.VEHICLE:   # the nearest vehicle ahead is slowing or queuing
            lead.speed = min(lead.speed, ego.speed_mps * float(rng.uniform(0.0, 0.45)))
            lead.desired_speed = lead.speed
        return
    if rng.random() >= config.lead_vehicle_probability:
        return
    length, width, height = _sample_vehicle(rng, config)
    clearance = config.min_gap_m + 0.8 * ego.speed_mps
    centre = ego_u + ego.length_m / 2 + clearance + length / 2 + float(rng.uniform(0.0, 40.0))
    if any(lo - length / 2 < centre < hi + length / 2 for lo, hi in _blocked_ranges(lane)):
        return
    if slow:
        # A slow or stopped lead (a queue, a turning or delivery vehicle): the ego closes on it while keeping its
        # lane and its speed, the rear-end collision that needs no harsh acceleration.
        speed = ego.speed_mps * float(rng.uniform(0.0, 0.45))
        desired = speed
    else:
        speed = max(0.0, ego.speed_mps * float(rng.uniform(0.6, 1.1)))
        desired = max(speed, lane.speed_limit_mps * float(rng.uniform(0.6, 1.0)))
    agents.append(_LaneAgent(ego.lane, centre, speed, desired, length, width, height, AgentType.VEHICLE,
                             role="lead"))


def _add_cyclist(rng, agents, layout: RoadLayout, ego: EgoSlot, ego_u: float) -> None:
    same_strip = [i for i, lane in enumerate(layout.traffic_lanes)
                  if lane.strip == layout.traffic_lanes[ego.lane].strip and lane.direction > 0]
    rightmost = min(same_strip, key=lambda i: layout.traffic_lanes[i].d_m)
    lane = layout.traffic_lanes[rightmost]
    speed = float(rng.uniform(3.0, 7.0))
    centre = ego_u + float(rng.uniform(-30.0, 60.0))
    offset = -(lane.width_m / 2 - 0.6)   # hug the right side of the lane
    agents.append(_LaneAgent(rightmost, centre, speed, speed, 1.8, 0.6, 1.7, AgentType.BICYCLE,
                             lateral_offset=offset, role="cyclist"))


def _cap_speeds_for_stopping(agents: list[_LaneAgent], layout: RoadLayout, config: TrafficConfig) -> None:
    """Slow followers that could not stop behind their leader (or a red stop line) with comfortable braking."""
    decel = config.idm_comfort_decel_mps2
    by_lane: dict[int, list[_LaneAgent]] = {}
    for agent in agents:
        by_lane.setdefault(agent.lane, []).append(agent)
    for lane_index, members in by_lane.items():
        lane = layout.traffic_lanes[lane_index]
        members.sort(key=lambda a: a.u, reverse=True)
        obstacle_u, obstacle_speed = np.inf, 0.0
        stop_u = lane.direction * lane.stop_s if (lane.stop_s is not None and lane.light in _STOP_FOR) else None
        for agent in members:
            front = agent.u + agent.length / 2
            target_u, target_speed = obstacle_u, obstacle_speed
            if stop_u is not None and front <= stop_u and stop_u < target_u:
                target_u, target_speed = stop_u, 0.0
            if np.isfinite(target_u):
                room = max(target_u - front - config.min_gap_m, 0.0)
                agent.speed = min(agent.speed, float(np.sqrt(target_speed ** 2 + 2 * decel * room)))
            obstacle_u, obstacle_speed = agent.u - agent.length / 2, agent.speed


def _simulate_idm(agents: list[_LaneAgent], layout: RoadLayout, ego: EgoSlot, config: TrafficConfig,
                  future_steps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """IDM along each lane. Returns progress ``u (N, F)`` and speed ``(N, F)`` for the future steps."""
    n = len(agents)
    u = np.array([a.u for a in agents])
    v = np.array([a.speed for a in agents])
    v0 = np.maximum(np.array([a.desired_speed for a in agents]), 0.5)
    half_len = np.array([a.length / 2 for a in agents])
    lanes = np.array([a.lane for a in agents])
    # Leaders fixed at t0: the nearest agent ahead in the same lane; -1 = none, -2 = the ego.
    leader = np.full(n, -1)
    ego_u = ego.s_m + ego.rear_axle_to_center_m
    for i in range(n):
        ahead = np.flatnonzero((lanes == lanes[i]) & (u > u[i]))
        if len(ahead):
            leader[i] = ahead[np.argmin(u[ahead])]
        if lanes[i] == ego.lane and u[i] < ego_u and (leader[i] < 0 or u[leader[i]] > ego_u):
            leader[i] = -2
    stop_u = np.full(n, np.inf)
    for i, agent in enumerate(agents):
        lane = layout.traffic_lanes[agent.lane]
        if lane.stop_s is not None and lane.light in _STOP_FOR:
            line = lane.direction * lane.stop_s
            if u[i] + half_len[i] <= line:
                stop_u[i] = line
    a_max, b = config.idm_max_accel_mps2, config.idm_comfort_decel_mps2
    headway = np.mean(config.time_headway_s)
    s0 = config.min_gap_m
    u_out, v_out = np.empty((n, future_steps)), np.empty((n, future_steps))
    ego_front_u, ego_speed = ego_u - ego.length_m / 2, ego.speed_mps
    has_leader = leader >= 0
    safe_leader = np.where(has_leader, leader, 0)
    is_ego = leader == -2
    # Loop invariants hoisted (the same arithmetic, so the same bits): this loop is a sixth of a scene's time.
    leader_half_len = half_len[safe_leader]
    no_leader_rear = np.where(has_leader, 0.0, np.inf)
    braking_scale = 2 * np.sqrt(a_max * b)
    for step in range(future_steps):
        lead_rear = np.where(is_ego, ego_front_u + ego_speed * step * dt,
                             np.where(has_leader, u[safe_leader] - leader_half_len, no_leader_rear))
        lead_speed = np.where(is_ego, ego_speed, np.where(has_leader, v[safe_leader], 0.0))
        use_stop = stop_u < lead_rear
        lead_rear = np.where(use_stop, stop_u, lead_rear)
        lead_speed = np.where(use_stop, 0.0, lead_speed)
        gap = np.maximum(lead_rear - (u + half_len), 0.1)
        desired_gap = s0 + np.maximum(0.0, v * headway + v * (v - lead_speed) / braking_scale)
        interaction = np.where(np.isfinite(lead_rear), (desired_gap / gap) ** 2, 0.0)
        accel = np.minimum(np.maximum(a_max * (1 - (v / v0) ** 4 - interaction), -8.0), a_max)   # np.clip's values
        v_new = np.maximum(v + accel * dt, 0.0)
        u = u + 0.5 * (v + v_new) * dt
        v = v_new
        u_out[:, step], v_out[:, step] = u, v
    return u_out, v_out


def _quintic_blend(fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 0 -> 1 with zero velocity and acceleration at both ends; returns value and d/dfraction."""
    f = np.clip(fraction, 0.0, 1.0)
    value = 10 * f ** 3 - 15 * f ** 4 + 6 * f ** 5
    rate = np.where((fraction > 0) & (fraction < 1), 30 * f ** 2 - 60 * f ** 3 + 30 * f ** 4, 0.0)
    return value, rate


def _lane_tracks(agents: list[_LaneAgent], layout: RoadLayout, ego: EgoSlot, config: TrafficConfig,
                 rng, time_s: np.ndarray, current: int, lane_changes: bool) -> dict[str, np.ndarray]:
    """Road-frame tracks ``(N, T)`` of lane agents: IDM future, constant-speed history, optional lane changes."""
    n, steps = len(agents), len(time_s)
    dt = float(time_s[1] - time_s[0])
    u_future, v_future = _simulate_idm(agents, layout, ego, config, steps - current - 1, dt)
    u0 = np.array([a.u for a in agents])
    v0 = np.array([a.speed for a in agents])
    history_t = time_s[: current + 1]
    u = np.concatenate([u0[:, None] + v0[:, None] * history_t[None, :], u_future], axis=1)
    speed = np.concatenate([np.repeat(v0[:, None], current + 1, axis=1), v_future], axis=1)
    lateral = np.array([a.lateral_offset for a in agents])[:, None].repeat(steps, axis=1)
    lateral_rate = np.zeros((n, steps))
    changing = np.zeros(n, dtype=bool)
    if lane_changes:
        for i, agent in enumerate(agents):
            if agent.agent_type != AgentType.VEHICLE or rng.random() >= config.lane_change_probability:
                continue
            lane = layout.traffic_lanes[agent.lane]
            neighbours = [other for other in layout.traffic_lanes
                          if other.strip == lane.strip and other.direction == lane.direction
                          and abs(abs(other.d_m - lane.d_m) - lane.width_m) < 0.05]
            if not neighbours or lane.stop_s is not None:
                continue
            target = neighbours[int(rng.integers(len(neighbours)))]
            start = float(rng.uniform(0.0, 1.5))
            duration = float(rng.uniform(*config.lane_change_duration_s))
            blend, blend_rate = _quintic_blend((time_s - start) / duration)
            delta = (target.d_m - lane.d_m) * lane.direction  # in the lane's own left-positive sense
            lateral[i] += delta * blend
            lateral_rate[i] = delta * blend_rate / duration
            changing[i] = True
    return {"u": u, "speed": speed, "lateral": lateral, "lateral_rate": lateral_rate, "changing": changing}


def _to_road_frame(layout: RoadLayout, lane_ids: np.ndarray, u, speed, lateral, lateral_rate):
    """Lane coordinates -> road-frame x, y, heading, vx, vy, each ``(N, T)``."""
    x, y, heading = (np.empty_like(u) for _ in range(3))
    speed = np.array(speed, dtype=np.float64)
    for lane_index in np.unique(lane_ids):
        rows = lane_ids == lane_index
        lane = layout.traffic_lanes[lane_index]
        strip = layout.strips[lane.strip]
        s = lane.direction * u[rows]
        d = lane.d_m + lane.direction * lateral[rows]
        x[rows], y[rows], heading[rows] = strip.pose(s, d)
        # Progress is measured on the reference line; an offset lane is longer (or shorter) by 1 - kappa d.
        speed[rows] *= 1.0 - strip.curvature_at(s) * d
        if lane.direction < 0:
            heading[rows] += np.pi
    # Velocity: speed along the lane plus the lateral rate across it.
    vx = speed * np.cos(heading) - lateral_rate * np.sin(heading)
    vy = speed * np.sin(heading) + lateral_rate * np.cos(heading)
    heading = heading + np.arctan2(lateral_rate, np.maximum(speed, 0.5))
    return x, y, heading, vx, vy


def _pedestrians(rng, layout: RoadLayout, config: TrafficConfig, time_s: np.ndarray, ego: EgoSlot):
    """Pedestrians: crossing at crosswalks (when the road they cross has red), on sidewalks, or jaywalking."""
    count = int(rng.integers(config.pedestrians[0], config.pedestrians[1] + 1))
    speed_limit = layout.traffic_lanes[ego.lane].speed_limit_mps
    if not layout.crossing_paths and (not layout.sidewalks or speed_limit > 22.0):
        count = 0
    tracks = []
    for _ in range(count):
        speed = float(rng.uniform(1.0, 1.6)) * (rng.random() > 0.2)
        if layout.crossing_paths and rng.random() < 0.6:
            start, end, light = layout.crossing_paths[int(rng.integers(len(layout.crossing_paths)))]
            if rng.random() < 0.5:
                start, end = end, start
            direction = (end - start) / np.linalg.norm(end - start)
            if light == TrafficLightState.RED:
                origin = start + direction * float(rng.uniform(0.0, np.linalg.norm(end - start)))
            else:  # waiting at the kerb for the walk signal
                origin, speed = start - direction * float(rng.uniform(0.3, 1.5)), 0.0
            heading = float(np.arctan2(direction[1], direction[0]))
            tracks.append(_straight_walk(origin, heading, speed, time_s, "pedestrian_crossing"))
        elif layout.sidewalks:
            strip_index, d, (s_lo, s_hi) = layout.sidewalks[int(rng.integers(len(layout.sidewalks)))]
            strip = layout.strips[strip_index]
            s0 = float(rng.uniform(s_lo, s_hi))
            x0, y0, h0 = strip.pose(s0, d + float(rng.uniform(-0.6, 0.6)))
            heading = float(h0) + (np.pi if rng.random() < 0.5 else 0.0)
            tracks.append(_straight_walk(np.array([x0, y0]), heading, speed, time_s, "pedestrian_sidewalk"))
    if layout.sidewalks and not layout.crossing_paths and speed_limit <= 22.0 \
            and rng.random() < config.jaywalker_probability:
        strip_index, d, _ = layout.sidewalks[0]
        strip = layout.strips[strip_index]
        s0 = ego.s_m + float(rng.uniform(15.0, 60.0))
        x0, y0, h0 = strip.pose(s0, d + 3.5 + float(rng.uniform(0.3, 1.5)))  # just inside the road edge
        tracks.append(_straight_walk(np.array([x0, y0]), float(h0) + np.pi / 2 * np.sign(-d),
                                     float(rng.uniform(1.0, 1.5)), time_s, "jaywalker"))
    return tracks


def _straight_walk(origin, heading: float, speed: float, time_s: np.ndarray, role: str) -> dict:
    return {"x": origin[0] + speed * np.cos(heading) * time_s, "y": origin[1] + speed * np.sin(heading) * time_s,
            "heading": np.full_like(time_s, heading), "vx": np.full_like(time_s, speed * np.cos(heading)),
            "vy": np.full_like(time_s, speed * np.sin(heading)), "length": 0.5, "width": 0.6, "height": 1.75,
            "agent_type": AgentType.PEDESTRIAN, "role": role}


def _roadside(rng, layout: RoadLayout, config: TrafficConfig, time_s: np.ndarray, ego: EgoSlot):
    """Parked vehicles and cones/barriers on the right shoulder of the ego's road."""
    lane = layout.traffic_lanes[ego.lane]
    if layout.name == "merge" or lane.speed_limit_mps > 22.0:
        return []
    strip = layout.strips[lane.strip]
    edge_d = min(l.d_m - l.width_m / 2 for l in layout.traffic_lanes if l.strip == lane.strip and l.direction > 0)
    # The kerb exists where the right sidewalk does (never across a side road or a crosswalk).
    kerbs = [(lo + 6.0, hi - 6.0) for strip_index, d, (lo, hi) in layout.sidewalks
             if strip_index == lane.strip and d < 0 and hi - lo > 12.0]
    if not kerbs:
        return []

    def kerb_s(offset_lo: float, offset_hi: float, length: float) -> float | None:
        s0 = ego.s_m + float(rng.uniform(offset_lo, offset_hi))
        return s0 if any(lo + length / 2 <= s0 <= hi - length / 2 for lo, hi in kerbs) else None

    tracks = []
    for _ in range(int(rng.integers(config.parked_vehicles[0], config.parked_vehicles[1] + 1))):
        length, width, height = _sample_vehicle(rng, config)
        s0 = kerb_s(-30.0, 80.0, length)
        if s0 is None:
            continue
        x0, y0, h0 = strip.pose(s0, edge_d - width / 2 - 0.2)
        tracks.append(_standing(x0, y0, h0, length, width, height, AgentType.VEHICLE, time_s, "parked"))
    if rng.random() < config.static_object_probability:
        count = int(rng.integers(3, 6))
        s_first = kerb_s(10.0, 60.0, 3.0 * count)
        barrier = rng.random() < 0.3
        for k in range(count if s_first is not None else 0):
            x0, y0, h0 = strip.pose(s_first + 3.0 * k, edge_d - 0.6)
            size = (1.5, 0.4, 1.0) if barrier else (0.4, 0.4, 0.7)
            tracks.append(_standing(x0, y0, h0, *size, AgentType.STATIC_OBJECT, time_s, "static"))
    return tracks


def _standing(x0, y0, heading, length, width, height, agent_type, time_s, role) -> dict:
    return {"x": np.full_like(time_s, x0), "y": np.full_like(time_s, y0), "heading": np.full_like(time_s, heading),
            "vx": np.zeros_like(time_s), "vy": np.zeros_like(time_s), "length": length, "width": width,
            "height": height, "agent_type": agent_type, "role": role}


def generate_agents(rng, layout: RoadLayout, config: TrafficConfig, ego: EgoSlot, time_s: np.ndarray,
                    current: int, max_agents: int) -> AgentTracks:
    """All agents of a scene: no two overlap at any step, none overlaps the ego at t0; nearest kept first."""
    lane_agents = _place_lane_traffic(rng, layout, config, ego)
    _cap_speeds_for_stopping(lane_agents, layout, config)
    parts: list[dict] = []
    changing = np.zeros(0, dtype=bool)
    if lane_agents:
        lane_ids = np.array([a.lane for a in lane_agents])
        motion = _lane_tracks(lane_agents, layout, ego, config, rng, time_s, current, lane_changes=True)
        x, y, heading, vx, vy = _to_road_frame(layout, lane_ids, motion["u"], motion["speed"],
                                               motion["lateral"], motion["lateral_rate"])
        changing = motion["changing"]
        for i, agent in enumerate(lane_agents):
            parts.append({"x": x[i], "y": y[i], "heading": heading[i], "vx": vx[i], "vy": vy[i],
                          "length": agent.length, "width": agent.width, "height": agent.height,
                          "agent_type": agent.agent_type, "role": agent.role,
                          "lane_change": (lane_ids[i], motion, i) if changing[i] else None})
    parts += _pedestrians(rng, layout, config, time_s, ego)
    parts += _roadside(rng, layout, config, time_s, ego)
    if not parts:
        return _stack([], len(time_s))
    tracks = _stack(parts, len(time_s))
    keep = _non_overlapping_at(tracks, current, ego.box_road_frame)
    # Nearest to the ego first, so the budget keeps what matters.
    ego_xy = ego.box_road_frame[:2]
    distance = np.hypot(tracks.x[:, current] - ego_xy[0], tracks.y[:, current] - ego_xy[1])
    order = [i for i in np.argsort(distance, kind="stable") if keep[i]][:max_agents]
    order = np.array(sorted(order), dtype=int)
    tracks = _select(tracks, order)
    parts = [parts[i] for i in order]
    return _select(tracks, _resolve_track_conflicts(tracks, parts, layout))


def _stack(parts: list[dict], steps: int) -> AgentTracks:
    def per_step(key):
        return np.stack([p[key] for p in parts]) if parts else np.zeros((0, steps))

    def per_agent(key, dtype=np.float64):
        return np.array([p[key] for p in parts], dtype=dtype)

    return AgentTracks(x=per_step("x"), y=per_step("y"), heading=per_step("heading"), vx=per_step("vx"),
                       vy=per_step("vy"), length=per_agent("length"), width=per_agent("width"),
                       height=per_agent("height"), agent_type=per_agent("agent_type", np.int32),
                       role=[p["role"] for p in parts])


def _select(tracks: AgentTracks, rows: np.ndarray) -> AgentTracks:
    return AgentTracks(**{field.name: (getattr(tracks, field.name)[rows] if field.name != "role"
                                       else [tracks.role[i] for i in rows])
                          for field in dataclasses.fields(AgentTracks)})


def _boxes_at(tracks: AgentTracks, step) -> np.ndarray:
    return np.stack([tracks.x[:, step], tracks.y[:, step], tracks.heading[:, step], tracks.length, tracks.width],
                    axis=-1)


def _non_overlapping_at(tracks: AgentTracks, step: int, ego_box: np.ndarray, margin_m: float = 0.1) -> np.ndarray:
    """Greedy in placement order: keep an agent if it overlaps neither the ego nor an earlier kept agent."""
    boxes = _boxes_at(tracks, step)
    with_ego = np.concatenate([ego_box[None], boxes])
    # Shape: (N + 1, N + 1) pairwise overlaps.
    overlap = boxes_overlap(with_ego[:, None, :], with_ego[None, :, :], margin_m=margin_m)
    kept = np.zeros(len(with_ego), dtype=bool)
    kept[0] = True
    for i in range(1, len(with_ego)):
        kept[i] = not (overlap[i] & kept).any()
    return kept[1:]


# Who gives way when two tracks collide: the lower value is dropped first.
_KEEP_PRIORITY = {"pedestrian_sidewalk": 0, "pedestrian_crossing": 0, "jaywalker": 0, "static": 1, "cyclist": 2,
                  "parked": 3, "vehicle": 4, "lead": 5}


def _track_overlaps(tracks: AgentTracks, margin_m: float = 0.1) -> list[tuple[int, int]]:
    """Pairs of agents whose boxes overlap at some step, history or future (centre-distance pre-filter, then SAT)."""
    x, y = tracks.x, tracks.y
    reach = np.hypot(tracks.length, tracks.width) / 2 + margin_m
    # Shape: (N, N, T) centre distances against the sum of the bounding radii.
    close = np.hypot(x[:, None] - x[None], y[:, None] - y[None]) < (reach[:, None] + reach[None])[..., None]
    close &= np.triu(np.ones((len(tracks), len(tracks)), dtype=bool), k=1)[..., None]
    # Every close (i, j, step) in one exact test, then per pair: any step overlapping.
    i, j, step = np.nonzero(close)
    if len(i) == 0:
        return []
    box_i = np.stack([x[i, step], y[i, step], tracks.heading[i, step], tracks.length[i], tracks.width[i]], -1)
    box_j = np.stack([x[j, step], y[j, step], tracks.heading[j, step], tracks.length[j], tracks.width[j]], -1)
    hit = boxes_overlap(box_i, box_j, margin_m=margin_m)
    pair_index = i * len(tracks) + j
    overlapping = np.unique(pair_index[hit])   # ascending: the order the pairs were found in before
    return [(int(k // len(tracks)), int(k % len(tracks))) for k in overlapping]


def _resolve_track_conflicts(tracks: AgentTracks, parts: list[dict], layout: RoadLayout) -> np.ndarray:
    """Make tracks collision-free: undo a lane change that causes a conflict, else drop the agent that
    gives way. Returns the rows to keep."""
    keep = np.ones(len(tracks), dtype=bool)
    for _ in range(len(tracks)):
        rows = np.flatnonzero(keep)
        pairs = _track_overlaps(_select(tracks, rows))
        if not pairs:
            break
        i, j = (int(rows[k]) for k in pairs[0])
        changer = next((k for k in (i, j) if parts[k].get("lane_change") is not None), None)
        if changer is not None:
            _keep_lane(tracks, parts, layout, changer)
            continue
        loser = min((i, j), key=lambda k: (_KEEP_PRIORITY.get(tracks.role[k], 0), -k))
        keep[loser] = False
    return np.flatnonzero(keep)


def _keep_lane(tracks: AgentTracks, parts: list[dict], layout: RoadLayout, row: int) -> None:
    """Replace agent ``row``'s lane change by lane keeping (same longitudinal motion)."""
    lane_id, motion, source_row = parts[row]["lane_change"]
    parts[row] = {**parts[row], "lane_change": None}
    lateral = np.zeros_like(motion["lateral"][source_row])  # lane changers are vehicles: centred
    x, y, heading, vx, vy = _to_road_frame(layout, np.array([lane_id]), motion["u"][source_row][None],
                                           motion["speed"][source_row][None], lateral[None], lateral[None])
    tracks.x[row], tracks.y[row], tracks.heading[row] = x[0], y[0], heading[0]
    tracks.vx[row], tracks.vy[row] = vx[0], vy[0]
