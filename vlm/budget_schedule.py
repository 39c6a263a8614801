"""A learning rate for a wall-clock budget: the step count is not known in advance, the minutes are.

The rate falls linearly from its initial value to zero as the budget runs out (a budget-aware schedule, as
in Li et al., "Budgeted Training", ICLR 2020): the weights the clock stops on are then settled ones, not a
noisy draw at full rate. Used by the pixel probe and by ``bench learnability``.
"""

from __future__ import annotations

# bench learnability's --schedule: the config's rate throughout, or falling as budget_lr_factor says.
SCHEDULES = ("constant", "linear")


def budget_lr_factor(elapsed_s: float, budget_s: float) -> float:
    """The share of the initial learning rate at ``elapsed_s`` of a ``budget_s`` wall-clock budget: 1 at the
    start, falling linearly to 0 at the end (never below 0; a budget of 0 or less keeps the full rate)."""
    if budget_s <= 0:
        return 1.0
    return max(0.0, 1.0 - elapsed_s / budget_s)
