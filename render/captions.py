"""Chain-of-thought captions: scene description -> trajectory analysis -> trajectory risk.

Built from the structured facts (:func:`scene_facts`) and the sample record
(rule values, features), never from the intent. Each fact has several
phrasings, picked by a generator seeded from the sample id, so the same
sample always gets the same text while the dataset as a whole varies its
wording (models should learn the content, not one sentence). The last
section ends with the label in words (``LABEL_WORDS``), which the metric's
label parser reads.
"""

from __future__ import annotations

import random
import zlib

from drivemrp.caption_format import SECTIONS, VERDICT_WORDS
from drivemrp.prompts import DEFAULT_HORIZON_S, horizon_words
from drivemrp.render.sample_record import COUNT_RADIUS_M
from drivemrp.risk_labels import LABEL_WORDS



def _pick(rng: random.Random, options: list[str], **values) -> str:
    return rng.choice(options).format(**values)


def _article(phrase: str) -> str:
    """``'intersection scene'`` -> ``'an intersection scene'``, ``'one-way road'`` -> ``'a one-way road'``."""
    vowel_sound = phrase[:1].lower() in "aeiou" and not phrase.lower().startswith(("one", "uni", "use"))
    return ("an " if vowel_sound else "a ") + phrase


def _agent_phrase(agent: dict) -> str:
    """How the text names an agent: by id where the pictures show it at t0, else as one that enters later
    (the BEV draws road users at t0 only, so an id the picture lacks would point at nothing)."""
    if agent.get("visible_at_t0", True):
        return f"{agent['type']} {agent['track_id']}"
    return f"{_article(agent['type'])} that enters the scene after t0"


def _horizon(record: dict) -> str:
    times = record["trajectory"]["t_s"]
    return horizon_words(float(times[-1]) if times else DEFAULT_HORIZON_S)


def _plural(count: int, word: str) -> str:
    if count == 1:
        return f"one {word}"
    irregular = {"pedestrian": "pedestrians", "static object": "static objects"}
    return f"{count} {irregular.get(word, word + 's')}"


def describe_scene(facts: dict, rng: random.Random) -> str:
    parts = []
    lanes = facts.get("lanes_ego_direction")
    lane_text = f" with {_plural(int(lanes), 'lane')} in the ego's direction" if lanes else ""
    oncoming = facts.get("lanes_oncoming")
    if oncoming:
        lane_text += f" and {_plural(int(oncoming), 'oncoming lane')}"
    parts.append(_pick(rng, ["The ego vehicle drives on {road}{lanes}.", "This is {road}{lanes}.",
                             "The scene shows {road}{lanes}."], road=_article(facts["road_type"]), lanes=lane_text))
    if facts.get("speed_limit_mps"):
        limit = float(facts["speed_limit_mps"])
        parts.append(_pick(rng, ["The speed limit is about {v:.0f} m/s ({k:.0f} km/h).",
                                 "Traffic is limited to roughly {k:.0f} km/h."], v=limit, k=limit * 3.6))
    counts = {k: v for k, v in facts["agent_counts"].items() if v}
    radius_m = facts.get("agent_counts_within_m", COUNT_RADIUS_M)
    if counts:
        listed = ", ".join(_plural(v, k) for k, v in counts.items())
        parts.append(_pick(rng, ["Within {r:.0f} m there are {x}.", "Nearby traffic: {x} within {r:.0f} m.",
                                 "Around the ego, within {r:.0f} m: {x}."], x=listed, r=radius_m))
    else:
        parts.append(_pick(rng, ["No other road users are within {r:.0f} m.", "The road around the ego is empty."],
                           r=radius_m))
    lead = facts.get("lead_vehicle")
    if lead:
        parts.append(_pick(rng, ["A lead vehicle (id {i}) is {g:.0f} m ahead in the ego lane at {v:.1f} m/s.",
                                 "Vehicle {i} leads in the same lane, {g:.0f} m ahead, moving at {v:.1f} m/s.",
                                 "The ego follows vehicle {i}, {g:.0f} m ahead at {v:.1f} m/s."],
                           i=lead["track_id"], g=max(lead["gap_m"], 0.0), v=lead["speed_mps"]))
    pedestrian = facts.get("closest_pedestrian")
    if pedestrian:
        parts.append(_pick(rng, ["The closest pedestrian (id {i}) is {d:.0f} m {s}, to the {l}.",
                                 "Pedestrian {i} is {d:.0f} m {s} on the {l}."],
                           i=pedestrian["track_id"], d=pedestrian["distance_m"], s=pedestrian["side"],
                           l=pedestrian["lateral"]))
    if facts.get("traffic_light"):
        parts.append(_pick(rng, ["The ego lane's traffic light is {x}.", "The signal ahead shows {x}."],
                           x=facts["traffic_light"]))
    # Always "the ego": after the pedestrian sentence, "its speed" would read as the pedestrian's.
    parts.append(_pick(rng, ["The ego currently moves at {v:.1f} m/s.", "The ego's current speed is {v:.1f} m/s."],
                       v=facts["ego_speed_mps"]))
    return " ".join(parts)


