"""How often a model's trajectory analysis states the reference's verdicts (``dataset.caption_analysis=verdicts``).

Under that caption style the label follows from the analysis's verdict words (harsh braking, an illegal line
crossed, a road user hit), so the words a model writes are where it reads the pictures right or wrong. Per fact,
the share of samples whose generated verdict equals the reference's, beside what always writing the reference's
most common verdict would score: a model at that floor has not read the fact off the pictures at all.
"""

from __future__ import annotations

from collections import Counter

from drivemrp.render.captions import SECTIONS, VERDICT_WORDS, read_verdicts


def analysis_section(answer: str) -> str:
    """The text between ``#Trajectory analysis:`` and ``#Trajectory risk:`` ('' without the header)."""
    if SECTIONS[1] not in answer:
        return ""
    return answer.split(SECTIONS[1], 1)[1].split(SECTIONS[2], 1)[0]


def verdict_agreement(generated: dict[str, str], reference: dict[str, str]) -> dict[str, dict]:
    """Args: sample id -> generated answer; sample id -> reference caption (the ids of ``generated`` are scored).
    Returns fact -> {"model": share, "majority": share, "majority_verdict": str, "samples": n}, over the samples
    whose reference states that fact; {} when no reference is in the verdict style."""
    out = {}
    references = {k: read_verdicts(analysis_section(reference[k])) for k in generated}
    # The contact sentence closes every verdict-style analysis; a numbers-style one may still say "It stays in its
    # lane", which alone does not make it verdict style.
    references = {k: verdicts for k, verdicts in references.items() if verdicts["contact"] is not None}
    answers = {k: read_verdicts(analysis_section(text)) for k, text in generated.items()}
    for fact in VERDICT_WORDS:
        stated = [k for k, verdicts in references.items() if verdicts[fact] is not None]
        if not stated:
            continue
        counts = Counter(references[k][fact] for k in stated)
        common, common_count = counts.most_common(1)[0]
        out[fact] = {"model": sum(answers[k][fact] == references[k][fact] for k in stated) / len(stated),
                     "majority": common_count / len(stated), "majority_verdict": common, "samples": len(stated)}
    return out
