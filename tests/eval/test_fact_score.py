"""The fact score: hand-written answers with known true, false and unplaced claims of every kind, checked against a
hand-written record; the template captions of synthesized samples score 1.0 and lose exactly the claim whose
number is changed."""

import copy
import random
import re

import pytest

from drivemrp.fact_check import is_true
from drivemrp.fact_claims import read_claims
from drivemrp.fact_score import aggregate, score_answer

SCENE = ("#Scene description: The scene shows a straight two-way road with 3 lanes in the ego's direction and "
         "2 oncoming lanes. The speed limit is about 14 m/s (50 km/h). Around the ego, within 50 m: 4 vehicles, "
         "one pedestrian. A lead vehicle (id 7) is 21 m ahead in the ego lane at 2.9 m/s. The closest pedestrian "
         "(id 9) is 12 m ahead, to the right. The ego lane's traffic light is red. The ego currently moves at "
         "8.0 m/s.\n")


def _record(**changes) -> dict:
    """A collision sample: slows from 8.0 to 3.1 m/s over 3 s, brakes at 5.0 m/s² for 0.8 s, runs into vehicle 4
    at t = 1.2 s, crosses a solid lane line at 1.5 s, ends 1.6 m right of its lane centre."""
    record = {
        "id": "s1", "label": "collision",
        "labels": {"collision": True, "abnormal_deceleration": True, "abnormal_acceleration": False,
                   "illegal_lane_change": True, "no_risk": False},
        "features": {"speed_initial_mps": 8.0, "speed_final_mps": 3.1, "final_lateral_offset_m": -1.6},
        "rules": {
            "collision": {"any_contact": True, "min_distance_m": 0.0, "closest_time_s": 1.2,
                          "first_collision_time_s": 1.2, "contact_class": "active_front",
                          "closest_agent": {"type": "vehicle", "track_id": 4, "visible_at_t0": True},
                          "collision_agent": {"type": "vehicle", "track_id": 4, "visible_at_t0": True}},
            "longitudinal": {"peak_decel_mps2": -5.0, "peak_accel_mps2": 0.2, "decel_over_s": 0.8,
                             "accel_over_s": 0.0},
            "line": {"crossed": True, "crossed_line": "solid lane line", "first_cross_time_s": 1.5},
            "drivable": {"departed": False, "max_departure_m": 0.0, "first_departure_time_s": None}},
        "trajectory": {"t_s": [round(0.1 * k, 1) for k in range(1, 31)]},
        "scene_facts": {"road_type": "straight two-way road", "lanes_ego_direction": 3, "lanes_oncoming": 2,
                        "speed_limit_mps": 13.89, "agent_counts": {"vehicle": 4, "pedestrian": 1, "cyclist": 0,
                                                                   "static object": 0},
                        "agent_counts_within_m": 50.0,
                        "lead_vehicle": {"track_id": 7, "gap_m": 21.3, "speed_mps": 2.9},
                        "closest_pedestrian": {"track_id": 9, "distance_m": 12.4, "side": "ahead",
                                               "lateral": "right"},
                        "traffic_light": "red", "ego_speed_mps": 8.0, "location": "procedural"}}
    for path, value in changes.items():
        target = record
        *keys, last = path.split("__")
        for key in keys:
            target = target[key]
        target[last] = value
    return record


REFERENCE = (SCENE + "#Trajectory analysis: Over the next 3 seconds the planned trajectory slows down from 8.0 to "
             "3.1 m/s. It brakes harshly, at up to 5.00 m/s². It moves 1.6 m to the right, across a solid lane line. "
             "It runs into vehicle 4.\n#Trajectory risk: At t = 1.2 s the ego runs into vehicle 4. Risk: collision.\n")


def _kinds(text: str, record=None) -> list[tuple[str, bool]]:
    record = record or _record()
    return [(c.key, is_true(c, record)) for c in read_claims(text)]


def test_every_claim_of_the_reference_is_read_placed_and_true():
    claims = _kinds(REFERENCE)
    keys = [k for k, _ in claims]
    for key in ("road_type", "lanes_ego", "lanes_oncoming", "speed_limit", "count:vehicle", "count:pedestrian",
                "count_radius",
                "lead_agent", "lead_gap", "lead_speed", "pedestrian_agent", "pedestrian_distance", "pedestrian_side",
                "pedestrian_lateral", "traffic_light", "ego_speed", "horizon", "plan_speed_start", "plan_speed_end",
                "braking", "peak_decel", "lateral_offset", "line_crossed", "contact", "collision_agent",
                "collision_time"):
        assert key in keys, key
    assert all(ok for _, ok in claims), [k for k, ok in claims if not ok]
    assert keys.count("speed_limit") == 2  # 14 m/s and 50 km/h: each number its own claim
    score = score_answer(REFERENCE, REFERENCE, _record())
    assert score.precision == 1.0 and score.recall == 1.0