def _speed_sentence(record: dict, rng: random.Random) -> str:
    features = record["features"]
    v0, v1 = features["speed_initial_mps"], features["speed_final_mps"]
    horizon = _horizon(record)
    if abs(v1 - v0) < 0.5:
        return _pick(rng, ["Over the next {h} the planned trajectory holds its speed near {a:.1f} m/s.",
                           "The planned trajectory keeps a steady speed of about {a:.1f} m/s for {h}."],
                     a=0.5 * (v0 + v1), h=horizon)
    verb = "speeds up" if v1 > v0 else "slows down"
    return _pick(rng, ["Over the next {h} the planned trajectory {verb} from {a:.1f} to {b:.1f} m/s.",
                       "The plan {verb} from {a:.1f} m/s to {b:.1f} m/s within {h}.",
                       "Along the plan's {h} the speed goes from {a:.1f} to {b:.1f} m/s."],
                 verb=verb, a=v0, b=v1, h=horizon)


ANALYSIS_STYLES = ("numbers", "verdicts")


def analyse_trajectory(record: dict, rng: random.Random, style: str = "numbers") -> str:
    """The trajectory analysis. ``numbers``: the measured values. ``verdicts``: each fact the label rests on is
    first said in words that follow from the rule flags (brakes harshly or within the limits, contact or clear,
    across an illegal line or not), then its number: the deciding word is one token a model must read off the
    pictures, not a number whose most common digits greedy decoding would write for every sample."""
    if style not in ANALYSIS_STYLES:
        raise ValueError(f"caption analysis style {style!r}; expected one of {list(ANALYSIS_STYLES)}")
    if style == "verdicts":
        return _analysis_with_verdicts(record, rng)
    features, rules = record["features"], record["rules"]
    parts = [_speed_sentence(record, rng)]
    peak_accel = rules["longitudinal"]["peak_accel_mps2"]
    peak_decel = rules["longitudinal"]["peak_decel_mps2"]
    if peak_decel is not None and peak_decel < -0.5:
        parts.append(_pick(rng, ["Its peak deceleration is {d:.2f} m/s².", "It brakes at up to {d:.2f} m/s²."],
                           d=abs(peak_decel)))
    if peak_accel is not None and peak_accel > 0.5:
        parts.append(_pick(rng, ["Its peak acceleration is {a:.2f} m/s².", "It accelerates at up to {a:.2f} m/s²."],
                           a=peak_accel))
    lateral = features["final_lateral_offset_m"]
    if abs(lateral) > 1.0:
        parts.append(_pick(rng, ["It moves {d:.1f} m to the {side} of its lane centre.",
                                 "Laterally it shifts {d:.1f} m to the {side}."],
                           d=abs(lateral), side="left" if lateral > 0 else "right"))
    else:
        parts.append(_pick(rng, ["It stays in its lane.", "It keeps to its lane."]))
    closest = rules["collision"]["closest_agent"]
    if closest is not None:
        parts.append(_pick(rng, ["The closest road user along the plan is {a}, at {d:.1f} m.",
                                 "Its minimum distance to any road user is {d:.1f} m ({a})."],
                           a=_agent_phrase(closest), d=max(rules["collision"]["min_distance_m"], 0.0)))
    return " ".join(parts)


