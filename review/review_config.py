"""Settings of the review stage (``configs/review.yaml``): the doubt bands, the audit, double review."""

from __future__ import annotations

import dataclasses
from typing import Literal

from drivemrp.config import section, setting


@dataclasses.dataclass(frozen=True)
class DoubtBands:
    """A sample is in doubt when a rule value lies within its band of the threshold that decided it
    (the dataset's own thresholds, from its ``metadata.json``)."""

    collision_distance_m: float = setting(
        0.2, min=0.0, max=5.0, doc="minimum distance to a road user within this of the collision margin")
    acceleration_mps2: float = setting(
        0.3, min=0.0, max=5.0, doc="peak acceleration or deceleration within this of its threshold")
    sustained_s: float = setting(
        0.15, min=0.0, max=3.0,
        doc="a peak beyond its threshold held within this of the minimum duration (0.5 s by default)")
    drivable_departure_m: float = setting(
        0.15, min=0.0, max=3.0, doc="distance outside the drivable area within this of the tolerance")
    late_line_crossing_s: float = setting(
        0.3, min=0.0, max=3.0,
        doc="an illegal line crossed only in the horizon's last seconds (the footprint grazes the line; the "
            "rule values hold no crossing depth)")


@dataclasses.dataclass(frozen=True)
class ReviewConfig:
    doubt: DoubtBands = section(DoubtBands)
    doubt_first: bool = setting(True, doc="samples in doubt lead the queue, closest to a threshold first")
    double_review_share: float = setting(
        0.1, min=0.0, max=1.0, doc="share of samples shown to a second reviewer (for agreement); chosen by id")
    claim_s: float = setting(
        120.0, min=0.0, max=3600.0,
        doc="a sample handed to one reviewer is not handed to another for this long (no double work)")
    seed: int = setting(0, min=0, doc="the audit's stratified random order")
    reject_reasons: tuple[str, ...] = setting(
        ("label wrong, unclear which", "picture unreadable", "trajectory implausible", "caption wrong",
         "duplicate"),
        doc="the reject reasons offered (free text is always allowed)")
    export_undecided: Literal["keep", "drop"] = setting(
        "keep", doc="samples nobody reviewed: kept with the machine label, or left out of the export")
    export_disagreement: Literal["drop", "latest"] = setting(
        "drop", doc="two reviewers who disagree: the sample is left out, or the latest decision wins")
