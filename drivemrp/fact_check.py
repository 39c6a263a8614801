"""Check a claim against a sample's record (``trajectory.json``): the truth of each kind and its tolerance.

Tolerances (:data:`TOLERANCES`) are what a reader of the pictures could be held to and what the captions'
rounding needs: speeds 0.5 m/s, accelerations 0.3 m/s², distances 0.5 m or 10 % (the larger), times and
durations one trajectory step, counts, ids, types and verdicts exactly. A claim about something the record
does not have (a lead vehicle where there is none, a collision time on a clear path) is false.
"""

from __future__ import annotations

import math

from drivemrp.fact_claims import SCENE_KINDS, Claim

SPEED_TOLERANCE_MPS = 0.5
ACCEL_TOLERANCE_MPS2 = 0.3
DISTANCE_TOLERANCE_M = 0.5
DISTANCE_TOLERANCE_FRACTION = 0.10
LATERAL_IN_LANE_M = 1.0  # the captions' "stays in its lane": the plan ends within 1 m of its lane centre
# Rounding of the records' values (3 decimals) and of float parsing must not turn a claim at the edge false.
_EPS = 1e-6

TOLERANCES = {"speed": f"{SPEED_TOLERANCE_MPS} m/s", "acceleration": f"{ACCEL_TOLERANCE_MPS2} m/s²",
              "distance": f"{DISTANCE_TOLERANCE_M} m or {DISTANCE_TOLERANCE_FRACTION:.0%}, the larger",
              "time": "one trajectory step", "counts, ids, types, verdicts": "exact"}

_SPEED_KINDS = {"ego_speed", "lead_speed", "speed_limit", "plan_speed_start", "plan_speed_end"}
_DISTANCE_KINDS = {"count_radius", "lead_gap", "pedestrian_distance", "closest_distance", "departure_m", "lateral_offset"}
_TIME_KINDS = {"decel_over_s", "accel_over_s", "collision_time", "line_cross_time", "departure_time",
               "closest_time", "horizon"}


def has_scene_facts(record: dict) -> bool:
    return isinstance(record.get("scene_facts"), dict)


def step_s(record: dict) -> float:
    """One trajectory step (s): the record's times are the plan's poses after t0, so the first is one step."""
    times = record["trajectory"]["t_s"]
    return float(times[0]) if times else 0.1


def _close(claimed: float, truth, tolerance: float) -> bool:
    return truth is not None and math.isfinite(claimed) and abs(claimed - float(truth)) <= tolerance + _EPS


def _distance_ok(claimed: float, truth) -> bool:
    if truth is None:
        return False
    return _close(claimed, truth, max(DISTANCE_TOLERANCE_M, DISTANCE_TOLERANCE_FRACTION * abs(float(truth))))


def _agent_ok(claimed: tuple, agent: dict | None) -> bool:
    """``(type, track id or None)`` against the record's road user; None as id: "one that enters after t0"."""
    if agent is None:
        return False
    kind, track = claimed
    if kind is not None and kind != agent["type"]:
        return False
    if track is None:
        return not agent.get("visible_at_t0", True)
    return int(track) == int(agent["track_id"]) and agent.get("visible_at_t0", True)