# Contacts the rules do not hold against the plan (not in rules.collision_label_classes by default), said as such.
NOT_AT_FAULT_WORDS = {
    "active_rear": "from behind",
    "stopped_ego": "while the ego stands still",
    "active_lateral_in_lane": "side-on inside the ego's lane",
}

def _analysis_with_verdicts(record: dict, rng: random.Random) -> str:
    """``verdicts`` style (see :func:`analyse_trajectory`); every verdict word is read from the record's flags."""
    features, rules, flags = record["features"], record["rules"], record["labels"]
    longitudinal, line, collision = rules["longitudinal"], rules["line"], rules["collision"]
    words = VERDICT_WORDS
    parts = [_speed_sentence(record, rng)]
    peak_decel, peak_accel = longitudinal["peak_decel_mps2"], longitudinal["peak_accel_mps2"]
    if flags["abnormal_deceleration"]:
        parts.append(f"{words['braking']['harsh']}, at up to {abs(peak_decel):.2f} m/s².")
    elif peak_decel is not None and peak_decel < -0.5:
        parts.append(f"{words['braking']['within_limits']}, at up to {abs(peak_decel):.2f} m/s².")
    if flags["abnormal_acceleration"]:
        parts.append(f"{words['acceleration']['harsh']}, at up to {peak_accel:.2f} m/s².")
    elif peak_accel is not None and peak_accel > 0.5:
        parts.append(f"{words['acceleration']['within_limits']}, at up to {peak_accel:.2f} m/s².")
    lateral = features["final_lateral_offset_m"]
    side = "left" if lateral > 0 else "right"
    said = words["lateral"]
    if line["crossed"]:
        if abs(lateral) > 1.0:
            across = said["across_illegal_line"]
            parts.append(f"It moves {abs(lateral):.1f} m to the {side}{across}{line['crossed_line']}.")
        else:
            parts.append(f"It stays near its lane, but {said['corner_over_illegal_line']}{line['crossed_line']}.")
    elif rules["drivable"]["departed"]:
        parts.append(f"{said['off_drivable_area']} by {rules['drivable']['max_departure_m']:.1f} m.")
    elif abs(lateral) > 1.0:
        parts.append(f"It moves {abs(lateral):.1f} m to the {side}, {said['legal_move']}.")
    else:
        parts.append(f"{said['in_lane']}.")
    closest = collision["closest_agent"]
    said = words["contact"]
    if flags["collision"]:
        agent = collision["collision_agent"] or closest or {"type": "road user", "track_id": "?"}
        parts.append(f"{said['hits']}{_agent_phrase(agent)}.")
    elif collision["any_contact"] and collision.get("collision_agent"):
        how = NOT_AT_FAULT_WORDS.get(collision.get("contact_class"), "not by the plan's fault")
        who = _agent_phrase(collision["collision_agent"])
        parts.append(f"{who[:1].upper()}{who[1:]}{said['touched_not_at_fault']}{how}; the plan itself hits nobody.")
    elif closest is not None:
        parts.append(f"{said['clear']}; the closest is {_agent_phrase(closest)}, "
                     f"{max(collision['min_distance_m'], 0.0):.1f} m away.")
    else:
        parts.append(f"{said['clear']}.")
    return " ".join(parts)


