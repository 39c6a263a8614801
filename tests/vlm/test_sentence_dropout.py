"""Training answers with sentences left out: what goes, what always stays, that the choice is fixed, and that the
split reader applies it to the training answers only."""

from __future__ import annotations

import json
import re

from hypothesis import given, settings
from hypothesis import strategies as st

from drivemrp.caption_format import SECTIONS
from drivemrp.fact_score import reference_facts
from drivemrp.label_parser import parse_risk_label
from drivemrp.vlm.inputs import InputConfig, read_split_rows
from drivemrp.vlm.sentence_dropout import drop_sentences

CAPTION = ("#Scene description: A straight road with 2 lanes. The speed limit is about 14 m/s (50 km/h). "
           "Around the ego, within 50 m: 8 vehicles.\n"
           "#Trajectory analysis: The plan slows down from 9.0 to 0.0 m/s. It brakes harshly, at up to 6.10 m/s². "
           "It stays in its lane.\n"
           "#Trajectory risk: It brakes beyond the comfort limit for 1.2 s. The risk is abnormal deceleration.\n")
BODY_SENTENCES = ["A straight road with 2 lanes.", "The speed limit is about 14 m/s (50 km/h).",
                  "Around the ego, within 50 m: 8 vehicles.", "The plan slows down from 9.0 to 0.0 m/s.",
                  "It brakes harshly, at up to 6.10 m/s².", "It stays in its lane."]
RISK_SECTION = CAPTION[CAPTION.index(SECTIONS[2]):]


def _ids(count: int) -> list[str]:
    return [f"procedural-s0-{k:07d}--abnormal_deceleration--c{k % 89:04d}" for k in range(count)]


def test_nothing_is_left_out_at_share_zero_and_everything_but_headers_and_risk_at_share_one():
    assert drop_sentences(CAPTION, "x", 0.0, 0) == CAPTION
    assert drop_sentences(CAPTION, "x", 1.0, 0) == "#Scene description:\n#Trajectory analysis:\n" + RISK_SECTION


def test_the_risk_section_and_the_headers_always_stay_and_kept_sentences_keep_their_order():
    for sample_id in _ids(300):
        answer = drop_sentences(CAPTION, sample_id, 0.5, seed=4)
        assert answer.endswith(RISK_SECTION)
        assert [answer.find(h) for h in SECTIONS] == sorted(answer.find(h) for h in SECTIONS)
        assert min(answer.find(h) for h in SECTIONS) == 0
        assert parse_risk_label(answer) == parse_risk_label(CAPTION)
        kept = [s for s in BODY_SENTENCES if s in answer]
        positions = [answer.index(s) for s in kept]
        assert positions == sorted(positions)
        # Nothing but whole sentences of the caption: the kept ones, the headers and the risk section.
        rest = answer
        for piece in [*kept, *SECTIONS[:2], RISK_SECTION]:
            rest = rest.replace(piece, "", 1)
        assert rest.strip() == ""


def test_each_sentence_goes_with_the_share_asked_for_independently_and_the_choice_is_fixed():
    ids = _ids(6000)
    for share in (0.2, 0.5):
        answers = [drop_sentences(CAPTION, i, share, seed=0) for i in ids]
        for sentence in BODY_SENTENCES:
            gone = sum(sentence not in a for a in answers) / len(ids)
            assert abs(gone - share) < 0.03                  # binomial sd at n=6000: < 0.007
        # Independent: the first two sentences go together about share² of the time.
        both = sum(BODY_SENTENCES[0] not in a and BODY_SENTENCES[1] not in a for a in answers) / len(ids)
        assert abs(both - share ** 2) < 0.03
        assert answers == [drop_sentences(CAPTION, i, share, seed=0) for i in ids]
    assert [drop_sentences(CAPTION, i, 0.5, 1) for i in ids] != [drop_sentences(CAPTION, i, 0.5, 0) for i in ids]


def test_a_caption_without_the_three_headers_in_order_comes_back_whole():
    for caption in ("The risk is collision.", RISK_SECTION,
                    "#Trajectory analysis: It stays in its lane.\n#Scene description: A road.\n" + RISK_SECTION):
        assert drop_sentences(caption, "x", 0.9, 0) == caption


@settings(max_examples=150, deadline=None)
@given(sample_id=st.text(min_size=1, max_size=30), share=st.floats(0.0, 0.9), seed=st.integers(0, 2**31 - 1))
def test_a_shortened_answer_states_no_fact_the_whole_one_does_not(sample_id, share, seed):
    answer = drop_sentences(CAPTION, sample_id, share, seed)
    assert set(re.findall(r"\d+(?:\.\d+)?", answer)) <= set(re.findall(r"\d+(?:\.\d+)?", CAPTION))
    assert len(answer) <= len(CAPTION)


def test_the_split_reader_shortens_training_answers_and_their_facts_stay_true(dataset_dir):
    records = {r["id"]: r for r in map(json.loads, (dataset_dir / "train.jsonl").read_text().splitlines())}
    whole = {r["id"]: r for r in read_split_rows(dataset_dir, "train", InputConfig())}
    shortened = read_split_rows(dataset_dir, "train", InputConfig(), sentence_dropout=0.5, seed=2)
    assert {r["id"] for r in shortened} == set(whole)
    changed = 0
    for row in shortened:
        answer = row["messages"][1]["content"][0]["text"]
        caption = whole[row["id"]]["messages"][1]["content"][0]["text"]
        assert row["messages"][0] == whole[row["id"]]["messages"][0]          # the same prompt and pictures
        assert parse_risk_label(answer) == parse_risk_label(caption) == records[row["id"]]["label"]
        changed += answer != caption
        record = json.loads((dataset_dir / "train" / row["id"] / "trajectory.json").read_text())
        # What the shorter answer states is a subset of what the whole one does (the fact score's own reading).
        assert set(reference_facts(answer, record)) <= set(reference_facts(caption, record))
    assert changed > len(shortened) // 2
