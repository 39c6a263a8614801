import http.server
import json
import threading

import pytest

from drivemrp.label_parser import parse_risk_label
from drivemrp.render.caption_llm import CaptionRewriter, keeps_sections_and_label
from drivemrp.caption_format import SECTIONS, read_verdicts
from drivemrp.render.captions import template_caption
from drivemrp.render.sample_record import sample_record, scene_facts
from drivemrp.render.synth_config import CaptionLlmConfig
from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.sim.rules.config import RulesConfig
from drivemrp.sim.scene.model import index_scene, stack_scenes
from drivemrp.sim.synthesis.kernel import synthesize
from drivemrp.sim.synthesis.config import CategoryConfig, SimulatorConfig


@pytest.fixture(scope="module")
def records(procedural_scenes):
    pairs = procedural_scenes[:6]
    scenes = stack_scenes([s for s, _ in pairs])
    batch = synthesize(scenes, SimulatorConfig(categories=CategoryConfig(candidates_per_category=8)), RulesConfig(),
                       seed=3, scene_ids=[m.scene_id for _, m in pairs])
    out = []
    for row in range(len(batch)):
        k = int(batch.arrays["scene_index"][row])
        scene, meta = index_scene(scenes, k), pairs[k][1]
        record = sample_record(f"{meta.scene_id}-{row}", batch.sample(row), scene, meta, batch.future_time_s,
                               RulesConfig(),
                               front_view="front_view.png")
        out.append((record, scene_facts(scene, meta)))
    return out


def test_every_label_gets_three_sections_and_a_parsable_consistent_risk(records):
    seen = set()
    for record, facts in records:
        caption = template_caption(record, facts)
        positions = [caption.index(section) for section in SECTIONS]
        assert positions == sorted(positions)
        assert parse_risk_label(caption) == record["label"], caption
        seen.add(record["label"])
    assert seen == set(LABELS_IN_ORDER)


def test_captions_quote_the_numbers_of_the_record(records):
    for record, facts in records[:40]:
        caption = template_caption(record, facts)
        assert f"{record['features']['speed_initial_mps']:.1f}" in caption
        if record["label"] == "collision":
            assert str(record["rules"]["collision"]["collision_agent"]["track_id"]) in caption.split(SECTIONS[2])[1]


def test_wording_varies_by_id_and_is_deterministic(records):
    record, facts = records[0]
    texts = {template_caption({**record, "id": f"sample-{k}"}, facts) for k in range(30)}
    assert len(texts) >= 5
    assert template_caption(record, facts) == template_caption(record, facts)


class _ChatServer(http.server.BaseHTTPRequestHandler):
    calls: list = []
    answer: str = ""

    def do_POST(self):  # noqa: N802 (http.server API)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).calls.append((self.path, body, self.headers.get("Authorization")))
        reply = {"choices": [{"message": {"role": "assistant", "content": type(self).answer}}]}
        data = json.dumps(reply).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


@pytest.fixture
def chat_server():
    _ChatServer.calls = []
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _ChatServer)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server, _ChatServer
    server.shutdown()


def test_rewrite_through_an_openai_compatible_endpoint_with_cache(chat_server, tmp_path, monkeypatch):
    server, handler = chat_server
    handler.answer = ("#Scene description: A calm road.\n#Trajectory analysis: It brakes hard.\n"
                      "#Trajectory risk: Hard braking. Risk: abnormal deceleration.")
    monkeypatch.setenv("TEST_CAPTION_KEY", "secret-123")
    config = CaptionLlmConfig(url=f"http://127.0.0.1:{server.server_port}/v1", model="m",
                              api_key_env="TEST_CAPTION_KEY", retries=0, timeout_s=5)
    rewriter = CaptionRewriter(config, tmp_path / "cache")
    text, source = rewriter.rewrite("s1", "template", "abnormal_deceleration")
    assert source == "llm" and "Hard braking" in text
    path, body, auth = handler.calls[0]
    assert path == "/v1/chat/completions" and body["model"] == "m" and auth == "Bearer secret-123"
    assert body["messages"][1]["content"] == "template"
    again, source = rewriter.rewrite("s1", "template", "abnormal_deceleration")
    assert source == "llm-cache" and again == text and len(handler.calls) == 1