@pytest.mark.parametrize("sentence, kind, truth", [
    ("The ego currently moves at 8.4 m/s.", "ego_speed", True),            # 0.4 off: within 0.5 m/s
    ("The ego currently moves at 8.6 m/s.", "ego_speed", False),           # 0.6 off
    ("The speed limit is about 60 km/h.", "speed_limit", False),           # 16.7 m/s against 13.9
    ("Vehicle 7 leads in the same lane, 23 m ahead, moving at 2.9 m/s.", "lead_gap", True),  # 10 % of 21.3
    ("Vehicle 7 leads in the same lane, 25 m ahead, moving at 2.9 m/s.", "lead_gap", False),
    ("Vehicle 8 leads in the same lane, 21 m ahead, moving at 2.9 m/s.", "lead_agent", False),  # wrong id
    ("Pedestrian 9 is 12 m behind on the right.", "pedestrian_side", False),
    ("Pedestrian 9 is 12 m ahead on the left.", "pedestrian_lateral", False),
    ("Around the ego, within 50 m: 5 vehicles, one pedestrian.", "count:vehicle", False),
    ("Around the ego, within 50 m: 4 vehicles, one pedestrian.", "count:vehicle", True),
    ("The ego lane's traffic light is green.", "traffic_light", False),
    ("This is a signalised four-way intersection with 3 lanes in the ego's direction.", "road_type", False),
    ("This is a straight road with 2 lanes in the ego's direction.", "lanes_ego", False),
])
def test_scene_claims_against_the_record(sentence, kind, truth):
    claims = [(k, ok) for k, ok in _kinds("#Scene description: " + sentence) if k == kind]
    assert claims and all(ok == truth for _, ok in claims), (sentence, _kinds("#Scene description: " + sentence))


@pytest.mark.parametrize("sentence, kind, truth", [
    ("The plan slows down from 8.0 m/s to 3.5 m/s within 3 seconds.", "plan_speed_end", True),   # 0.4 off
    ("The plan slows down from 8.0 m/s to 3.7 m/s within 3 seconds.", "plan_speed_end", False),  # 0.6 off
    ("The plan slows down from 8.0 m/s to 3.1 m/s within 4 seconds.", "horizon", False),
    ("The planned trajectory keeps a steady speed of about 5.5 m/s for 3 seconds.", "plan_speed_steady", False),
    ("It brakes at up to 5.25 m/s².", "peak_decel", True),      # 0.25 off: within 0.3 m/s²
    ("It brakes at up to 5.35 m/s².", "peak_decel", False),
    ("Its peak acceleration is 3.00 m/s².", "peak_accel", False),
    ("It brakes within the limits, at up to 5.00 m/s².", "braking", False),  # the flag says harsh
    ("It accelerates harshly, at up to 0.20 m/s².", "acceleration", False),
    ("It keeps to its lane.", "lane_keeping", False),            # ends 1.6 m off the lane centre
    ("It moves 1.6 m to the left of its lane centre.", "lateral_offset", False),  # wrong side
    ("It moves 1.5 m to the right, across a double solid line.", "line_crossed", False),
    ("It moves 1.5 m to the right, across a solid lane line.", "lateral_offset", True),
    ("It stays clear of every road user; the closest is vehicle 4, 0.0 m away.", "contact", False),
    ("It stays clear of every road user; the closest is vehicle 5, 0.0 m away.", "closest_agent", False),
    ("It runs into pedestrian 4.", "collision_agent", False),    # right id, wrong type
    ("It runs into vehicle 4.", "collision_agent", True),
])
def test_analysis_claims_against_the_record(sentence, kind, truth):
    text = "#Trajectory analysis: " + sentence
    claims = [(k, ok) for k, ok in _kinds(text) if k == kind]
    assert claims and all(ok == truth for _, ok in claims), (sentence, _kinds(text))


