"""How often a model's trajectory analysis states the reference's verdicts (``dataset.caption_analysis=verdicts``).

Under that caption style the label follows from the analysis's verdict words (harsh braking, an illegal line
crossed, a road user hit), so the words a model writes are where it reads the pictures right or wrong. Per fact,
the decision a label rests on (harsh or not, an illegal crossing or not, a road user hit or not; a missing
sentence counts as "not"): the share of samples where the model's decision is the reference's, beside what
always answering the more common decision scores, and the share of the risky cases the model names. A model at
that floor with no risky case named has not read the fact off the pictures at all.
"""

from __future__ import annotations

from drivemrp.caption_format import SECTIONS, read_verdicts

# Per fact, the verdicts that make it risky (the rest, and no sentence at all, are "not").
RISKY_VERDICTS = {
    "braking": {"harsh"},
    "acceleration": {"harsh"},
    "lateral": {"across_illegal_line", "corner_over_illegal_line", "off_drivable_area"},
    "contact": {"hits"},
}


def analysis_section(answer: str) -> str:
    """The text between ``#Trajectory analysis:`` and ``#Trajectory risk:`` ('' without the header)."""
    if SECTIONS[1] not in answer:
        return ""
    return answer.split(SECTIONS[1], 1)[1].split(SECTIONS[2], 1)[0]


def verdict_agreement(generated: dict[str, str], reference: dict[str, str]) -> dict[str, dict]:
    """Args: sample id -> generated answer; sample id -> reference caption (the ids of ``generated`` are scored).
    Returns fact -> {"model", "majority", "risky_recall", "risky_share", "samples"} (shares; ``risky_recall`` None
    where no reference case is risky); {} when no reference is in the verdict style."""
    references = {k: read_verdicts(analysis_section(reference[k])) for k in generated}
    # The contact sentence closes every verdict-style analysis; a numbers-style one may still say "It stays in its
    # lane", which alone does not make it verdict style.
    references = {k: verdicts for k, verdicts in references.items() if verdicts["contact"] is not None}
    if not references:
        return {}
    answers = {k: read_verdicts(analysis_section(generated[k])) for k in references}
    out = {}
    for fact, risky in RISKY_VERDICTS.items():
        truth = [references[k][fact] in risky for k in references]
        said = [answers[k][fact] in risky for k in references]
        positives = sum(truth)
        out[fact] = {"model": sum(t == s for t, s in zip(truth, said)) / len(truth),
                     "majority": max(positives, len(truth) - positives) / len(truth),
                     "risky_recall": (sum(t and s for t, s in zip(truth, said)) / positives) if positives else None,
                     "risky_share": positives / len(truth), "samples": len(truth)}
    return out
