"""Read the factual claims out of an answer's scene description, trajectory analysis and risk sections.

A claim is one checkable statement: a number with its unit placed on the quantity it belongs to ("the ego
currently moves at 7.9 m/s" -> ``ego_speed`` 7.9), a road user named by type and id in a role ("the closest
is vehicle 4" -> ``closest_agent``), a count ("15 vehicles" -> ``count:vehicle``) or a verdict in words ("it
brakes harshly" -> ``braking`` harsh). The reader works clause by clause (sentences, split again at
semicolons) and places each quantity by the words of its own clause, so it reads the template wording and
free rewordings alike ("metres per second", "km/h", "after 1.2 seconds", "the nearest road user").

A number it cannot place becomes an ``unplaced`` claim: the fact score counts it as made and not true, so
an answer cannot gain precision by writing numbers the reader does not understand.
"""

from __future__ import annotations

import dataclasses
import re

from drivemrp.caption_format import SECTIONS

SECTION_NAMES = ("scene", "analysis", "risk")

# Kinds whose truth is the scene at t0 (the record's ``scene_facts``); the others come from the rules.
SCENE_KINDS = frozenset({"road_type", "lanes_ego", "lanes_oncoming", "speed_limit", "count", "count_radius",
                         "lead_agent",
                         "lead_gap", "lead_speed", "pedestrian_agent", "pedestrian_distance", "pedestrian_side",
                         "pedestrian_lateral", "traffic_light", "ego_speed"})


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim. ``kind``: what it is about (``SCENE_KINDS``, the plan's kinds, or ``unplaced``); ``value``:
    a float in SI units (m, m/s, m/s², s), an int (counts), a ``(type, track_id or None)`` pair for a road
    user, or a word; ``subject``: the road-user type a count is of, else ""; ``text``: the words read;
    ``section``: ``scene``, ``analysis``, ``risk`` or ``any`` (an answer without section headers)."""

    kind: str
    value: object
    text: str
    section: str
    subject: str = ""

    @property
    def key(self) -> str:
        """The fact it states: ``kind``, or ``kind:subject`` for counts (one fact per road-user type)."""
        return f"{self.kind}:{self.subject}" if self.subject else self.kind


_NUMBER = r"(?<![\w.])-?\d+(?:\.\d+)?(?![\w.]*\d)"
_WORD_NUMBERS = {"no": 0, "zero": 0, "one": 1, "a single": 1, "single": 1, "two": 2, "three": 3, "four": 4,
                 "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10, "eleven": 11, "twelve": 12}
_COUNT = r"(\d+|" + "|".join(sorted(_WORD_NUMBERS, key=len, reverse=True)) + r")"
_UNITS = (  # longest spellings first: "m/s²" must not be read as "m/s" then "²"
    ("accel", r"m\s*/\s*s\s*(?:²|\^\s*2|2)|m\s*s\s*-\s*2|(?:metres|meters|metre|meter)\s+per\s+second\s+squared"),
    ("kmh", r"km\s*/\s*h|kph|kmh|(?:kilometres|kilometers)\s+(?:per|an|a)\s+hour"),
    ("speed", r"m\s*/\s*s|mps|(?:metres|meters|metre|meter)\s+(?:per|a)\s+second"),
    ("time", r"seconds|second|secs|sec|s"),
    ("distance", r"metres|meters|metre|meter|m"),
)
_QUANTITY = re.compile(rf"({_NUMBER})\s*(" + "|".join(f"(?P<{name}>{pattern})" for name, pattern in _UNITS)
                       + r")(?![A-Za-z/²^])", re.IGNORECASE)
_BARE_NUMBER = re.compile(_NUMBER)
_FROM_TO_SPEED = re.compile(rf"from\s+({_NUMBER})\s*(?:m\s*/\s*s|(?:metres|meters)\s+per\s+second)?\s+"
                            rf"(?:down\s+|up\s+)?to\s+({_NUMBER})\s*(?:m\s*/\s*s|(?:metres|meters)\s+per\s+second)",
                            re.IGNORECASE)

_AGENT_TYPES = {"vehicle": "vehicle", "car": "vehicle", "truck": "vehicle", "pedestrian": "pedestrian",
                "cyclist": "cyclist", "bicycle": "cyclist", "bike": "cyclist", "static object": "static object",
                "object": "object", "road user": None}
_TYPE_WORDS = "|".join(sorted(_AGENT_TYPES, key=len, reverse=True))
_AGENT_ID = re.compile(rf"\b({_TYPE_WORDS})\s*(?:\(\s*)?(?:#|no\.\s*|number\s+|id\s*)?(\d+)\b(?:\s*\))?",
                       re.IGNORECASE)
_BARE_ID = re.compile(r"\b(?:id|track)\s*#?\s*(\d+)\b", re.IGNORECASE)
_LATER_AGENT = re.compile(rf"\b(?:an?|the)\s+({_TYPE_WORDS})\s+that\s+enters", re.IGNORECASE)
_COUNTED = re.compile(rf"\b{_COUNT}\s+(?:other\s+)?(vehicles?|cars?|pedestrians?|cyclists?|bicycles?|"
                      rf"static\s+objects?)\b", re.IGNORECASE)
_LANES = re.compile(rf"\b{_COUNT}\s+(oncoming\s+)?lanes?\b", re.IGNORECASE)
_RADIUS = re.compile(rf"\bwithin\s+({_NUMBER})\s*(?:m|metres|meters)\b", re.IGNORECASE)
_NO_ROAD_USERS = re.compile(r"\bno\s+(?:other\s+)?road\s+users\b|\broad\s+around\s+the\s+ego\s+is\s+empty|"
                            r"\bno\s+other\s+traffic\b|\bno\s+traffic\b", re.IGNORECASE)

_CUES = {
    "lead": r"\blead(?:s|ing)?\b|\bfollow(?:s|ing)?\b|\bin\s+front\b|\bahead\s+in\s+the\s+(?:ego|same)\s+lane",
    "pedestrian": r"\bpedestrian",
    "current": r"\bcurrent(?:ly)?\b|\bright\s+now\b|\bat\s+present\b|\bpresently\b|\bnow\b|\bat\s+t0\b",
    "limit": r"\blimit",
    "brake": r"\bbrak|decelerat",
    "accel": r"(?<!de)accelerat|\bspeeds?\s+up",
    "touch": r"\btouch",
    "closest": r"\bclosest\b|\bnearest\b|\bminimum\s+distance|\bmin\.?\s+distance|\bsmallest\s+distance|"
               r"\bcomes\s+within\b|\bpasses\s+within\b|\bclosest\s+approach",
    "collision": r"\bruns?\s+into\b|\bran\s+into\b|\bdrives?\s+into\b|\bcollid|\bcollision\b|\bcrash|"
                 r"\bcontact\b|\breach(?:es)?\b|\bhits?\b|\bstrikes?\b|\bimpact",
    "drivable": r"\bdrivable\b|\boff\s+the\s+road\b|\boff-road\b",
    "line": r"\bcross|\bcuts?\s+across|\bacross\b",
    "lateral": r"\bshift|\bmoves?\b|\bmoving\b|\bdrifts?\b|\blateral|\blane\s+cent|\boffset|\bveers?\b",
    "horizon": r"\bnext\b|\bwithin\b|\bover\b|\bhorizon\b|\bplan(?:'s|ned)?\b|\btrajectory\b|\bfor\b",
    "steady": r"\bhold|\bsteady\b|\bkeeps?\b|\bconstant\b|\bmaintain|\bnear\b|\babout\b|\baround\b|\bunchanged\b",
}
_CUE = {name: re.compile(pattern, re.IGNORECASE) for name, pattern in _CUES.items()}
_NEGATED = re.compile(r"\b(?:no|not|never|without|nor|neither|nobody)\b(?:\s+[\w-]+){0,2}\s*$", re.IGNORECASE)

_VERDICTS = (  # (kind, value, pattern): verdicts in words, each checked against a rule flag
    ("braking", "harsh", r"\bbrak(?:es|ing|e)?\s+(?:harshly|hard|heavily|sharply|abruptly)|\b(?:harsh|hard|heavy|sharp|"
                         r"emergency)\s+brak|\bbrak\w*\s+beyond\s+the\s+comfort|\bdecelerat\w*\s+(?:peaks?|is)\s+"
                         r"(?:severe|excessive)|\bstays?\s+severe"),
    ("braking", "within_limits", r"\bbrak\w*\s+within\s+(?:the\s+)?(?:limits|comfort)|\b(?:gentle|gently|"
                                 r"comfortabl\w*|moderate\w*)\s+brak|\bbrakes?\s+(?:gently|comfortably|moderately)"),
    ("acceleration", "harsh", r"(?<!de)accelerates?\s+(?:harshly|hard|sharply|aggressively|abruptly)|\b(?:harsh|"
                              r"hard|sharp|aggressive)\s+accelerat|(?<!de)accelerat\w*\s+above\s+the\s+comfort|"
                              r"\bstays?\s+excessive"),
    ("acceleration", "within_limits", r"(?<!de)accelerat\w*\s+within\s+(?:the\s+)?(?:limits|comfort)|\b(?:gentle|"
                                      r"gently|comfortabl\w*|moderate\w*)\s+accelerat"),
    ("contact", "touched", r"\btouch(?:es|ed)?\s+(?:it|the\s+ego)"),
    ("contact", "no_hit", r"\b(?:plan|ego)\s+itself\s+hits\s+nobody|\bhits\s+nobody\b|\bhits\s+no\s+one\b"),
    ("contact", "clear", r"\bstays?\s+clear\s+of\s+(?:every|all|any)|\bclear\s+of\s+(?:every|all)\s+road\s+users?|"
                         r"\bno\s+contact\s+with\s+any"),
    ("contact", "hit", r"\bruns?\s+into\b|\bran\s+into\b|\bdrives?\s+into\b|\bcollides?\s+with\b|\bcrash\w*\s+"
                       r"into\b|\bmakes?\s+contact\s+with\b|\breach(?:es)?\s+(?:the\s+)?(?:vehicle|pedestrian|"
                       r"cyclist|static|object|an?\s+)|\bhits?\s+(?!nobody|no\s+one|nothing|the\s+ego|it\b)\w"),
    ("lane_keeping", "in_lane", r"\b(?:stays?|keeps?|remains?)\s+(?:in|to|within)\s+(?:its|the\s+ego's|the)\s+"
                                r"(?:own\s+)?lane\b|\bkeeps?\s+its\s+lane\b"),
    ("departed", True, r"\bleaves?\s+the\s+drivable\s+area|\b(?:goes|runs|drives)\s+[\d.]+\s*m\s+off\s+the\s+"
                       r"drivable|\boff\s+the\s+drivable\s+area"),
    ("line_crossed", "none", r"\bcross\w*\s+no\s+(?:solid\s+)?line|\bno\s+solid\s+line\s+and\s+no\s+road\s+edge"),
)
_VERDICT_PATTERNS = [(kind, value, re.compile(pattern, re.IGNORECASE)) for kind, value, pattern in _VERDICTS]
_LINE_TYPES = (("double solid line", r"double[\s-]+solid|double\s+yellow"), ("solid lane line", r"solid"),
               ("dashed lane line", r"dashed|broken"), ("road edge", r"road\s+edge|kerb|curb"),
               ("stop line", r"stop\s+line"), ("virtual line", r"virtual\s+line"))
_LINE_PHRASE = re.compile(r"\b(?:a|the)\s+((?:double[\s-]+)?(?:solid|dashed|broken|virtual|stop)(?:\s+lane)?\s+line|"
                          r"road\s+edge|double\s+yellow(?:\s+line)?)", re.IGNORECASE)
_LIGHT = re.compile(r"\b(green|red|yellow|amber)\b", re.IGNORECASE)
_ROAD_WORDS = ("straight", "curved", "two-way", "one-way", "intersection", "four-way", "signalised", "on-ramp",
               "merge", "roundabout")
_ROAD_WORD = re.compile(r"\b(" + "|".join(re.escape(w) for w in _ROAD_WORDS) + r")\b", re.IGNORECASE)
_CLAUSE_END = re.compile(r"(?<=[.!?;])\s+|\n+")
_HEADERS = [re.compile(r"[#*\s]*" + re.escape(s.lstrip("#").rstrip(":")) + r"\s*[*]*\s*:", re.IGNORECASE)
            for s in SECTIONS]
NAME_MARK = "the named road"


def split_sections(text: str) -> list[tuple[str, str]]:
    """``[(section name, text)]`` in the answer's order; an answer without the headers is one ``any`` part."""
    found = []
    for name, header in zip(SECTION_NAMES, _HEADERS):
        match = header.search(text)
        if match:
            found.append((match.start(), match.end(), name))
    if not found:
        return [("any", text)]
    found.sort()
    return [(name, text[end: found[k + 1][0] if k + 1 < len(found) else len(text)])
            for k, (_, end, name) in enumerate(found)]


def _count(word: str) -> int:
    word = word.lower()
    return int(word) if word.isdigit() else _WORD_NUMBERS[word]


def _agent_type(word: str | None) -> str | None:
    return None if word is None else _AGENT_TYPES[" ".join(word.lower().split())]


class _Clause:
    """One clause being read: its text, section, which words it holds, and what of it is already read."""

    def __init__(self, text: str, section: str):
        self.text, self.section = text, section
        self.taken = [False] * len(text)
        self.cues = {name: bool(pattern.search(text)) for name, pattern in _CUE.items()}
        self.claims: list[Claim] = []

    def free(self, start: int, end: int) -> bool:
        return not any(self.taken[start:end])

    def take(self, start: int, end: int) -> None:
        self.taken[start:end] = [True] * (end - start)

    def add(self, kind: str, value, start: int, end: int, subject: str = "") -> None:
        self.claims.append(Claim(kind, value, self.text[start:end], self.section, subject))
        self.take(start, end)

    def negated_before(self, start: int) -> bool:
        return bool(_NEGATED.search(self.text[max(0, start - 30): start]))

    @property
    def in_scene(self) -> bool:
        return self.section in ("scene", "any") and not (self.section == "any" and self.plan_words)

    @property
    def in_plan(self) -> bool:
        return self.section in ("analysis", "risk", "any")

    @property
    def plan_words(self) -> bool:
        return bool(re.search(r"\bplan|\btrajectory\b|\bit\s+(?:brakes|accelerates|moves|stays)", self.text, re.I))


def _read_agents(c: _Clause) -> None:
    refs = [(m.start(), m.end(), _agent_type(m.group(1)), int(m.group(2))) for m in _AGENT_ID.finditer(c.text)]
    for m in _BARE_ID.finditer(c.text):  # "(id 18)" names the clause's typed road user
        if c.free(m.start(), m.end()) and not any(s <= m.start() < e for s, e, _, _ in refs):
            before = list(re.finditer(_TYPE_WORDS, c.text[: m.start()], re.IGNORECASE))
            refs.append((m.start(), m.end(), _agent_type(before[-1].group(0)) if before else None, int(m.group(1))))
    for m in _LATER_AGENT.finditer(c.text):
        refs.append((m.start(), m.end(), _agent_type(m.group(1)), None))
    for start, end, kind_of, track in sorted(refs):
        if not c.free(start, end):
            continue
        if c.in_scene and (c.cues["pedestrian"] and kind_of in ("pedestrian", None)):
            role = "pedestrian_agent"
        elif c.in_scene and c.cues["lead"]:
            role = "lead_agent"
        elif c.in_plan and c.cues["touch"]:
            role = "collision_agent"
        elif c.in_plan and c.cues["closest"]:
            role = "closest_agent"
        elif c.in_plan and c.cues["collision"] and not c.negated_before(start):
            role = "collision_agent"
        else:
            role = "unplaced"
        c.add(role, (kind_of, track), start, end)


def _read_counts(c: _Clause) -> None:
    if not c.in_scene:
        return
    for m in _LANES.finditer(c.text):
        if c.free(m.start(), m.end()):
            c.add("lanes_oncoming" if m.group(2) else "lanes_ego", _count(m.group(1)), m.start(), m.end())
    for m in _COUNTED.finditer(c.text):
        if c.free(m.start(), m.end()) and not c.text[m.end():m.end() + 1].isdigit():
            word = m.group(2).lower().rstrip("s").replace("car", "vehicle").replace("bicycle", "cyclist")
            c.add("count", _count(m.group(1)), m.start(), m.end(), subject=" ".join(word.split()))
    for m in _NO_ROAD_USERS.finditer(c.text):
        if c.free(m.start(), m.end()):
            c.add("count", 0, m.start(), m.end(), subject="all")
    for m in _RADIUS.finditer(c.text):  # "within 50 m": the distance the counts are over
        if any(cl.kind == "count" for cl in c.claims) or _NO_ROAD_USERS.search(c.text):
            c.add("count_radius", float(m.group(1)), m.start(), m.end())


def _place_speed(c: _Clause) -> str:
    if c.in_scene and c.cues["limit"]:
        return "speed_limit"
    if c.in_scene and c.cues["lead"]:
        return "lead_speed"
    if c.in_scene and (c.cues["current"] or re.search(r"\bego\b", c.text, re.I)):
        return "ego_speed"
    if c.in_plan and c.cues["steady"]:
        return "plan_speed_steady"
    return "unplaced"


def _place_distance(c: _Clause) -> str:
    if c.in_scene and c.cues["pedestrian"]:
        return "pedestrian_distance"
    if c.in_scene and c.cues["lead"]:
        return "lead_gap"
    if c.in_plan and c.cues["drivable"]:
        return "departure_m"
    if c.in_plan and (c.cues["closest"] or re.search(r"\baway\b", c.text, re.I)):
        return "closest_distance"
    if c.in_plan and c.cues["lateral"] and re.search(r"\b(?:left|right)\b", c.text, re.I):
        return "lateral_offset"
    return "unplaced"


def _place_time(c: _Clause, start: int) -> str:
    before = c.text[max(0, start - 14): start].lower()
    if re.search(r"\b(?:for|lasting|during)\s+(?:about\s+|roughly\s+|some\s+)?$", before):
        if c.cues["brake"]:
            return "decel_over_s"
        if c.cues["accel"]:
            return "accel_over_s"
    if c.in_plan and c.cues["drivable"]:
        return "departure_time"
    if c.in_plan and c.cues["closest"]:
        return "closest_time"
    if c.in_plan and c.cues["collision"] and not _NEGATED.search(c.text[:start]):
        return "collision_time"
    if c.in_plan and c.cues["line"]:
        return "line_cross_time"
    speed_clause = any(cl.kind.startswith("plan_speed") for cl in c.claims)  # "speeds up from a to b within 3 s"
    if c.in_plan and c.cues["horizon"] and (speed_clause or not (c.cues["brake"] or c.cues["accel"])):
        return "horizon"
    return "unplaced"


def _read_quantities(c: _Clause) -> None:
    for m in _FROM_TO_SPEED.finditer(c.text):
        if c.in_plan and c.free(m.start(), m.end()):
            c.add("plan_speed_start", float(m.group(1)), m.start(1), m.end(1))
            c.add("plan_speed_end", float(m.group(2)), m.start(2), m.end())
            c.take(m.start(), m.end())
    for m in _QUANTITY.finditer(c.text):
        if not c.free(m.start(), m.end()):
            continue
        value = float(m.group(1))
        if m.group("accel"):
            kind = ("peak_decel" if c.cues["brake"] else "peak_accel" if c.cues["accel"] else "unplaced")
            value = abs(value)
        elif m.group("kmh") or m.group("speed"):
            kind = _place_speed(c)
            value = value / 3.6 if m.group("kmh") else value
        elif m.group("time"):
            kind = _place_time(c, m.start())
        else:
            kind = _place_distance(c)
            if kind == "lateral_offset":
                side = re.search(r"\b(left|right)\b", c.text[m.end():], re.I) or re.search(
                    r"\b(left|right)\b", c.text, re.I)
                value = value if side.group(1).lower() == "left" else -value
            if kind in ("lead_gap", "closest_distance", "pedestrian_distance", "departure_m"):
                value = abs(value)
        c.add(kind, value, m.start(), m.end())


def _read_words(c: _Clause) -> None:
    """Verdicts, line types, the light, the pedestrian's side and the road layout: claims without numbers."""
    if c.in_plan:
        for kind, value, pattern in _VERDICT_PATTERNS:
            for m in pattern.finditer(c.text):
                if not c.negated_before(m.start()) and not any(cl.kind == kind for cl in c.claims):
                    c.claims.append(Claim(kind, value, m.group(0), c.section))
        if c.cues["line"] and not any(cl.kind == "line_crossed" for cl in c.claims):
            for m in _LINE_PHRASE.finditer(c.text):
                if not c.negated_before(m.start()):
                    phrase = m.group(1).lower()
                    line = next(name for name, pattern in _LINE_TYPES if re.search(pattern, phrase))
                    c.claims.append(Claim("line_crossed", line, m.group(0), c.section))
                    break
    if c.in_scene:
        if re.search(r"\blight\b|\bsignal\b", c.text, re.I):
            m = _LIGHT.search(c.text)
            if m:
                c.claims.append(Claim("traffic_light", m.group(1).lower().replace("amber", "yellow"), m.group(0),
                                      c.section))
        if c.cues["pedestrian"] and any(cl.kind in ("pedestrian_agent", "pedestrian_distance") for cl in c.claims):
            side = re.search(r"\b(ahead|behind|in\s+front)\b", c.text, re.I)
            if side:
                c.claims.append(Claim("pedestrian_side", "behind" if side.group(1).lower() == "behind" else "ahead",
                                      side.group(0), c.section))
            lateral = re.search(r"\b(left|right)\b", c.text, re.I)
            if lateral:
                c.claims.append(Claim("pedestrian_lateral", lateral.group(1).lower(), lateral.group(0), c.section))
        words = sorted({w.lower() for w in _ROAD_WORD.findall(c.text)})
        named = NAME_MARK in c.text
        if (words or named) and not c.cues["pedestrian"] and not c.cues["lead"]:
            c.claims.append(Claim("road_type", (tuple(words), named), c.text.strip(), c.section))


def _read_unplaced(c: _Clause) -> None:
    for m in _BARE_NUMBER.finditer(c.text):
        if c.free(m.start(), m.end()):
            c.add("unplaced", float(m.group(0)), m.start(), m.end())


def read_claims(text: str, names: tuple[str, ...] = ()) -> list[Claim]:
    """Every claim of ``text`` in reading order. ``names``: the scene's own names (its road type and location
    as the record spells them, which may hold digits, e.g. a CommonRoad scenario id); each occurrence reads
    as a claim naming the road, not as loose numbers."""
    for name in sorted((n for n in names if n), key=len, reverse=True):
        text = re.sub(re.escape(name), NAME_MARK, text, flags=re.IGNORECASE)
    claims: list[Claim] = []
    for section, body in split_sections(text):
        for part in _CLAUSE_END.split(body):
            if not part.strip():
                continue
            clause = _Clause(part, section)
            _read_agents(clause)
            _read_counts(clause)
            _read_quantities(clause)
            _read_words(clause)
            _read_unplaced(clause)
            claims += clause.claims
    return claims
