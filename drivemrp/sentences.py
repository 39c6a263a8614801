"""Sentences of an answer text, and the cut of an answer where it starts a loop.

A caption (and so a trained answer) never writes the same sentence twice, so a sentence written a second
time is where a greedy decoder entered a loop ("The risk is collision. The risk is collision. ...").
The metric counts such answers (``eval.repetition``); ``predict --cut-repeats`` ends each answer before
the first repeated sentence and marks it (``cut_at_repeat``), so the report says how many were cut.
"""

from __future__ import annotations

import re

# A sentence ends after . ! or ? followed by whitespace, or at a line break (each caption section is a line).
_SENTENCE_END = re.compile(r"(?<=[.!?])\s+|\n+")


def sentence_spans(text: str) -> list[tuple[int, int]]:
    """``(start, end)`` character offsets of each non-empty sentence of ``text``, in order."""
    ends = [(separator.start(), separator.end()) for separator in _SENTENCE_END.finditer(text)]
    spans: list[tuple[int, int]] = []
    start = 0
    for end, next_start in [*ends, (len(text), len(text))]:
        part = text[start:end]
        if part.strip():
            spans.append((start + len(part) - len(part.lstrip()), end))
        start = next_start
    return spans


def normalised(sentence: str) -> str:
    """Whitespace collapsed: the same words with other spacing are the same sentence."""
    return " ".join(sentence.split())


def sentences(text: str) -> list[str]:
    """The text's sentences, whitespace-normalised, empty ones dropped."""
    return [normalised(text[start:end]) for start, end in sentence_spans(text)]


def cut_at_repeated_sentence(text: str) -> tuple[str, bool]:
    """``(text up to the first sentence it already wrote, whether it was cut)``; a text that repeats no
    sentence comes back unchanged."""
    seen: set[str] = set()
    for start, end in sentence_spans(text):
        sentence = normalised(text[start:end])
        if sentence in seen:
            return text[:start].rstrip(), True
        seen.add(sentence)
    return text, False