@pytest.mark.parametrize("sentence, kind, truth", [
    ("At t = 1.3 s the ego runs into vehicle 4.", "collision_time", True),    # one step (0.1 s) off
    ("At t = 1.4 s the ego runs into vehicle 4.", "collision_time", False),
    ("The ego crosses a solid lane line at t = 1.5 s, which is not allowed.", "line_cross_time", True),
    ("It brakes beyond the comfort limit for 1.1 s (peak 5.00 m/s²).", "decel_over_s", False),
    ("It brakes beyond the comfort limit for 0.8 s (peak 5.00 m/s²).", "decel_over_s", True),
    ("The ego leaves the drivable area by 0.8 m at t = 1.5 s.", "departure_time", False),  # it never departs
])
def test_risk_claims_against_the_record(sentence, kind, truth):
    text = "#Trajectory risk: " + sentence
    claims = [(k, ok) for k, ok in _kinds(text) if k == kind]
    assert claims and all(ok == truth for _, ok in claims), (sentence, _kinds(text))


def test_a_clear_record_makes_contact_claims_false_and_clear_true():
    clear = _record(labels__collision=False, rules__collision__any_contact=False,
                    rules__collision__collision_agent=None, rules__collision__first_collision_time_s=None,
                    rules__collision__min_distance_m=2.0)
    assert _kinds("#Trajectory analysis: It runs into vehicle 4.", clear) == [("collision_agent", False),
                                                                             ("contact", False)]
    assert dict(_kinds("#Trajectory analysis: It stays clear of every road user; the closest is vehicle 4, "
                       "2.0 m away.", clear)) == {"contact": True, "closest_agent": True, "closest_distance": True}
    assert dict(_kinds("#Trajectory risk: At t = 1.2 s the ego runs into vehicle 4.", clear))["collision_time"] is False


def test_free_wording_is_read_like_the_template():
    free = ("#Scene description: We are on a straight two-way road; the limit is 50 kilometres per hour. "
            "There are 4 vehicles and a single pedestrian nearby. Right now the ego travels at 8 metres per second.\n"
            "#Trajectory analysis: During the next 3 seconds the plan decreases its speed from 8.0 to 3.1 metres per "
            "second, braking hard with a peak of 5.1 m/s^2. The nearest road user is vehicle 4, 0.2 m away.\n"
            "#Trajectory risk: After 1.2 seconds the ego crashes into vehicle 4. Risk: collision.")
    claims = _kinds(free)
    assert all(ok for _, ok in claims), claims
    assert {"speed_limit", "count:vehicle", "count:pedestrian", "ego_speed", "horizon", "plan_speed_start",
            "plan_speed_end", "braking", "peak_decel", "closest_agent", "closest_distance", "collision_time",
            "collision_agent", "contact", "road_type"} <= {k for k, _ in claims}


def test_numbers_it_cannot_place_are_unplaced_claims_and_count_against_precision():
    text = "#Trajectory analysis: It stays in its lane. The value is 42. Something lasts 7 s.\n"
    record = _record(features__final_lateral_offset_m=0.2)
    claims = read_claims(text)
    assert [c.kind for c in claims] == ["lane_keeping", "unplaced", "unplaced"]
    score = score_answer(text, REFERENCE, record)
    assert score.made == 3 and score.true == 1 and score.precision == pytest.approx(1 / 3)


def test_recall_counts_the_reference_facts_stated_correctly():
    half = ("#Trajectory analysis: The plan slows down from 8.0 to 9.9 m/s within 3 seconds.\n")
    score = score_answer(half, REFERENCE, _record())
    reference_facts = score_answer(REFERENCE, REFERENCE, _record()).reference_keys
    assert score.stated_keys == {"plan_speed_start", "horizon"}
    assert score.recall == pytest.approx(2 / len(reference_facts))
    assert score.precision == pytest.approx(2 / 3)
    pooled = aggregate([score, score_answer(REFERENCE, REFERENCE, _record())])
    assert pooled["fact_precision"] == pytest.approx((2 + pooled["fact_true"] - 2) / pooled["fact_claims"])
    assert pooled["fact_by_kind"]["plan_speed_end"] == {"claims": 2, "true": 1, "precision": 0.5,
                                                        "reference_facts": 2, "stated": 1, "recall": 0.5}


def test_scene_claims_are_unchecked_on_records_without_scene_facts():
    record = _record()
    del record["scene_facts"]
    score = score_answer(REFERENCE, REFERENCE, record)
    assert score.unchecked > 10 and score.precision == 1.0
    assert all(c.section != "scene" for c, _ in score.claims)


