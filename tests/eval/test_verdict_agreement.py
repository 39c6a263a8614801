"""Verdict agreement between generated and reference analyses, on hand-written texts."""

import pytest

from drivemrp.eval.verdict_agreement import RISKY_VERDICTS, analysis_section, verdict_agreement
from drivemrp.caption_format import VERDICT_WORDS

CLEAR = "It stays clear of every road user; the closest is vehicle 3, 4.0 m away."
HITS = "It runs into vehicle 3."
HARSH = "It brakes harshly, at up to 6.00 m/s²."
MILD = "It brakes within the limits, at up to 1.20 m/s²."


def caption(analysis: str, risk: str = "The risk is no risk.") -> str:
    return f"#Scene description: A road.\n#Trajectory analysis: {analysis}\n#Trajectory risk: {risk}\n"


def test_the_risky_verdicts_are_verdicts_the_captions_write():
    assert set(RISKY_VERDICTS) == set(VERDICT_WORDS)
    assert all(risky < set(VERDICT_WORDS[fact]) for fact, risky in RISKY_VERDICTS.items())


def test_the_analysis_section_is_cut_between_its_headers():
    assert analysis_section(caption("It stays in its lane.")).strip() == "It stays in its lane."
    assert analysis_section("no headers at all") == ""


def test_agreement_on_the_deciding_verdict_against_always_the_more_common_one():
    reference = {"a": caption(f"It stays in its lane. {HITS}"), "b": caption(f"{MILD} It stays in its lane. {CLEAR}"),
                 "c": caption(f"It stays in its lane. {CLEAR}"),
                 "d": caption(f"{HARSH} It stays in its lane. {CLEAR}")}
    generated = {"a": caption(f"It stays in its lane. {CLEAR}"), "b": caption(f"It stays in its lane. {CLEAR}"),
                 "c": caption(f"It stays in its lane. {HITS}"), "d": "an answer without sections"}
    result = verdict_agreement(generated, reference)
    assert result["contact"] == {"model": 0.5, "majority": 0.75, "risky_recall": 0.0, "risky_share": 0.25,
                                 "samples": 4}
    # b's mild braking left out is still "not harsh"; d's harsh braking missed
    assert result["braking"] == {"model": 0.75, "majority": 0.75, "risky_recall": 0.0, "risky_share": 0.25,
                                 "samples": 4}
    assert result["lateral"]["model"] == 1.0 and result["lateral"]["risky_recall"] is None
    generated["d"] = caption(f"{HARSH} It moves 3.0 m to the left, across a solid lane line. {CLEAR}")
    result = verdict_agreement(generated, reference)
    assert result["braking"]["risky_recall"] == 1.0 and result["lateral"]["model"] == pytest.approx(0.75)


def test_references_in_the_numbers_style_give_nothing():
    reference = {"a": caption("The plan slows down from 5.0 to 2.0 m/s. It stays in its lane. Its minimum distance "
                              "to any road user is 3.1 m (vehicle 2).")}
    assert verdict_agreement({"a": caption(CLEAR)}, reference) == {}
