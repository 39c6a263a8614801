"""Label facts of a dataset: the flag co-occurrence matrix, how often the primary label is the only flag,
how many collisions move sideways, the label mix per split, the transplanted twins per label, and how many
labels a picture of t0 can foresee (the label with every road user kept at its t0 velocity is the same)."""

from __future__ import annotations

from collections import Counter

import numpy as np

from drivemrp.dataset_format import SPLITS
from drivemrp.eval.audit.samples import AuditSample
from drivemrp.risk_labels import LABELS_IN_ORDER

RISKS = tuple(name for name in LABELS_IN_ORDER if name != "no_risk")
LATERAL_MOVE_M = 1.0   # a collision sample "moves sideways" when its largest lateral offset exceeds this


def label_facts(samples: list[AuditSample]) -> dict:
    # Co-occurrence: rows are the primary label, columns every flag that fired (no_risk samples have none).
    matrix = np.zeros((len(LABELS_IN_ORDER), len(RISKS)), int)
    single = Counter()
    for s in samples:
        fired = [r for r in RISKS if s.flags.get(r)]
        row = LABELS_IN_ORDER.index(s.label)
        for r in fired:
            matrix[row, RISKS.index(r)] += 1
        single[s.label] += int(fired == ([] if s.label == "no_risk" else [s.label]))
    counts = Counter(s.label for s in samples)
    risky = sum(counts[r] for r in RISKS)
    collisions = [s for s in samples if s.label == "collision"]
    lateral = [abs(s.features.get("max_lateral_offset_m", 0.0)) > LATERAL_MOVE_M for s in collisions]
    return {
        "counts": {name: counts[name] for name in LABELS_IN_ORDER},
        "cooccurrence": {"rows_primary": list(LABELS_IN_ORDER), "columns_flag": list(RISKS), "matrix": matrix.tolist()},
        "single_flag_share_per_label": {name: (single[name] / counts[name] if counts[name] else None)
                                        for name in LABELS_IN_ORDER},
        # Over the risky labels: a sample whose primary label is its only flag.
        "single_flag_share": (sum(single[r] for r in RISKS) / risky) if risky else None,
        # The floor is per label: the lowest risky label's share (collisions, whose paths cross lines most).
        "single_flag_share_min_label": min((single[r] / counts[r] for r in RISKS if counts[r]), default=None),
        "collision_lateral_share": (sum(lateral) / len(lateral)) if lateral else None,
        # Transplanted twins (sim/synthesis/transplants.py): per label, how many paths were drawn on another scene,
        # by the label they had there.
        "transplanted": {name: dict(sorted(Counter(s.transplanted_from for s in samples
                                                   if s.label == name and s.transplanted_from).items()))
                         for name in LABELS_IN_ORDER},
        "transplanted_share": (sum(1 for s in samples if s.transplanted_from) / len(samples)) if samples else None,
        **_foreseeable(samples),
        "labels_per_split": {split: {name: sum(1 for s in samples if s.split == split and s.label == name)
                                     for name in LABELS_IN_ORDER} for split in SPLITS},
    }


STOPPED_MPS = 0.5      # a collision partner "stands" below this speed at t0


def collision_kinds(sample: AuditSample) -> list[str]:
    """The kinds a collision sample belongs to, one per question: does the ego move sideways (more than
    LATERAL_MOVE_M), does the road user it hits stand or move at t0, is it ahead of the rear axle or behind,
    what is it. A picture of t0 shows a standing road user where the contact happens, a moving one only by
    its velocity arrow and trail: where a probe's recall falls tells which the pictures fail to show."""
    kinds = ["sideways" if abs(sample.features.get("max_lateral_offset_m", 0.0)) > LATERAL_MOVE_M else "in_lane"]
    partner = sample.collision_partner or {}
    if "speed_mps" in partner:
        kinds.append("partner_standing" if partner["speed_mps"] < STOPPED_MPS else "partner_moving")
    if "x_m" in partner:
        kinds.append("partner_ahead" if partner["x_m"] > 0 else "partner_behind")
    if partner.get("type"):
        kinds.append(f"partner_{partner['type'].replace(' ', '_')}")
    return kinds


def collision_recall_by_kind(samples: list[AuditSample], predicted: list[str]) -> dict:
    """Per collision kind (:func:`collision_kinds`): ``{"samples": n, "recall": share predicted collision}``."""
    hits, totals = Counter(), Counter()
    for sample, label in zip(samples, predicted):
        if sample.label != "collision":
            continue
        for kind in collision_kinds(sample):
            totals[kind] += 1
            hits[kind] += int(label == "collision")
    return {kind: {"samples": totals[kind], "recall": hits[kind] / totals[kind]} for kind in sorted(totals)}


def _foreseeable(samples: list[AuditSample]) -> dict:
    """Per label and over all: the share of samples whose label stays the same with every road user kept at its
    t0 velocity (``label_at_constant_velocity`` in the record; the pictures show t0 and before, so the rest owe
    their label to what a road user does later). None where the records do not carry it."""
    known = [s for s in samples if s.label_at_constant_velocity is not None]
    per_label = {}
    for name in LABELS_IN_ORDER:
        mine = [s for s in known if s.label == name]
        per_label[name] = (sum(s.label_at_constant_velocity == name for s in mine) / len(mine)) if mine else None
    return {"foreseeable_share": (sum(s.label_at_constant_velocity == s.label for s in known) / len(known)
                                  if known else None),
            "foreseeable_share_per_label": per_label}
