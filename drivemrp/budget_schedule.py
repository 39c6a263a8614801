"""A learning rate for a wall-clock budget: the step count is not known in advance, the minutes are.

The rate falls linearly from its initial value to zero as the budget runs out (a budget-aware schedule, as
in Li et al., "Budgeted Training", ICLR 2020): the weights the clock stops on are then settled ones, not a
noisy draw at full rate. Used by the pixel probe and by ``bench learnability``.
"""

from __future__ import annotations

# bench learnability's --schedule: the config's rate throughout, falling as budget_lr_factor says from the start
# (linear), or held and falling over the budget's last fifth only (hold_decay: warmup-stable-decay without the
# warm-up; a model that needs the full rate for most of its budget keeps it, and still stops on settled weights).
SCHEDULES = ("constant", "linear", "hold_decay")
DECAY_SHARE = {"linear": 1.0, "hold_decay": 0.2}


def budget_lr_factor(elapsed_s: float, budget_s: float, decay_share: float = 1.0) -> float:
    """The share of the initial learning rate at ``elapsed_s`` of a ``budget_s`` wall-clock budget: 1 until the
    last ``decay_share`` of the budget, then falling linearly to 0 at its end (never below 0; a budget of 0 or
    less keeps the full rate). ``decay_share=1``: falling from the start."""
    if budget_s <= 0:
        return 1.0
    decay_s = max(1e-9, min(1.0, decay_share) * budget_s)
    return max(0.0, min(1.0, (budget_s - elapsed_s) / decay_s))