def test_rewrite_falls_back_when_the_answer_loses_the_label_or_the_endpoint_is_down(chat_server, tmp_path):
    server, handler = chat_server
    handler.answer = "#Scene description: x\n#Trajectory analysis: y\n#Trajectory risk: collision."
    config = CaptionLlmConfig(url=f"http://127.0.0.1:{server.server_port}/v1", retries=1, timeout_s=5)
    text, source = CaptionRewriter(config, tmp_path / "a").rewrite("s1", "template", "no_risk")
    assert (text, source) == ("template", "template-fallback") and len(handler.calls) == 2  # retried once
    down = CaptionLlmConfig(url="http://127.0.0.1:9/v1", retries=1, timeout_s=1)
    assert CaptionRewriter(down, tmp_path / "b").rewrite("s2", "template", "no_risk") == ("template",
                                                                                          "template-fallback")


def test_section_check():
    good = "#Scene description: a\n#Trajectory analysis: b\n#Trajectory risk: Risk: collision."
    assert keeps_sections_and_label(good, "collision")
    assert not keeps_sections_and_label(good, "no_risk")
    assert not keeps_sections_and_label(good.replace("#Trajectory analysis:", ""), "collision")
    assert keeps_sections_and_label(good.replace("collision", "illegal lane change"), "illegal_lane_change")


def test_event_times_are_the_times_of_the_poses_they_name(records):
    """A line crossing that ends at the last pose reads t = 3.0 s, not 3.1 s; times come from the t grid."""
    import numpy as np

    from drivemrp.render.sample_record import event_time_s

    future = np.round(np.arange(1, 31) * 0.1, 6)
    assert event_time_s("line", 30, future) == 3.0      # the crossing index counts t0 as 0
    assert event_time_s("line", 1, future) == 0.1
    assert event_time_s("collision", 29, future) == 3.0  # collision steps index the future poses
    assert event_time_s("drivable", 0, future) == 0.1 and event_time_s("line", -1, future) is None
    for record, facts in records:
        line = record["rules"]["line"]
        if line["crossed"]:
            ends_at = line["first_cross_step"]      # index into t0 + future poses
            assert line["first_cross_time_s"] == record["trajectory"]["t_s"][ends_at - 1]
            if record["label"] == "illegal_lane_change":
                assert f"t = {line['first_cross_time_s']:.1f} s" in template_caption(record, facts)


def test_an_agent_the_pictures_do_not_show_is_not_named_by_id(records):
    record, facts = next((r, f) for r, f in records if r["label"] == "collision")
    agent = dict(record["rules"]["collision"]["collision_agent"], visible_at_t0=False, x_m=None)
    hidden = {**record, "rules": {**record["rules"], "collision": {**record["rules"]["collision"],
                                                                    "collision_agent": agent}}}
    risk = template_caption(hidden, facts).split(SECTIONS[2])[1]
    assert "enters the scene after t0" in risk and str(agent["track_id"]) not in risk


def test_the_ego_speed_sentence_names_the_ego_and_articles_fit(records):
    from drivemrp.render.captions import describe_scene

    import random

    for record, facts in records[:20]:
        text = describe_scene({**facts, "road_type": "intersection scene"}, random.Random(record["id"]))
        assert "Its current speed" not in text and " a intersection" not in text
        assert "an intersection scene" in text


def test_locations_have_one_spelling():
    from drivemrp.sim.sources.locations import location_name

    assert [location_name(x) for x in ("PIT", "austin", "las_vegas", "us-nv-las-vegas-strip", "Palo Alto", "")] == [
        "pittsburgh", "austin", "las_vegas", "las_vegas", "palo_alto", ""]


def test_prompts_and_captions_follow_the_horizon(records, tmp_path):
    from drivemrp.prompts import horizon_words, risk_prompt
    from drivemrp.vlm.inputs import dataset_horizon_s

    assert [horizon_words(h) for h in (3.0, 2.5, 1.0)] == ["3 seconds", "2.5 seconds", "1 second"]
    assert "next 2 seconds" in risk_prompt(horizon_s=2.0) and "3 seconds" not in risk_prompt(horizon_s=2.0)
    record, facts = records[0]
    short = {**record, "trajectory": {**record["trajectory"], "t_s": record["trajectory"]["t_s"][:20]}}
    assert "2 seconds" in template_caption(short, facts) and "3 seconds" not in template_caption(short, facts)
    (tmp_path / "metadata.json").write_text(json.dumps({"horizon_s": 2.0}))
    assert dataset_horizon_s(tmp_path) == 2.0 and dataset_horizon_s(tmp_path / "none") == 3.0


def _verdict_analysis(record, facts):
    return template_caption(record, facts, "verdicts").split(SECTIONS[1])[1].split(SECTIONS[2])[0]


