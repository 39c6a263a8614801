"""Degenerate answers: a generated text that repeats one sentence over and over ("The ego's 1. The ego's 1. ...")
is what an undertrained or badly decoded model writes; the report counts them beside the label metrics, since
ROUGE still gives such a text credit for the words it repeats."""

from __future__ import annotations

from collections import Counter

from drivemrp.sentences import sentences

DEGENERATE_REPEATS = 3   # a sentence written this many times or more makes the answer degenerate


def most_repeated_sentence_count(text: str) -> int:
    """How often the text's most frequent sentence occurs (0 for a text without one)."""
    counts = Counter(sentences(text))
    return max(counts.values(), default=0)


def is_degenerate(text: str) -> bool:
    return most_repeated_sentence_count(text) >= DEGENERATE_REPEATS
