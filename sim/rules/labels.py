"""Risk labels, their priority, and auto-labelling from the rule flags.

The primary label is the highest-priority rule that fires:
collision > illegal_lane_change > abnormal_deceleration > abnormal_acceleration > no_risk.
A collision outranks everything (it is the outcome the others lead to); a lane
violation outranks speed changes because it is a rule breach in itself; hard
braking outranks hard acceleration as the more dangerous to followers.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp


class RiskLabel(enum.IntEnum):
    NO_RISK = 0
    COLLISION = 1
    ABNORMAL_ACCELERATION = 2
    ABNORMAL_DECELERATION = 3
    ILLEGAL_LANE_CHANGE = 4


LABEL_NAMES = {label: label.name.lower() for label in RiskLabel}
PRIORITY = (RiskLabel.COLLISION, RiskLabel.ILLEGAL_LANE_CHANGE, RiskLabel.ABNORMAL_DECELERATION,
            RiskLabel.ABNORMAL_ACCELERATION)


def label_flags(collision, illegal_lane_change, abnormal_deceleration, abnormal_acceleration):
    """Multi-label vector (..., 5) indexed by RiskLabel; no_risk where nothing fires."""
    flags = {RiskLabel.COLLISION: collision, RiskLabel.ILLEGAL_LANE_CHANGE: illegal_lane_change,
             RiskLabel.ABNORMAL_DECELERATION: abnormal_deceleration,
             RiskLabel.ABNORMAL_ACCELERATION: abnormal_acceleration}
    any_risk = collision | illegal_lane_change | abnormal_deceleration | abnormal_acceleration
    return jnp.stack([~any_risk] + [flags[RiskLabel(k)] for k in range(1, 5)], axis=-1)


def primary_label(flags):
    """Primary label (...) int32 from flags (..., 5) by :data:`PRIORITY`."""
    label = jnp.full(flags.shape[:-1], RiskLabel.NO_RISK, dtype=jnp.int32)
    for risk in reversed(PRIORITY):
        label = jnp.where(flags[..., risk], int(risk), label)
    return label
