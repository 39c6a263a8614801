"""Auto-labelling from the rule flags, in JAX (labels and priority: :mod:`drivemrp.risk_labels`)."""

from __future__ import annotations

import jax.numpy as jnp

from drivemrp.risk_labels import PRIORITY, RiskLabel

__all__ = ["label_flags", "primary_label"]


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
