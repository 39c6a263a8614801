"""The caption's shape, which every stage after ``render`` reads: its three section headers, and the verdict
words of the ``verdicts`` analysis with their reader.

``render`` writes captions in this shape (:mod:`drivemrp.render.captions`); ``vlm`` finds the risk section to
weight or complete it; ``eval`` reads a model's verdicts back; ``review`` keeps an edited caption in it.
"""

from __future__ import annotations

SECTIONS = ("#Scene description:", "#Trajectory analysis:", "#Trajectory risk:")

# The ``verdicts`` analysis's words, by fact and verdict: the writer below says them, :func:`read_verdicts` finds
# them again in a model's answer.
VERDICT_WORDS = {
    "braking": {"harsh": "It brakes harshly", "within_limits": "It brakes within the limits"},
    "acceleration": {"harsh": "It accelerates harshly", "within_limits": "It accelerates within the limits"},
    "lateral": {"across_illegal_line": ", across a ", "corner_over_illegal_line": "a corner crosses a ",
                "off_drivable_area": "It leaves the drivable area",
                "legal_move": "crossing no solid line and no road edge", "in_lane": "It stays in its lane"},
    "contact": {"hits": "It runs into ", "touched_not_at_fault": " touches it ",
                "clear": "It stays clear of every road user"},
}


def section_starts(text: str) -> list[int] | None:
    """Offsets of the three :data:`SECTIONS` headers in ``text``, or None when one is missing or they are out of
    order."""
    starts = [text.find(header) for header in SECTIONS]
    if min(starts) < 0 or starts != sorted(starts):
        return None
    return starts


def read_verdicts(analysis: str) -> dict[str, str | None]:
    """The verdict per fact (``VERDICT_WORDS`` keys) found in a ``verdicts``-style analysis text, None where the
    text says none (no braking sentence, or an answer in another style). The first verdict found wins."""
    found = {}
    for fact, verdicts in VERDICT_WORDS.items():
        hits = [(analysis.find(words), verdict) for verdict, words in verdicts.items() if words in analysis]
        found[fact] = min(hits)[1] if hits else None
    return found
