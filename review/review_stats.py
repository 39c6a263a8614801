"""What the review decided: counts, reject reasons, relabels, each sample's final outcome, agreement.

Agreement is measured on the samples two reviewers decided: each verdict becomes an outcome (the
label it gives, or ``rejected``), the first two reviewers of a sample (by the time of their current
verdict) are reviewer A and B, and Cohen's kappa compares A's outcomes with B's:
``kappa = (p_observed - p_chance) / (1 - p_chance)`` with ``p_chance`` from each side's marginals.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from drivemrp.risk_labels import LABELS_IN_ORDER
from drivemrp.review.review_state import REJECTED, outcome

OUTCOMES = (*LABELS_IN_ORDER, REJECTED)


def cohen_kappa(first: list[str], second: list[str]) -> float | None:
    """Cohen's kappa of two raters' categorical answers; None for no pairs, 1.0 when both always agree on one
    category (no chance disagreement possible)."""
    if not first:
        return None
    categories = sorted(set(first) | set(second))
    where = {name: i for i, name in enumerate(categories)}
    table = np.zeros((len(categories), len(categories)))
    for a, b in zip(first, second):
        table[where[a], where[b]] += 1
    total = table.sum()
    observed = np.trace(table) / total
    chance = float((table.sum(axis=1) / total) @ (table.sum(axis=0) / total))
    if chance >= 1.0:
        return 1.0
    return float((observed - chance) / (1.0 - chance))


def final_outcome(verdicts: dict, machine_label: str, policy: str) -> tuple[str, object]:
    """(kind, value) for one sample: ("undecided", None), ("disagreement", outcomes) or ("decided", event)."""
    if not verdicts:
        return "undecided", None
    events = sorted(verdicts.values(), key=lambda event: event.event_id)
    outcomes = {outcome(event, machine_label) for event in events}
    if len(outcomes) > 1 and policy == "drop":
        return "disagreement", sorted(outcomes)
    return "decided", events[-1]


def review_statistics(session) -> dict:
    """Everything the stats page, ``review stats`` and the export's ``metadata.json`` report."""
    with session.lock:
        state, index = session.state, session.index
        decided = np.flatnonzero(state.review_count > 0)
        kinds, reasons, relabels, finals = Counter(), Counter(), Counter(), Counter()
        pairs_a, pairs_b = [], []
        per_label = {name: Counter() for name in LABELS_IN_ORDER}
        for position in decided:
            position = int(position)
            machine = index.label[position]
            verdicts = state.live_verdicts(position)
            for event in verdicts.values():
                kinds[event.decision] += 1
                per_label[machine][event.decision] += 1
                if event.decision == "reject":
                    reasons[event.reason] += 1
                elif event.decision == "relabel":
                    relabels[f"{machine} -> {event.label}"] += 1
            if len(verdicts) >= 2:
                first, second = sorted(verdicts.values(), key=lambda event: event.event_id)[:2]
                pairs_a.append(outcome(first, machine))
                pairs_b.append(outcome(second, machine))
            finals[final_outcome(verdicts, machine, session.config.export_disagreement)[0]] += 1
        confusion = {a: {b: 0 for b in OUTCOMES} for a in OUTCOMES}
        for a, b in zip(pairs_a, pairs_b):
            confusion[a][b] += 1
        agreement = {"pairs": len(pairs_a), "cohen_kappa": cohen_kappa(pairs_a, pairs_b),
                     "observed": (sum(a == b for a, b in zip(pairs_a, pairs_b)) / len(pairs_a)) if pairs_a else None,
                     "confusion": confusion, "confusion_rows": "first reviewer", "confusion_columns": "second"}
        return {"samples": len(index), "reviewed": int(decided.size),
                "complete": int((state.review_count >= state.required).sum()),
                "double_review_samples": int((state.required >= 2).sum()),
                "reviewers": sorted(name for name, mine in state.reviewers.items() if mine.mine.any()),
                "verdicts": dict(sorted(kinds.items())),
                "rejected_by_reason": dict(sorted(reasons.items())), "relabelled": dict(sorted(relabels.items())),
                "per_label": {name: {"total": int((index.label == name).sum()), **dict(sorted(counts.items()))}
                              for name, counts in per_label.items()},
                "disagreements": finals["disagreement"], "stale_events": state.stale_events,
                "agreement": agreement}


def statistics_lines(stats: dict) -> list[str]:
    """The terminal view of :func:`review_statistics`."""
    lines = [f"reviewed {stats['reviewed']} of {stats['samples']} samples ({stats['complete']} complete; "
             f"{stats['double_review_samples']} set for two reviewers); reviewers: "
             f"{', '.join(stats['reviewers']) or 'none'}",
             "verdicts: " + (", ".join(f"{k} {v}" for k, v in stats["verdicts"].items()) or "none")]
    lines.append(f"{'label':<24}{'total':>7}{'accept':>8}{'reject':>8}{'relabel':>9}")
    for name, row in stats["per_label"].items():
        lines.append(f"{name:<24}{row['total']:>7}{row.get('accept', 0):>8}{row.get('reject', 0):>8}"
                     f"{row.get('relabel', 0):>9}")
    for reason, count in stats["rejected_by_reason"].items():
        lines.append(f"rejected: {reason}: {count}")
    for change, count in stats["relabelled"].items():
        lines.append(f"relabelled {change}: {count}")
    agreement = stats["agreement"]
    kappa = agreement["cohen_kappa"]
    lines.append(f"agreement: {agreement['pairs']} samples seen by two reviewers; Cohen's kappa "
                 f"{'-' if kappa is None else f'{kappa:.3f}'}; disagreements {stats['disagreements']}")
    if stats["stale_events"]:
        lines.append(f"{stats['stale_events']} decision(s) were made on samples that have since changed "
                     f"(kept in the log, not counted)")
    return lines
