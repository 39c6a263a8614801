"""The five risk labels and their priority, shared by every stage (no JAX, no torch).

The primary label is the highest-priority rule that fires:
collision > illegal_lane_change > abnormal_deceleration > abnormal_acceleration > no_risk.
A collision outranks everything (it is the outcome the others lead to); a lane
violation outranks speed changes because it is a rule breach in itself; hard
braking outranks hard acceleration as the more dangerous to followers.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping


class RiskLabel(enum.IntEnum):
    NO_RISK = 0
    COLLISION = 1
    ABNORMAL_ACCELERATION = 2
    ABNORMAL_DECELERATION = 3
    ILLEGAL_LANE_CHANGE = 4


LABEL_NAMES: dict[RiskLabel, str] = {label: label.name.lower() for label in RiskLabel}
LABELS_IN_ORDER: tuple[str, ...] = tuple(LABEL_NAMES[label] for label in RiskLabel)
PRIORITY: tuple[RiskLabel, ...] = (RiskLabel.COLLISION, RiskLabel.ILLEGAL_LANE_CHANGE,
                                   RiskLabel.ABNORMAL_DECELERATION, RiskLabel.ABNORMAL_ACCELERATION)
LABEL_WORDS: dict[str, str] = {"no_risk": "no risk", "collision": "collision",
                               "abnormal_acceleration": "abnormal acceleration",
                               "abnormal_deceleration": "abnormal deceleration",
                               "illegal_lane_change": "illegal lane change"}


def primary_from_flags(flags: Mapping[str, bool]) -> str:
    """The primary label name from per-rule flags keyed by label name."""
    for label in PRIORITY:
        if flags.get(LABEL_NAMES[label]):
            return LABEL_NAMES[label]
    return LABEL_NAMES[RiskLabel.NO_RISK]
