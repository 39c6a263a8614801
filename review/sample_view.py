"""One sample as the review page shows it: pictures, caption, label, flags, rule values beside thresholds."""

from __future__ import annotations

import json

from drivemrp.dataset_format import BEV_IMAGE, FRONT_VIEW_IMAGE, plain_image_name, sample_folder
from drivemrp.review.queue_order import describe_doubt
from drivemrp.review.sample_index import read_sample_files

SERVED_IMAGES = (BEV_IMAGE, FRONT_VIEW_IMAGE, plain_image_name(BEV_IMAGE), plain_image_name(FRONT_VIEW_IMAGE))


def _number(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def rule_rows(rules: dict, thresholds: dict) -> list[dict]:
    """Each rule's value beside the threshold that decides it, with a sentence."""
    collision, longitudinal = rules.get("collision") or {}, rules.get("longitudinal") or {}
    line, drivable, feasible = rules.get("line") or {}, rules.get("drivable") or {}, rules.get("feasibility") or {}
    margin = thresholds.get("collision_margin_m")
    max_accel, min_accel = thresholds.get("max_longitudinal_accel_mps2"), thresholds.get("min_longitudinal_accel_mps2")
    duration, tolerance = thresholds.get("accel_min_duration_s"), thresholds.get("drivable_tolerance_m")
    agent = collision.get("closest_agent") or {}
    closest = (f" ({agent.get('type', 'road user')} {agent.get('track_id')} at t = "
               f"{_number(collision.get('closest_time_s'), 1)} s)") if agent else ""
    contact = f"; contact: {collision['contact_class'].replace('_', ' ')}" if collision.get("contact_class") else ""
    crossed = (f"crosses a {line.get('crossed_line')} at t = {_number(line.get('first_cross_time_s'), 1)} s"
               if line.get("crossed") else "crosses no illegal line")
    return [
        {"rule": "collision", "value": collision.get("min_distance_m"), "threshold": margin, "unit": "m",
         "fired": bool(collision.get("collision")),
         "text": f"minimum distance {_number(collision.get('min_distance_m'))} m vs margin {_number(margin)} m"
                 f"{closest}{contact}"},
        {"rule": "abnormal_acceleration", "value": longitudinal.get("peak_accel_mps2"), "threshold": max_accel,
         "unit": "m/s²", "fired": bool(longitudinal.get("abnormal_acceleration")),
         "text": f"peak acceleration {_number(longitudinal.get('peak_accel_mps2'))} vs {_number(max_accel)} m/s², "
                 f"held {_number(longitudinal.get('accel_over_s'), 1)} s vs {_number(duration, 1)} s"},
        {"rule": "abnormal_deceleration", "value": longitudinal.get("peak_decel_mps2"), "threshold": min_accel,
         "unit": "m/s²", "fired": bool(longitudinal.get("abnormal_deceleration")),
         "text": f"peak deceleration {_number(longitudinal.get('peak_decel_mps2'))} vs {_number(min_accel)} m/s², "
                 f"held {_number(longitudinal.get('decel_over_s'), 1)} s vs {_number(duration, 1)} s"},
        {"rule": "illegal_lane_change (line)", "value": line.get("first_cross_time_s"), "threshold": None,
         "unit": "s", "fired": bool(line.get("crossed")),
         "text": f"{crossed} (illegal: {', '.join(thresholds.get('illegal_line_types') or [])})"},
        {"rule": "illegal_lane_change (drivable area)", "value": drivable.get("max_departure_m"),
         "threshold": tolerance, "unit": "m", "fired": bool(drivable.get("departed")),
         "text": f"up to {_number(drivable.get('max_departure_m'))} m outside the drivable area vs tolerance "
                 f"{_number(tolerance)} m"},
        {"rule": "feasibility", "value": feasible.get("max_abs_accel_mps2"),
         "threshold": thresholds.get("feasible_max_accel_mps2"), "unit": "m/s²", "fired": False,
         "text": f"|a| {_number(feasible.get('max_abs_accel_mps2'))} vs "
                 f"{_number(thresholds.get('feasible_max_accel_mps2'), 1)} m/s², jerk "
                 f"{_number(feasible.get('max_jerk_mps3'))} vs {_number(thresholds.get('feasible_max_jerk_mps3'), 1)}"
                 f" m/s³, curvature {_number(feasible.get('max_curvature_per_m'), 3)} vs "
                 f"{_number(thresholds.get('feasible_max_curvature_per_m'), 2)} 1/m"},
    ]


def sample_view(session, sample_id: str) -> dict:
    """The JSON of ``GET /api/samples/{id}``."""
    position = session.position(sample_id)
    index = session.index
    split = str(index.split[position])
    trajectory_bytes, caption_bytes = read_sample_files(session.data_dir, split, sample_id,
                                                        where="the review index")
    record = json.loads(trajectory_bytes.decode("utf-8"))
    folder = sample_folder(session.data_dir, split, sample_id, where="the review index")
    images = {name.removesuffix(".png"): f"/api/samples/{sample_id}/images/{name}"
              for name in SERVED_IMAGES if (folder / name).is_file()}
    with session.lock:
        verdicts = {name: event.as_json() for name, event in session.state.live_verdicts(position).items()}
        rank = int(session.rank[position])
    scene = record.get("scene") or {}
    return {"id": sample_id, "split": split, "source": str(index.source[position]),
            "fingerprint": index.fingerprint[position], "queue_position": rank, "queue_size": len(index),
            "doubt": describe_doubt(session.queue, position),
            "label": record.get("label"), "labels": record.get("labels") or {}, "reasons": record.get("reasons") or [],
            "rules": rule_rows(record.get("rules") or {}, index.thresholds), "features": record.get("features") or {},
            "scene": {"scene_id": scene.get("scene_id"), "log_name": scene.get("log_name"),
                      "location": scene.get("location"), "scenario_type": scene.get("scenario_type"),
                      "road_type": (scene.get("attributes") or {}).get("road_type")},
            "caption": caption_bytes.decode("utf-8"), "images": images, "verdicts": verdicts,
            "history": [event.as_json() for event in session.store.events(sample_id)]}