# --- the template captions of synthesized samples ---------------------------------------------------------------

@pytest.fixture(scope="module")
def captioned(procedural_scenes):
    from drivemrp.render.captions import template_caption
    from drivemrp.render.sample_record import sample_record, scene_facts
    from drivemrp.sim.rules.config import RulesConfig
    from drivemrp.sim.scene.model import index_scene, stack_scenes
    from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig
    from drivemrp.sim.synthesis.kernel import synthesize

    pairs = procedural_scenes[:12]
    scenes = stack_scenes([s for s, _ in pairs])
    batch = synthesize(scenes, SimulatorConfig(categories=CategoryConfig(candidates_per_category=6)), RulesConfig(),
                       seed=5, scene_ids=[m.scene_id for _, m in pairs])
    out = []
    for row in range(len(batch)):
        k = int(batch.arrays["scene_index"][row])
        scene, meta = index_scene(scenes, k), pairs[k][1]
        record = sample_record(f"{meta.scene_id}-{row}", batch.sample(row), scene, meta, batch.future_time_s,
                               RulesConfig(), front_view="front_view.png")
        record["scene_facts"] = scene_facts(scene, meta)
        for style in ("verdicts", "numbers"):
            out.append((template_caption(record, record["scene_facts"], style), record))
    return out


def test_template_captions_score_one_in_precision_and_recall(captioned):
    scores = [score_answer(caption, caption, record) for caption, record in captioned]
    pooled = aggregate(scores)
    assert pooled["fact_precision"] == 1.0 and pooled["fact_recall"] == 1.0 and pooled["fact_unplaced"] == 0
    assert pooled["fact_claims"] > 20 * len(captioned)
    assert {r["label"] for _, r in captioned} == {"no_risk", "collision", "abnormal_acceleration",
                                                  "abnormal_deceleration", "illegal_lane_change"}


_NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?")


def test_a_reference_with_one_number_changed_loses_exactly_that_claim(captioned):
    rng = random.Random(0)
    checked = 0
    for caption, record in captioned[::3]:
        numbers = list(_NUMBER.finditer(caption))
        for m in rng.sample(numbers, min(4, len(numbers))):
            value = float(m.group(0))
            wrong = f"{value + 9.0 + 0.6 * value:.{len(m.group(0).split('.')[1]) if '.' in m.group(0) else 0}f}"
            changed = caption[: m.start()] + wrong + caption[m.end():]
            before, after = score_answer(caption, caption, record), score_answer(changed, caption, record)
            assert after.made == before.made, (m.group(0), changed)
            assert after.true == before.true - 1, (m.group(0), wrong, changed,
                                                   [c for c, ok in after.claims if not ok])
            checked += 1
    assert checked > 40


def test_the_record_is_not_changed_by_scoring(captioned):
    caption, record = captioned[0]
    kept = copy.deepcopy(record)
    score_answer(caption, caption, record)
    assert record == kept


# --- each truth of the record at its edges (what the mutation run of fact_check found untested) -----------------

NOT_AT_FAULT = dict(labels__collision=False, rules__collision__contact_class="active_rear")
CLEAR = dict(labels__collision=False, rules__collision__any_contact=False, rules__collision__collision_agent=None,
             rules__collision__first_collision_time_s=None, rules__collision__min_distance_m=2.0)


@pytest.mark.parametrize("sentence, changes, truth", [
    ("#Trajectory analysis: Vehicle 4 touches it from behind; the plan itself hits nobody.", NOT_AT_FAULT, True),
    ("#Trajectory analysis: Vehicle 4 touches it from behind.", {}, False),
    ("#Trajectory analysis: Vehicle 4 touches it from behind.", CLEAR, False),
    ("#Trajectory analysis: It stays clear of every road user.", NOT_AT_FAULT, False),
    ("#Trajectory analysis: It stays clear of every road user.", CLEAR, True),
])
def test_contact_verdicts_against_hit_touched_and_clear_records(sentence, changes, truth):
    contact = [ok for key, ok in _kinds(sentence, _record(**changes)) if key == "contact"]
    assert contact and all(ok == truth for ok in contact), _kinds(sentence, _record(**changes))


def test_hits_nobody_is_false_on_a_collision():
    assert ("contact", False) in _kinds("#Trajectory analysis: The plan itself hits nobody.")
    assert ("contact", True) in _kinds("#Trajectory analysis: The plan itself hits nobody.", _record(**CLEAR))


