"""The review queue's order: doubt first, then a stratified random audit.

Doubt: a sample whose rule value lies within a band of the threshold that decided it (the minimum
distance near the collision margin, a peak acceleration near its limit or held for about the
minimum duration, a departure near the drivable tolerance, an illegal line crossed only at the end
of the horizon). Its closeness is ``|value - threshold| / band`` (0 = on the threshold, 1 = at the
band's edge); the queue starts with the smallest closeness over all rules.

Audit: the other samples grouped by (label, source) and shuffled within each group by the seed,
then taken round-robin over the groups, so any prefix of the audit holds every group about equally
(rare labels are not drowned by common ones). Vectorised: 100,000 samples order in well under a second.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drivemrp.review.review_config import ReviewConfig
from drivemrp.review.sample_index import SampleIndex

DOUBT_RULES = ("collision distance", "acceleration", "deceleration", "acceleration duration",
               "deceleration duration", "drivable departure", "late line crossing")


@dataclasses.dataclass(frozen=True)
class QueueOrder:
    """``order``: sample positions in queue order ``(num_samples,)``; ``closeness`` per sample (inf = no doubt);
    ``doubt_rule``: index into :data:`DOUBT_RULES` of the closest rule (-1 none)."""

    order: np.ndarray
    closeness: np.ndarray
    doubt_rule: np.ndarray

    @property
    def num_doubt(self) -> int:
        return int(np.isfinite(self.closeness).sum())


def _closeness(values: np.ndarray, threshold: float, band: float) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        close = np.abs(values - threshold) / band if band > 0 else np.where(values == threshold, 0.0, np.inf)
    return np.where(np.isfinite(values) & (close <= 1.0), close, np.inf)


def doubt_closeness(index: SampleIndex, config: ReviewConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per sample the smallest closeness over the rules ``(num_samples,)`` and which rule gave it."""
    bands, thresholds, values = config.doubt, index.thresholds, index.values
    max_accel = float(thresholds.get("max_longitudinal_accel_mps2", 2.4))
    min_accel = float(thresholds.get("min_longitudinal_accel_mps2", -4.05))
    min_duration = float(thresholds.get("accel_min_duration_s", 0.5))
    # A duration only matters where the peak is beyond the threshold (else the flag cannot fire).
    accel_held = np.where(values["peak_accel_mps2"] > max_accel, values["accel_over_s"], np.nan)
    decel_held = np.where(values["peak_decel_mps2"] < min_accel, values["decel_over_s"], np.nan)
    late = index.horizon_s - values["first_cross_time_s"]
    per_rule = np.stack([
        _closeness(values["min_distance_m"], float(thresholds.get("collision_margin_m", 0.3)),
                   bands.collision_distance_m),
        _closeness(values["peak_accel_mps2"], max_accel, bands.acceleration_mps2),
        _closeness(values["peak_decel_mps2"], min_accel, bands.acceleration_mps2),
        _closeness(accel_held, min_duration, bands.sustained_s),
        _closeness(decel_held, min_duration, bands.sustained_s),
        _closeness(values["max_departure_m"], float(thresholds.get("drivable_tolerance_m", 0.3)),
                   bands.drivable_departure_m),
        _closeness(late, 0.0, bands.late_line_crossing_s),
    ])
    rule = np.argmin(per_rule, axis=0)
    closeness = per_rule[rule, np.arange(per_rule.shape[1])]
    return closeness, np.where(np.isfinite(closeness), rule, -1)


def stratified_audit_order(positions: np.ndarray, strata: np.ndarray, seed: int) -> np.ndarray:
    """``positions`` reordered: shuffled within each stratum, then round-robin over strata."""
    if positions.size == 0:
        return positions
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(positions.size)
    positions, strata = positions[shuffled], strata[shuffled]
    by_stratum = np.argsort(strata, kind="stable")
    sorted_strata = strata[by_stratum]
    starts = np.r_[0, np.flatnonzero(sorted_strata[1:] != sorted_strata[:-1]) + 1]
    sizes = np.diff(np.r_[starts, sorted_strata.size])
    rank = np.arange(sorted_strata.size) - np.repeat(starts, sizes)          # rank within its stratum
    round_robin = np.lexsort((sorted_strata, rank))                           # rank first, then stratum
    return positions[by_stratum][round_robin]


def build_queue_order(index: SampleIndex, config: ReviewConfig) -> QueueOrder:
    closeness, rule = doubt_closeness(index, config)
    positions = np.arange(len(index))
    if not config.doubt_first:
        closeness = np.full(len(index), np.inf)
        rule = np.full(len(index), -1)
    doubt = np.flatnonzero(np.isfinite(closeness))
    doubt = doubt[np.lexsort((doubt, closeness[doubt]))]                      # closest first, ties by position
    rest = positions[~np.isfinite(closeness)]
    keys = np.char.add(np.char.add(index.label[rest].astype(str), "|"), index.source[rest].astype(str))
    _, strata = np.unique(keys, return_inverse=True)
    audit = stratified_audit_order(rest, strata.reshape(-1), config.seed)
    return QueueOrder(order=np.concatenate([doubt, audit]).astype(np.int64), closeness=closeness,
                      doubt_rule=rule.astype(np.int64))


def describe_doubt(order: QueueOrder, position: int) -> str | None:
    rule = int(order.doubt_rule[position])
    if rule < 0:
        return None
    return f"{DOUBT_RULES[rule]} near its threshold (closeness {order.closeness[position]:.2f} of the band)"