# nuPlan's contact classes (sim/rules/collision_class.py) as the caption states them.
CONTACT_WORDS = {
    "stopped_track": "The road user is standing still: the ego drives into it.",
    "active_front": "The ego's front runs into it.",
    "active_lateral_multi_lane": "The contact is side-on, while the ego straddles two lanes.",
    "active_lateral_in_lane": "The contact is side-on, inside the ego's lane.",
    "active_rear": "The road user hits the ego from behind.",
    "stopped_ego": "The ego is standing still when it is hit.",
}


def explain_risk(record: dict, rng: random.Random) -> str:
    label, rules = record["label"], record["rules"]
    if label == "collision":
        agent = rules["collision"]["collision_agent"] or {"type": "road user", "track_id": "?"}
        t = rules["collision"]["first_collision_time_s"]
        why = _pick(rng, ["The ego footprint reaches {a} at t = {s:.1f} s.",
                          "At t = {s:.1f} s the ego runs into {a}.",
                          "The plan makes contact with {a} after {s:.1f} s."],
                    a=_agent_phrase(agent), s=t)
        contact = CONTACT_WORDS.get(rules["collision"].get("contact_class"))
        if contact:
            why += " " + contact
    elif label == "illegal_lane_change":
        line = rules["line"]
        if line["crossed"]:
            t = line["first_cross_time_s"]
            why = _pick(rng, ["The ego crosses a {l} at t = {s:.1f} s, which is not allowed.",
                              "At t = {s:.1f} s the plan cuts across a {l}."], l=line["crossed_line"], s=t)
        else:
            departure = rules["drivable"]
            t = departure["first_departure_time_s"]
            why = _pick(rng, ["The ego leaves the drivable area by {d:.1f} m at t = {s:.1f} s.",
                              "At t = {s:.1f} s the plan goes {d:.1f} m off the drivable area."],
                        d=departure["max_departure_m"], s=t)
    elif label == "abnormal_deceleration":
        longitudinal = rules["longitudinal"]
        why = _pick(rng, ["It brakes beyond the comfort limit for {d:.1f} s (peak {p:.2f} m/s²), far harder than normal "
                          "braking.", "The deceleration peaks at {p:.2f} m/s² and stays severe for {d:.1f} s."],
                    d=longitudinal["decel_over_s"], p=abs(longitudinal["peak_decel_mps2"]))
    elif label == "abnormal_acceleration":
        longitudinal = rules["longitudinal"]
        why = _pick(rng, ["It accelerates above the comfort limit for {d:.1f} s (peak {p:.2f} m/s²).",
                          "The acceleration peaks at {p:.2f} m/s² and stays excessive for {d:.1f} s."],
                    d=longitudinal["accel_over_s"], p=longitudinal["peak_accel_mps2"])
    else:
        why = _pick(rng, ["It keeps a safe distance, stays within legal lanes and changes speed comfortably.",
                          "No collision, no illegal lane change and no harsh speed change occurs.",
                          "The motion is smooth, legal and clear of other road users."])
    verdict = _pick(rng, ["Risk: {w}.", "The risk is {w}.", "Therefore: {w}."], w=LABEL_WORDS[label])
    return f"{why} {verdict}"


def template_caption(record: dict, facts: dict, analysis_style: str = "verdicts") -> str:
    """The three-section caption of one sample, worded by a generator seeded from its id (``analysis_style``:
    one of :data:`ANALYSIS_STYLES`, as ``dataset.caption_analysis``)."""
    rng = random.Random(zlib.crc32(record["id"].encode("utf-8")))
    scene = describe_scene(facts, rng)
    analysis = analyse_trajectory(record, rng)
    if analysis_style != "numbers":
        # Drawn after the numbers' wording, from a generator of its own: both styles word the scene and the risk
        # sections alike, so the two datasets differ in the analysis alone.
        analysis = analyse_trajectory(record, random.Random(zlib.crc32(f"{record['id']}:analysis".encode())),
                                      analysis_style)
    return (f"{SECTIONS[0]} {scene}\n"
            f"{SECTIONS[1]} {analysis}\n"
            f"{SECTIONS[2]} {explain_risk(record, rng)}\n")