def test_ids_and_types_must_match_exactly():
    assert ("collision_agent", False) in _kinds("#Trajectory analysis: It runs into vehicle 3.")   # a lower id
    on_pedestrian = _record(rules__collision__collision_agent={"type": "pedestrian", "track_id": 4,
                                                               "visible_at_t0": True})
    assert ("collision_agent", False) in _kinds("#Trajectory analysis: It runs into vehicle 4.", on_pedestrian)


def test_a_road_user_entering_later_must_be_one_the_pictures_lack():
    later = _record(rules__collision__collision_agent={"type": "vehicle", "track_id": 4, "visible_at_t0": False})
    text = "#Trajectory analysis: It runs into a vehicle that enters the scene after t0."
    assert ("collision_agent", True) in _kinds(text, later)
    assert ("collision_agent", False) in _kinds(text)               # vehicle 4 is visible at t0
    assert ("collision_agent", False) in _kinds("#Trajectory analysis: It runs into vehicle 4.", later)


def test_counts_of_all_road_users_and_of_a_type_the_record_does_not_list():
    assert ("count:all", False) in _kinds("#Scene description: No other road users are within 50 m.")
    empty = _record(scene_facts__agent_counts={"vehicle": 0, "pedestrian": 0})
    assert ("count:all", True) in _kinds("#Scene description: No other road users are within 50 m.", empty)
    assert ("count:cyclist", True) in _kinds("#Scene description: Within 50 m there are 0 cyclists.", empty)
    assert ("count:cyclist", False) in _kinds("#Scene description: Within 50 m there are 1 cyclists.", empty)


def test_distance_tolerance_is_half_a_metre_below_five_metres():
    near = _record(rules__collision__min_distance_m=2.0, **{k: v for k, v in CLEAR.items()
                                                            if k != "rules__collision__min_distance_m"})
    text = "#Trajectory analysis: It stays clear of every road user; the closest is vehicle 4, {} m away."
    assert ("closest_distance", True) in _kinds(text.format("2.5"), near)
    assert ("closest_distance", False) in _kinds(text.format("2.8"), near)


def test_a_negative_gap_or_distance_reads_as_zero():
    overlapping = _record(scene_facts__lead_vehicle={"track_id": 7, "gap_m": -1.2, "speed_mps": 2.9},
                          rules__collision__min_distance_m=-0.8)
    assert ("lead_gap", True) in _kinds("#Scene description: Vehicle 7 leads in the same lane, 0 m ahead.",
                                        overlapping)
    assert ("closest_distance", True) in _kinds("#Trajectory analysis: The closest road user along the plan is "
                                                "vehicle 4, at 0.0 m.", overlapping)


def test_claims_about_what_the_record_lacks_are_false():
    no_lead = _record(scene_facts__lead_vehicle=None)
    claims = dict(_kinds("#Scene description: A lead vehicle (id 7) is 21 m ahead in the ego lane at 2.9 m/s.",
                         no_lead))
    assert claims == {"lead_agent": False, "lead_gap": False, "lead_speed": False}


def test_times_of_the_closest_approach_the_departure_and_the_horizon():
    assert ("closest_time", True) in _kinds("#Trajectory analysis: The plan comes closest to vehicle 4 at t = 1.2 s.")
    departed = _record(rules__drivable__departed=True, rules__drivable__max_departure_m=0.8,
                       rules__drivable__first_departure_time_s=1.5)
    claims = dict(_kinds("#Trajectory risk: The ego leaves the drivable area by 0.8 m at t = 1.5 s.", departed))
    assert claims == {"departure_m": True, "departure_time": True, "departed": True}
    # one step (0.1 s) of tolerance either side of the record's last time, 3.0 s
    assert ("horizon", True) in _kinds("#Trajectory analysis: Over the next 3.1 seconds the plan holds its speed.")
    assert ("horizon", False) in _kinds("#Trajectory analysis: Over the next 3.2 seconds the plan holds its speed.")


def test_the_time_tolerance_is_the_records_own_step():
    coarse = _record(trajectory__t_s=[0.5 * k for k in range(1, 7)])   # 0.5 s steps
    assert ("collision_time", True) in _kinds("#Trajectory risk: At t = 1.6 s the ego runs into vehicle 4.", coarse)
    assert ("collision_time", False) in _kinds("#Trajectory risk: At t = 1.8 s the ego runs into vehicle 4.", coarse)
