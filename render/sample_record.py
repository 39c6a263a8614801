"""One synthesized sample as the JSON record of ``trajectory.json``, and the scene facts captions use.

A record holds the primary ``label``, every rule's flag (``labels``), the
``reasons`` in words, the rule values, the kinematic features, the trajectory
(waypoints in the ego frame at t0, t, v, a, jerk, curvature, heading), the
scene meta and the camera. Everything is plain JSON (floats rounded to what
the data supports), so a record is the same bytes on every run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from drivemrp.risk_labels import LABEL_NAMES, RiskLabel
from drivemrp.sim.rules.collision_class import COLLISION_CLASS_NAMES, CollisionClass
from drivemrp.sim.scene.model import AgentType, LineType, Scene, SceneMeta, TrafficLightState
from drivemrp.sim.synthesis.sample_values import SynthSample

AGENT_WORDS = {AgentType.VEHICLE: "vehicle", AgentType.PEDESTRIAN: "pedestrian", AgentType.BICYCLE: "cyclist",
               AgentType.STATIC_OBJECT: "static object", AgentType.UNSET: "object"}
LINE_WORDS = {LineType.SOLID: "solid lane line", LineType.DOUBLE_SOLID: "double solid line",
              LineType.ROAD_EDGE: "road edge", LineType.DASHED: "dashed lane line", LineType.VIRTUAL: "virtual line",
              LineType.STOP_LINE: "stop line"}


def _round(value, digits: int = 3):
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    value = float(value)
    return round(value, digits) if np.isfinite(value) else None


def _rounded_list(values, digits: int = 3) -> list:
    """``_round`` over an array ``(T,)`` (the same values; one ``tolist`` instead of a numpy scalar each)."""
    return [round(v, digits) if math.isfinite(v) else None for v in np.asarray(values, np.float64).tolist()]


def _agent(scene: Scene, index: int) -> dict | None:
    """An agent as the pictures show it at t0; one that appears only later (not drawn, no t0 state) says so
    instead of reporting a made-up position of (0, 0) at 0 m/s."""
    if index < 0:
        return None
    agents, now = scene.agents, scene.current_index
    known = {"track_id": int(agents.track_id[index]), "type": AGENT_WORDS[AgentType(int(agents.agent_type[index]))]}
    if not bool(np.asarray(agents.valid)[index, now]):
        return {**known, "visible_at_t0": False, "x_m": None, "y_m": None, "speed_mps": None}
    return {**known, "visible_at_t0": True, "x_m": _round(agents.x_m[index, now], 2),
            "y_m": _round(agents.y_m[index, now], 2),
            "speed_mps": _round(np.hypot(agents.vx_mps[index, now], agents.vy_mps[index, now]), 2)}


def event_time_s(rule: str, step: int, future_time_s: np.ndarray) -> float | None:
    """The time after t0 of a rule's first event, from its step index. The indices differ by rule: collision
    and drivable-area steps index the future poses (0 = the first pose after t0); a line crossing's step
    indexes t0 and the future poses together (the pose where the crossing ends, >= 1)."""
    step = int(step)
    if step < 0:
        return None
    index = step - 1 if rule == "line" else step
    return _round(float(future_time_s[index]), 2)


def _reasons(sample: SynthSample, future_time_s: np.ndarray, rules) -> list[str]:
    reasons = []
    collision, line, drivable, longitudinal = sample.collision, sample.line, sample.drivable, sample.longitudinal
    if collision.collision:
        first_s = event_time_s("collision", collision.first_collision_step, future_time_s)
        contact = COLLISION_CLASS_NAMES[CollisionClass(collision.collision_class)].replace("_", " ")
        reasons.append(f"collision: footprint within {rules.collision_margin_m} m of agent "
                       f"{collision.collision_track_id} at t={first_s:.1f} s ({contact} contact)")
    if line.crossed:
        first_s = event_time_s("line", line.first_cross_step, future_time_s)
        reasons.append(f"illegal_lane_change: crosses a {LINE_WORDS[LineType(line.crossed_line_type)]} "
                       f"at t={first_s:.1f} s")
    if drivable.departed:
        first_s = event_time_s("drivable", drivable.first_departure_step, future_time_s)
        reasons.append(f"illegal_lane_change: leaves the drivable area at t={first_s:.1f} s "
                       f"(up to {drivable.max_departure_m:.2f} m out)")
    if longitudinal.abnormal_deceleration:
        reasons.append(f"abnormal_deceleration: below {rules.min_longitudinal_accel_mps2} m/s2 for "
                       f"{longitudinal.decel_over_s:.1f} s (peak {longitudinal.peak_decel_mps2:.2f})")
    if longitudinal.abnormal_acceleration:
        reasons.append(f"abnormal_acceleration: above {rules.max_longitudinal_accel_mps2} m/s2 for "
                       f"{longitudinal.accel_over_s:.1f} s (peak {longitudinal.peak_accel_mps2:.2f})")
    return reasons


def _rounded_values(values) -> dict:
    return {f.name: _round(getattr(values, f.name)) for f in dataclasses.fields(values)}


def sample_record(sample_id: str, sample: SynthSample, scene: Scene, meta: SceneMeta, future_time_s: np.ndarray,
                  rules, *, front_view: str | None, donor=None, label_at_constant_velocity: int | None = None) -> dict:
    """The ``trajectory.json`` record of one sample (see the module docstring). ``donor``: where a transplanted
    twin's path was drawn (:class:`drivemrp.sim.synthesis.transplants.Donor`), None for a path drawn here.
    ``label_at_constant_velocity``: the path's label with every road user kept at its t0 velocity
    (:mod:`drivemrp.sim.scoring.foresight`; what a picture of t0 can foresee), None where not computed."""
    flags = {LABEL_NAMES[label]: bool(sample.flags[label]) for label in RiskLabel}
    rule_values = {group: _rounded_values(getattr(sample, group))
                   for group in ("collision", "longitudinal", "line", "drivable", "feasibility")}
    crossed = sample.line.crossed_line_type
    rule_values["line"]["crossed_line"] = LINE_WORDS[LineType(crossed)] if crossed >= 0 else None
    rule_values["collision"]["closest_agent"] = _agent(scene, sample.collision.closest_agent)
    rule_values["collision"]["collision_agent"] = _agent(scene, sample.collision.collision_agent)
    rule_values["collision"]["contact_class"] = (COLLISION_CLASS_NAMES[CollisionClass(sample.collision.collision_class)]
                                                 if sample.collision.any_contact else None)
    rule_values["collision"]["closest_time_s"] = event_time_s("collision", sample.collision.closest_step,
                                                               future_time_s)
    rule_values["collision"]["first_collision_time_s"] = event_time_s(
        "collision", sample.collision.first_collision_step, future_time_s)
    rule_values["line"]["first_cross_time_s"] = event_time_s("line", sample.line.first_cross_step, future_time_s)
    rule_values["drivable"]["first_departure_time_s"] = event_time_s(
        "drivable", sample.drivable.first_departure_step, future_time_s)
    path = sample.trajectory
    trajectory = {"t_s": _rounded_list(future_time_s, 2),
                  "waypoints_m": [list(xy) for xy in zip(_rounded_list(path.x_m), _rounded_list(path.y_m))],
                  "heading_rad": _rounded_list(path.heading_rad, 4),
                  "speed_mps": _rounded_list(path.speed_mps),
                  "accel_lon_mps2": _rounded_list(path.accel_lon_mps2),
                  "accel_lat_mps2": _rounded_list(path.accel_lat_mps2),
                  "jerk_lon_mps3": _rounded_list(path.jerk_lon_mps3),
                  "curvature_per_m": _rounded_list(path.curvature_per_m, 5)}
    camera = None
    if bool(np.asarray(scene.camera.present)):
        camera = {"intrinsics": np.asarray(scene.camera.intrinsics, np.float64).round(4).tolist(),
                  "distortion": np.asarray(scene.camera.distortion, np.float64).round(6).tolist(),
                  "camera_from_ego": np.asarray(scene.camera.camera_from_ego, np.float64).round(6).tolist(),
                  "image_size_px": np.asarray(scene.camera.image_size_px).tolist(),
                  "frame": "OpenCV camera (x right, y down, z forward); ego frame at t0 (x forward, y left)"}
    return {"id": sample_id, "label": LABEL_NAMES[RiskLabel(sample.label)], "labels": flags,
            "reasons": _reasons(sample, future_time_s, rules), "intent": LABEL_NAMES[RiskLabel(sample.intent)],
            "logged_future": sample.logged_future,
            "label_at_constant_velocity": (None if label_at_constant_velocity is None
                                           else LABEL_NAMES[RiskLabel(label_at_constant_velocity)]),
            "transplanted_from": None if donor is None else {
                "scene_id": donor.scene_id, "candidate_index": donor.candidate_index,
                "label": LABEL_NAMES[RiskLabel(donor.label)]},
            "rules": rule_values,
            "features": dict(sorted(_rounded_values(sample.feature).items())),
            "trajectory": trajectory, "frame": "ego frame at t0: x forward, y left, metres; rear axle origin",
            "ego": {"length_m": _round(scene.ego.length_m, 2), "width_m": _round(scene.ego.width_m, 2),
                    "rear_axle_to_center_m": _round(scene.ego.rear_axle_to_center_m, 2)},
            "scene": meta.to_json(), "camera": camera, "front_view": front_view}


COUNT_RADIUS_M = 50.0  # the captions count road users within this distance of the ego


def scene_facts(scene: Scene, meta: SceneMeta) -> dict:
    """What a caption says about the scene: road, lanes, traffic, the lead vehicle, pedestrians, the light."""
    attributes = meta.attributes or {}
    agents, now = scene.agents, scene.current_index
    present = np.asarray(agents.valid)[:, now]
    x, y = np.asarray(agents.x_m)[:, now], np.asarray(agents.y_m)[:, now]
    types = np.asarray(agents.agent_type)
    near = present & (np.hypot(x, y) < COUNT_RADIUS_M)
    counts = {AGENT_WORDS[t]: int((near & (types == t)).sum()) for t in AgentType if t != AgentType.UNSET}
    speed = np.hypot(np.asarray(agents.vx_mps)[:, now], np.asarray(agents.vy_mps)[:, now])
    half_lane = float(attributes.get("lane_width_m") or 3.5) / 2
    ahead = present & (types == AgentType.VEHICLE) & (x > 0) & (np.abs(y) < half_lane) & (x < 80)
    lead = None
    if ahead.any():
        i = int(np.flatnonzero(ahead)[np.argmin(x[ahead])])
        lead = {"track_id": int(agents.track_id[i]), "gap_m": round(float(x[i] - agents.length_m[i] / 2), 1),
                "speed_mps": round(float(speed[i]), 1)}
    pedestrians = present & (types == AgentType.PEDESTRIAN) & (np.hypot(x, y) < 40)
    closest_pedestrian = None
    if pedestrians.any():
        i = int(np.flatnonzero(pedestrians)[np.argmin(np.hypot(x, y)[pedestrians])])
        closest_pedestrian = {"track_id": int(agents.track_id[i]), "distance_m": round(float(np.hypot(x[i], y[i])), 1),
                              "side": "ahead" if x[i] > 0 else "behind", "lateral": "left" if y[i] > 0 else "right"}
    light = attributes.get("ego_traffic_light")
    if light is None:
        road = scene.road_map
        points, valid = np.asarray(road.lane_centerline_xy_m), np.asarray(road.lane_centerline_valid)
        if valid.any():
            distance = np.where(valid, np.hypot(points[..., 0], points[..., 1]), np.inf).min(-1)
            state = TrafficLightState(int(road.lane_traffic_light[int(np.argmin(distance))]))
            light = state.name.lower() if state != TrafficLightState.UNKNOWN else None
    ego_speed = float(np.hypot(scene.ego.vx_mps[-1], scene.ego.vy_mps[-1]))
    lanes = attributes.get("lanes_ego_direction")
    if lanes is None:
        lanes = int(np.asarray(scene.road_map.lane_centerline_valid).any(-1).sum()) or None
    return {"road_type": attributes.get("road_type") or f"{meta.scenario_type or 'road'} scene".replace("_", " "),
            "lanes_ego_direction": lanes, "lanes_oncoming": attributes.get("lanes_oncoming"),
            "speed_limit_mps": attributes.get("speed_limit_mps"), "agent_counts": counts,
            "agent_counts_within_m": COUNT_RADIUS_M, "lead_vehicle": lead,
            "closest_pedestrian": closest_pedestrian, "traffic_light": light, "ego_speed_mps": round(ego_speed, 1),
            "curve_direction": attributes.get("curve_direction"), "location": meta.location}
