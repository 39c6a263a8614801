"""The fact score of answers: how many of their claims are true, and how many of the reference's facts they state.

Per sample, the answer's claims (:mod:`drivemrp.fact_claims`) are checked against the record
(:mod:`drivemrp.fact_check`):

- **fact precision** = true claims / claims made (unplaced numbers count as made and not true);
- **fact recall** = facts of the reference stated correctly / facts of the reference. A fact is a claim's
  ``key`` (``ego_speed``, ``closest_agent``, ``count:vehicle`` ...): stated correctly when the answer makes a
  true claim of that key. The reference's facts are the keys of its own true claims.

Overall figures pool the claims of every sample (a sample with many claims weighs more), as fractions; the
breakdown by claim kind shows which facts a model gets right. Scene claims on records written without their
``scene_facts`` are left out of both (counted as ``unchecked``).
"""

from __future__ import annotations

import dataclasses
from collections import Counter

from drivemrp.fact_check import checkable, is_true
from drivemrp.fact_claims import Claim, read_claims


@dataclasses.dataclass
class SampleFacts:
    """One answer's fact score: its checked claims with their truth, and the reference's facts it states."""

    claims: list[tuple[Claim, bool]]
    reference_keys: set[str]
    stated_keys: set[str]
    unchecked: int

    @property
    def made(self) -> int:
        return len(self.claims)

    @property
    def true(self) -> int:
        return sum(ok for _, ok in self.claims)

    @property
    def precision(self) -> float | None:
        return self.true / self.made if self.made else None

    @property
    def recall(self) -> float | None:
        return len(self.stated_keys) / len(self.reference_keys) if self.reference_keys else None


def scene_names(record: dict) -> tuple[str, ...]:
    """The scene's own names as the texts may spell them (road type, location): read as names, not numbers."""
    facts = record.get("scene_facts") or {}
    return tuple(str(n) for n in (facts.get("road_type"), facts.get("location")) if n)


def _checked(text: str, record: dict) -> tuple[list[tuple[Claim, bool]], int]:
    claims = read_claims(text, scene_names(record))
    kept = [c for c in claims if checkable(c, record)]
    return [(c, is_true(c, record)) for c in kept], len(claims) - len(kept)


def reference_facts(reference: str, record: dict) -> set[str]:
    """The facts (claim keys) the reference answer states truly: what recall is counted over."""
    claims, _ = _checked(reference, record)
    return {c.key for c, ok in claims if ok}


def score_answer(answer: str, reference: str | None, record: dict, *,
                 reference_keys: set[str] | None = None) -> SampleFacts:
    """The fact score of ``answer`` for the sample of ``record``, whose reference answer is ``reference``
    (or whose :func:`reference_facts` are ``reference_keys``, read once for every method scored on it)."""
    claims, unchecked = _checked(answer, record)
    if reference_keys is None:
        reference_keys = reference_facts(reference or "", record)
    stated = {c.key for c, ok in claims if ok} & reference_keys
    return SampleFacts(claims, reference_keys, stated, unchecked)


def _fraction(numerator: int, denominator: int) -> float | None:
    return numerator / denominator if denominator else None


def aggregate(scores: list[SampleFacts]) -> dict:
    """Pooled ``fact_precision`` and ``fact_recall`` (fractions, None where nothing was claimed / to recall),
    the counts behind them, and ``fact_by_kind``: per claim kind, its claims made and true and its reference
    facts stated."""
    made, true = Counter(), Counter()
    facts, stated = Counter(), Counter()
    for s in scores:
        for claim, ok in s.claims:
            made[claim.kind] += 1
            true[claim.kind] += ok
        for key in s.reference_keys:
            kind = key.split(":")[0]
            facts[kind] += 1
            stated[kind] += key in s.stated_keys
    kinds = sorted(set(made) | set(facts))
    by_kind = {k: {"claims": made[k], "true": true[k], "precision": _fraction(true[k], made[k]),
                   "reference_facts": facts[k], "stated": stated[k], "recall": _fraction(stated[k], facts[k])}
               for k in kinds}
    return {"fact_precision": _fraction(sum(true.values()), sum(made.values())),
            "fact_recall": _fraction(sum(stated.values()), sum(facts.values())),
            "fact_claims": sum(made.values()), "fact_true": sum(true.values()),
            "fact_unplaced": made["unplaced"], "fact_reference_facts": sum(facts.values()),
            "fact_stated": sum(stated.values()), "fact_unchecked": sum(s.unchecked for s in scores),
            "fact_by_kind": by_kind}