def test_verdict_analysis_words_follow_the_rule_values_not_the_label(records):
    """Each verdict word is checked against the record's rule values and the shipped thresholds (not the flags the
    caption reads): harsh braking = below the deceleration limit for at least the minimum duration, and so on."""
    rules_config = RulesConfig()
    seen = set()
    for record, facts in records:
        analysis = _verdict_analysis(record, facts)
        rules = record["rules"]
        longitudinal = rules["longitudinal"]
        harsh_braking = (longitudinal["peak_decel_mps2"] < rules_config.min_longitudinal_accel_mps2
                         and longitudinal["decel_over_s"] >= rules_config.accel_min_duration_s - 1e-6)
        harsh_accel = (longitudinal["peak_accel_mps2"] > rules_config.max_longitudinal_accel_mps2
                       and longitudinal["accel_over_s"] >= rules_config.accel_min_duration_s - 1e-6)
        assert ("brakes harshly" in analysis) == harsh_braking, analysis
        assert ("accelerates harshly" in analysis) == harsh_accel, analysis
        hits = rules["collision"]["collision"]
        assert ("It runs into" in analysis) == hits, analysis
        assert ("stays clear of every road user" in analysis) == (not rules["collision"]["any_contact"]), analysis
        crossed = rules["line"]["crossed"]
        assert (" across a " in analysis or "corner crosses a " in analysis) == crossed, analysis
        if crossed:
            assert rules["line"]["crossed_line"] in analysis
        assert ("crossing no solid line" in analysis) == (
            not crossed and not rules["drivable"]["departed"] and abs(record["features"]["final_lateral_offset_m"]) > 1)
        seen.update(k for k, v in {"harsh_braking": harsh_braking, "harsh_accel": harsh_accel, "hits": hits,
                                   "crossed": crossed, "clear": not rules["collision"]["any_contact"]}.items() if v)
    assert seen == {"harsh_braking", "harsh_accel", "hits", "crossed", "clear"}   # every verdict was exercised


def test_verdict_style_keeps_the_scene_and_risk_sections_and_the_label(records):
    for record, facts in records:
        numbers, verdicts = template_caption(record, facts, "numbers"), template_caption(record, facts)
        assert parse_risk_label(verdicts) == record["label"]
        assert numbers.split(SECTIONS[1])[0] == verdicts.split(SECTIONS[1])[0]
        assert numbers.split(SECTIONS[2])[1] == verdicts.split(SECTIONS[2])[1]
    with pytest.raises(ValueError, match="expected one of"):
        template_caption(records[0][0], records[0][1], "prose")


def test_not_at_fault_contact_is_said_as_such(records):
    record, facts = next((r, f) for r, f in records if r["rules"]["collision"]["collision_agent"])
    agent = record["rules"]["collision"]["collision_agent"]
    rear = {**record, "labels": {**record["labels"], "collision": False},
            "rules": {**record["rules"], "collision": {**record["rules"]["collision"], "collision": False,
                                                       "any_contact": True, "contact_class": "active_rear"}}}
    analysis = _verdict_analysis(rear, facts)
    assert "touches it from behind" in analysis and "It runs into" not in analysis
    assert str(agent["track_id"]) in analysis


def test_the_verdicts_read_back_from_a_caption_are_the_ones_written(records):
    for record, facts in records:
        read = read_verdicts(_verdict_analysis(record, facts))
        rules, flags = record["rules"], record["labels"]
        assert read["contact"] == ("hits" if flags["collision"] else
                                   "touched_not_at_fault" if rules["collision"]["any_contact"] else "clear")
        assert (read["braking"] == "harsh") == flags["abnormal_deceleration"]
        assert (read["acceleration"] == "harsh") == flags["abnormal_acceleration"]
        assert (read["lateral"] in ("across_illegal_line", "corner_over_illegal_line")) == rules["line"]["crossed"]
        assert set(read_verdicts(template_caption(record, facts, "numbers")).values()) <= {None, "in_lane"}


def test_no_caption_writes_a_sentence_twice(records):
    # predict --cut-repeats ends an answer at its first repeated sentence: that must never touch a caption.
    from drivemrp.render.captions import ANALYSIS_STYLES
    from drivemrp.sentences import cut_at_repeated_sentence

    for record, facts in records:
        for style in ANALYSIS_STYLES:
            caption = template_caption(record, facts, style)
            assert cut_at_repeated_sentence(caption) == (caption, False), caption
