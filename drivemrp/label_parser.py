"""Read the risk label out of a model's free-text answer.

The label is looked for in the ``#Trajectory risk:`` section (any case, with or
without the ``#``, markdown emphasis allowed); without that section, in the
whole answer. Synonyms count ("rear-end collision", "hard braking", "sudden
acceleration", "lane departure", "safe" ...); a negated mention ("no
collision", "not safe", "without braking hard") does not. When several labels
are mentioned, the first one wins. ``None`` means unparseable (scored as wrong).
"""

from __future__ import annotations

import re

_HEADER = re.compile(r"[#*\s]*trajectory\s+risk\s*[*]*\s*[:：-]\s*", re.IGNORECASE)
_NEXT_SECTION = re.compile(r"\n\s*#", re.DOTALL)
_NEGATION = re.compile(r"\b(no|not|non|without|free of|never|nor|isn't|is not|doesn't|does not|avoid(?:s|ed|ing)?)\b"
                       r"(?:\s+[\w-]+){0,2}\s*$", re.IGNORECASE)  # within two words, no punctuation between

_SYNONYMS: dict[str, list[str]] = {
    "collision": [r"collisions?", r"collid\w*", r"crash\w*", r"rear[- ]end\w*", r"impact\w*",
                  r"hit(?:s|ting)?\s+(?:the|a|an)\s+\w+", r"run(?:s|ning)?\s+into", r"bump(?:s|ing)?\s+into",
                  r"contact\s+with"],
    "abnormal_acceleration": [r"abnormal\s+accelerat\w*", r"(?:sudden|rapid|harsh|hard|aggressive|excessive|sharp|"
                              r"violent|strong)\s+accelerat\w*", r"accelerat\w*\s+(?:hard|sharply|suddenly|"
                              r"aggressively|abruptly|rapidly)", r"speed(?:s|ing)?\s+up\s+(?:sharply|suddenly|"
                              r"hard|rapidly|abruptly)", r"floor(?:s|ing)?\s+it"],
    "abnormal_deceleration": [r"abnormal\s+decelerat\w*", r"(?:sudden|rapid|harsh|hard|heavy|emergency|sharp|"
                              r"aggressive|excessive|abrupt)\s+(?:braking|brake|decelerat\w*|stop\w*)",
                              r"brak\w*\s+(?:hard|sharply|suddenly|abruptly|heavily)",
                              r"decelerat\w*\s+(?:hard|sharply|suddenly|abruptly|rapidly)",
                              r"slam\w*\s+on\s+the\s+brakes?"],
    "illegal_lane_change": [r"illegal\s+lane\s+chang\w*", r"improper\s+lane\s+chang\w*", r"lane\s+departure",
                            r"lane\s+violation", r"illegal\s+lane", r"cross\w*\s+(?:a|the)\s+(?:solid|double)",
                            r"(?:solid|double[- ]solid|double yellow)\s+(?:lane\s+)?line\s+cross\w*",
                            r"off[- ]road", r"leav\w*\s+the\s+(?:road|drivable\s+area|lane)",
                            r"out\s+of\s+the\s+drivable\s+area", r"road\s+edge"],
    "no_risk": [r"no[- ]risk", r"no\s+(?:obvious|apparent|significant|notable|evident|immediate)\s+risk",
                r"risk[- ]free", r"\bsafe(?:ly)?\b", r"low\s+risk", r"normal\s+driving", r"\bnone\b"],
}
_PATTERNS = [(label, re.compile(pattern, re.IGNORECASE)) for label, patterns in _SYNONYMS.items()
             for pattern in patterns]


def risk_section(text: str) -> str:
    """The text of the ``#Trajectory risk:`` section, or the whole text when there is none."""
    headers = list(_HEADER.finditer(text))
    if not headers:
        return text
    body = text[headers[-1].end():]  # the last such header: models sometimes restate the question first
    end = _NEXT_SECTION.search(body)
    return body[: end.start()] if end else body


def parse_risk_label(text: str) -> str | None:
    """The label name (``collision``, ``no_risk``, ...) the answer gives, or None."""
    if not text or not text.strip():
        return None
    section = risk_section(text)
    found: list[tuple[int, str]] = []
    for label, pattern in _PATTERNS:
        for match in pattern.finditer(section):
            before = section[max(0, match.start() - 40): match.start()]
            negated = bool(_NEGATION.search(before))
            if label == "no_risk" and match.group(0).lower().startswith(("no", "none")):
                negated = False  # "no risk" is itself the label
            if not negated:
                found.append((match.start(), label))
    if not found:
        return None
    return min(found)[1]