def truth_of(kind: str, record: dict, subject: str = ""):
    """The record's value for ``kind`` (None where the record has none)."""
    rules, features, flags = record["rules"], record["features"], record["labels"]
    collision, line, drivable, longitudinal = (rules["collision"], rules["line"], rules["drivable"],
                                               rules["longitudinal"])
    facts = record.get("scene_facts") or {}
    lead, pedestrian = facts.get("lead_vehicle"), facts.get("closest_pedestrian")
    values = {
        "ego_speed": facts.get("ego_speed_mps"), "speed_limit": facts.get("speed_limit_mps"),
        "lanes_ego": facts.get("lanes_ego_direction"), "lanes_oncoming": facts.get("lanes_oncoming"),
        "traffic_light": facts.get("traffic_light"), "road_type": facts.get("road_type"),
        "count_radius": facts.get("agent_counts_within_m"),
        "lead_agent": None if lead is None else {"type": "vehicle", "track_id": lead["track_id"]},
        "lead_gap": None if lead is None else max(float(lead["gap_m"]), 0.0),
        "lead_speed": None if lead is None else lead["speed_mps"],
        "pedestrian_agent": None if pedestrian is None else {"type": "pedestrian", "track_id": pedestrian["track_id"]},
        "pedestrian_distance": None if pedestrian is None else pedestrian["distance_m"],
        "pedestrian_side": None if pedestrian is None else pedestrian["side"],
        "pedestrian_lateral": None if pedestrian is None else pedestrian["lateral"],
        "plan_speed_start": features["speed_initial_mps"], "plan_speed_end": features["speed_final_mps"],
        "peak_decel": None if longitudinal["peak_decel_mps2"] is None else abs(longitudinal["peak_decel_mps2"]),
        "peak_accel": longitudinal["peak_accel_mps2"],
        "decel_over_s": longitudinal["decel_over_s"], "accel_over_s": longitudinal["accel_over_s"],
        "lateral_offset": features["final_lateral_offset_m"],
        "closest_agent": collision["closest_agent"],
        "closest_distance": None if collision["closest_agent"] is None else max(collision["min_distance_m"], 0.0),
        "closest_time": collision.get("closest_time_s") if collision["closest_agent"] is not None else None,
        "collision_agent": collision["collision_agent"] if collision["any_contact"] else None,
        "collision_time": collision["first_collision_time_s"],
        "line_cross_time": line["first_cross_time_s"] if line["crossed"] else None,
        "departure_m": drivable["max_departure_m"] if drivable["departed"] else None,
        "departure_time": drivable["first_departure_time_s"] if drivable["departed"] else None,
        "horizon": record["trajectory"]["t_s"][-1] if record["trajectory"]["t_s"] else None,
        "braking": "harsh" if flags["abnormal_deceleration"] else "within_limits",
        "acceleration": "harsh" if flags["abnormal_acceleration"] else "within_limits",
        "line_crossed": line["crossed_line"] if line["crossed"] else "none",
        "departed": bool(drivable["departed"]),
        "lane_keeping": "in_lane" if abs(features["final_lateral_offset_m"]) <= LATERAL_IN_LANE_M else "out_of_lane",
    }
    if kind == "count":
        counts = facts.get("agent_counts") or {}
        return sum(counts.values()) if subject == "all" else counts.get(subject, 0)
    return values.get(kind)


def _contact_ok(value: str, record: dict) -> bool:
    collision, hit = record["rules"]["collision"], bool(record["labels"]["collision"])
    touched = bool(collision["any_contact"]) and collision["collision_agent"] is not None
    return {"hit": hit, "no_hit": not hit, "touched": touched and not hit,
            "clear": not hit and not touched}.get(value, False)


def is_true(claim: Claim, record: dict) -> bool:
    """Whether ``claim`` holds for the sample of ``record`` within its kind's tolerance."""
    kind, value = claim.kind, claim.value
    if kind == "unplaced":
        return False
    if kind == "contact":
        return _contact_ok(value, record)
    if kind == "plan_speed_steady":
        features = record["features"]
        return all(_close(value, features[k], SPEED_TOLERANCE_MPS) for k in ("speed_initial_mps", "speed_final_mps"))
    truth = truth_of(kind, record, claim.subject)
    if kind in _SPEED_KINDS:
        return _close(value, truth, SPEED_TOLERANCE_MPS)
    if kind in ("peak_decel", "peak_accel"):
        return _close(value, truth, ACCEL_TOLERANCE_MPS2)
    if kind in _DISTANCE_KINDS:
        return _distance_ok(value, truth)
    if kind in _TIME_KINDS:
        return _close(value, truth, step_s(record))
    if kind in ("closest_agent", "collision_agent", "lead_agent", "pedestrian_agent"):
        return _agent_ok(value, truth)
    if kind == "road_type":
        words, named = value
        return truth is not None and (named or all(w in str(truth).lower() for w in words))
    if kind in ("count", "lanes_ego", "lanes_oncoming"):
        return truth is not None and int(value) == int(truth)
    return truth is not None and value == truth


def checkable(claim: Claim, record: dict) -> bool:
    """False for a scene claim on a record written before records kept their ``scene_facts``."""
    return claim.kind not in SCENE_KINDS or has_scene_facts(record)
