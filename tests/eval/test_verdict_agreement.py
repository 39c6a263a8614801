"""Verdict agreement between generated and reference analyses, on hand-written texts."""

from drivemrp.eval.verdict_agreement import analysis_section, verdict_agreement

CLEAR = "It stays clear of every road user; the closest is vehicle 3, 4.0 m away."
HITS = "It runs into vehicle 3."


def caption(analysis: str, risk: str = "The risk is no risk.") -> str:
    return f"#Scene description: A road.\n#Trajectory analysis: {analysis}\n#Trajectory risk: {risk}\n"


def test_the_analysis_section_is_cut_between_its_headers():
    assert analysis_section(caption("It stays in its lane.")).strip() == "It stays in its lane."
    assert analysis_section("no headers at all") == ""


def test_agreement_per_fact_against_always_the_most_common_verdict():
    reference = {"a": caption(f"It stays in its lane. {HITS}"), "b": caption(f"It stays in its lane. {CLEAR}"),
                 "c": caption(f"It stays in its lane. {CLEAR}"),
                 "d": caption(f"It brakes harshly, at up to 6.00 m/s². It stays in its lane. {CLEAR}")}
    generated = {"a": caption(f"It stays in its lane. {CLEAR}"), "b": caption(f"It stays in its lane. {CLEAR}"),
                 "c": caption(f"It stays in its lane. {HITS}"), "d": "an answer without sections"}
    result = verdict_agreement(generated, reference)
    assert result["contact"] == {"model": 0.25, "majority": 0.75, "majority_verdict": "clear", "samples": 4}
    assert result["lateral"]["model"] == 0.75 and result["lateral"]["majority"] == 1.0
    assert result["braking"] == {"model": 0.0, "majority": 1.0, "majority_verdict": "harsh", "samples": 1}
    assert "acceleration" not in result              # no reference states it


def test_references_in_the_numbers_style_give_nothing():
    reference = {"a": caption("The plan slows down from 5.0 to 2.0 m/s. It stays in its lane. Its minimum distance "
                              "to any road user is 3.1 m (vehicle 2).")}
    assert verdict_agreement({"a": caption(CLEAR)}, reference) == {}
